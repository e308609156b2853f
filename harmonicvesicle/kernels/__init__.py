"""Kernels stage: the runtime's side of the kernel contract (keys, loader, cache). Calls codegen only on a cache miss."""

from harmonicvesicle.kernels.cache import (kernel_for)
from harmonicvesicle.kernels.loader import (KernelError)

__all__ = ['KernelError', 'kernel_for']
