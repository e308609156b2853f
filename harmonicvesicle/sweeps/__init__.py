"""Sweeps: axes, the executor (pool or dask), reduced-model and spectral sweeps."""
