"""Symbolic derivation and code emission for harmonicvesicle (stage: codegen).

The package is split so that the runtime never needs sympy:

* ``basis``, ``geometry``, ``hydro``, ``model`` derive the spectral model
  exactly (sympy / exact rationals);
* ``emit`` and ``__main__`` write a numba module for a truncation key;
* ``runtime_loader`` (stdlib + numpy + numba only) loads and verifies the
  emitted module.

Importing this package itself imports nothing heavy.
"""

CODEGEN_VERSION = "0.1.0"

__all__ = ["CODEGEN_VERSION"]
