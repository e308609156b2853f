"""Symbolic derivation and code emission for harmonicvesicle (stage: codegen).

The package is split so that the runtime never needs sympy:

* ``basis``, ``geometry``, ``hydro``, ``model`` derive the spectral model
  exactly (sympy / exact rationals);
* ``emit`` and ``__main__`` write a kernel module (the model's data: mode and
  coefficient tables, mobility, strain coefficient) for a truncation key;
* ``keys`` (stdlib only) names kernels by their inputs and the digest of the
  derivation's source files;
* ``runtime_loader`` (stdlib + numpy) loads and verifies the emitted module; its
  methods run the one runtime drift, :mod:`harmonicvesicle.spectral`.

Importing this package itself imports nothing heavy.
"""

CODEGEN_VERSION = "0.1.0"

__all__ = ["CODEGEN_VERSION"]
