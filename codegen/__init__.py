"""Symbolic derivation and code emission for harmonicvesicle (stage: codegen).

The package is split so that the runtime never needs sympy:

* ``basis``, ``geometry``, ``hydro``, ``model`` derive the spectral model
  exactly (sympy / exact rationals);
* ``emit`` and ``__main__`` write a kernel file (JSON data: mode and
  coefficient tables, mobility and strain coefficient as exact rational
  functions of lambda) for a truncation key;
* ``keys`` (stdlib only) names kernels by their inputs and the digest of the
  derivation's source files;
* ``runtime_loader`` (stdlib + numpy) parses and verifies the emitted file (it
  never imports or executes it); its methods run the one runtime drift,
  :mod:`harmonicvesicle.spectral`.

Importing this package itself imports nothing heavy.
"""

CODEGEN_VERSION = "0.2.0"   # 0.2: kernels are JSON data files (0.1: Python modules)

__all__ = ["CODEGEN_VERSION"]
