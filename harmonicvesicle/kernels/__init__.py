"""Kernels stage: the runtime's side of the kernel contract (keys, loader, cache). Calls codegen only on a cache miss."""

from harmonicvesicle.kernels.cache import announce_compilation, kernel_for, numba_will_compile
from harmonicvesicle.kernels.loader import KernelError, cache_directory

__all__ = ['KernelError', 'cache_directory', 'kernel_for', 'numba_will_compile', 'announce_compilation']
