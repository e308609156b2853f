"""Sweeps: axes, the executor (pool or dask), reduced-model and spectral sweeps."""

from harmonicvesicle.sweeps.reduced import (check_writable)

__all__ = ['check_writable']
