"""Kernels stage: the runtime's side of the kernel contract (keys, loader, cache). Calls codegen only on a cache miss."""
