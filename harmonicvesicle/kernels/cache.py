"""The kernel cache: load a truncation's verified kernel, or build it once (codegen) on a miss.

Stage: kernels. The only place where the runtime calls the build stage (``codegen.emit``, which
needs sympy); a cached run never imports sympy.
"""

from __future__ import annotations


def kernel_for(key, cache_dir: str | None = None):
    """The compiled kernel of a truncation key: from the cache, or generated now (needs sympy)."""
    from harmonicvesicle.kernels.loader import KernelError, find_kernel

    try:
        return find_kernel(key, cache_dir)
    except KernelError:
        from codegen.emit import emit
        from harmonicvesicle.kernels.loader import load_kernel

        return load_kernel(emit(key, cache_dir), key)
