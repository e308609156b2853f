"""Symbolic derivation and code emission for harmonicvesicle (stage: codegen).

The package is split so that the runtime never needs sympy:

* ``basis``, ``geometry``, ``hydro``, ``model`` derive the spectral model
  exactly (sympy / exact rationals);
* ``emit`` and ``__main__`` write a kernel file (JSON data: mode and
  coefficient tables, mobility and strain coefficient as exact rational
  functions of lambda) for a truncation key;
* ``keys`` (stdlib only) names kernels by their inputs and the digest of the
  derivation's source files;
* ``files`` writes an artefact atomically.

codegen is the build stage: it imports nothing of the runtime. The runtime's
side of the contract (parse and verify a kernel file, never import or execute
it; call ``emit`` on a cache miss) is :mod:`harmonicvesicle.kernels`.
Importing this package itself imports nothing heavy.
"""

CODEGEN_VERSION = "0.2.0"   # 0.2: kernels are JSON data files (0.1: Python modules)

__all__ = ["CODEGEN_VERSION"]
