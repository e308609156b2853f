"""Load an emitted kernel without sympy, verifying it first (stage: kernel, runtime side).

Imports only the standard library and numpy; the kernel's methods call the
compiled functions of :mod:`harmonicvesicle.spectral` (numba), the one runtime
implementation of the drift. A kernel file is accepted only if

* its header parses and the recorded inputs hash to the recorded input_sha256,
* the body hashes to the recorded body_sha256 (corruption, hand edits),
* its codegen_version equals this package's and its source_sha256 equals the
  digest of this checkout's derivation sources (:func:`codegen.keys.source_digest`):
  stale files from an older or edited derivation are refused,
* its name carries its input hash,
* and, when a key is requested, its inputs equal the key's.

Otherwise :class:`KernelError` is raised, naming the file and the reason; the
fix is to regenerate with ``python -m codegen ...``.

The hashes are carried by the file itself: they detect corruption and stale
files, not a deliberate rewrite (importing the file runs it, so the cache
directory must be trusted, like any directory on ``sys.path``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import sys
from dataclasses import dataclass

import numpy as np

from . import CODEGEN_VERSION
from .keys import TruncationKey, source_digest

__all__ = ["KernelError", "Kernel", "verify_kernel_file", "load_kernel", "find_kernel", "kernel_path"]

BODY_MARKER = "# ---- body (hashed) ----\n"


class KernelError(RuntimeError):
    """An emitted kernel is missing, stale or corrupted."""


def _default_cache_dir() -> str:
    return os.environ.get("HARMONICVESICLE_CACHE") or os.path.join(os.path.expanduser("~"), ".cache",
                                                                   "harmonicvesicle")


def verify_kernel_file(path: str) -> dict:
    """Check a kernel file's header against its content; returns the recorded inputs."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise KernelError(f"{path}: cannot read kernel ({exc})") from None
    head, sep, body = text.partition(BODY_MARKER)
    if not sep:
        raise KernelError(f"{path}: not a harmonicvesicle kernel (no body marker)")
    fields = {}
    for line in head.splitlines():
        if line.startswith("# ") and ": " in line:
            k, v = line[2:].split(": ", 1)
            fields[k.strip()] = v.strip()
    for need in ("inputs", "input_sha256", "codegen_version", "source_sha256", "body_sha256"):
        if need not in fields:
            raise KernelError(f"{path}: header lacks {need!r} (corrupted)")
    if hashlib.sha256(body.encode()).hexdigest() != fields["body_sha256"]:
        raise KernelError(f"{path}: body does not match body_sha256 (corrupted or edited); regenerate it")
    if hashlib.sha256(fields["inputs"].encode()).hexdigest() != fields["input_sha256"]:
        raise KernelError(f"{path}: inputs do not match input_sha256 (corrupted header)")
    if fields["codegen_version"] != CODEGEN_VERSION:
        raise KernelError(f"{path}: made by codegen {fields['codegen_version']}, runtime expects "
                          f"{CODEGEN_VERSION} (stale); regenerate it")
    current = source_digest()
    if fields["source_sha256"] != current:
        raise KernelError(f"{path}: made from derivation sources {fields['source_sha256'][:16]}, this checkout's "
                          f"are {current[:16]} (stale: codegen changed); regenerate it")
    inputs = json.loads(fields["inputs"])
    if inputs.get("codegen_version") != fields["codegen_version"]:
        raise KernelError(f"{path}: inconsistent codegen versions in header (corrupted)")
    if inputs.get("source_sha256") != fields["source_sha256"]:
        raise KernelError(f"{path}: inconsistent source digests in header (corrupted)")
    if fields["input_sha256"][:16] not in os.path.basename(path):
        raise KernelError(f"{path}: file name does not carry its input hash (renamed or stale)")
    return inputs


@dataclass
class Kernel:
    """A verified, imported kernel module with its tables bound.

    The convenience methods take SI inputs and call :mod:`harmonicvesicle.spectral` (time unit
    t_kappa = eta r0^3/kappa there): ``drift`` returns du/dt in 1/s, ``tension`` sigma r0^2/kappa,
    ``area`` A/r0^2, ``energy`` F/kappa, ``noise_amplitudes`` sqrt(2 kT Gamma_l/(eta r0^3)) in s^-1/2.
    """

    module: object
    path: str
    inputs: dict

    def __post_init__(self):
        from harmonicvesicle.spectral import EMPTY_COEF2, EMPTY_INDEX4

        self.tables = self.module.tables()
        self.modes = self.module.mode_table()
        t = self.tables
        quartic = (t[7], t[8]) if len(t) >= 9 else (EMPTY_INDEX4, EMPTY_COEF2)
        # tables of the area/energy functionals: (quad, cubic_index, cubic_coef) and, for energy
        # order 4, the quartic_index, quartic_coef appended after the flow tables
        self.functional_tables = t[:3] + t[7:]
        # the same in the order of harmonicvesicle.spectral (quartic tables always present)
        self.spectral_tables = t[:3] + quartic
        self.flow_tables = t[3:7]
        self.area_constant = float(self.module.AREA_CONSTANT)
        self.energy_constant = float(self.module.ENERGY_CONSTANT)
        self._by_contrast = {}

    def _coefficients(self, viscosity_contrast):
        """(Gamma per mode, strain coefficient c) at a viscosity contrast (memoised; do not modify)."""
        lam = float(viscosity_contrast)
        got = self._by_contrast.get(lam)
        if got is None:
            if len(self._by_contrast) >= 64:
                self._by_contrast.clear()
            gamma = np.ascontiguousarray(self.module.mobility(lam), dtype=np.float64)
            got = self._by_contrast[lam] = (gamma, float(self.module.strain_coefficient(lam)))
        return got

    def _drift(self, u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius):
        from harmonicvesicle import spectral

        u = np.ascontiguousarray(u, dtype=np.float64)
        gamma, c = self._coefficients(viscosity_contrast)
        rate = bending_rigidity / (viscosity * radius ** 3)       # 1/t_kappa in 1/s
        out = np.empty(u.shape[0])
        sigma = spectral.drift(u, strain_rate / rate, vorticity / rate, c, gamma, *self.spectral_tables,
                               *self.flow_tables, out)
        out *= rate
        return out, sigma

    def drift(self, u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius):
        """Deterministic du/dt in 1/s (SI inputs; u dimensionless real modes)."""
        return self._drift(u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius)[0]

    def tension(self, u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius):
        """sigma r0^2/kappa of the deterministic drift."""
        return self._drift(u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius)[1]

    def area(self, u):
        from harmonicvesicle import spectral

        return spectral.functional(np.ascontiguousarray(u, dtype=np.float64), *self.spectral_tables, 1,
                                   self.area_constant)

    def energy(self, u):
        from harmonicvesicle import spectral

        return spectral.functional(np.ascontiguousarray(u, dtype=np.float64), *self.spectral_tables, 0,
                                   self.energy_constant)

    def area_gradient(self, u):
        from harmonicvesicle import spectral

        u = np.ascontiguousarray(u, dtype=np.float64)
        ge = np.empty(u.shape[0])
        ga = np.empty(u.shape[0])
        spectral.gradients(u, *self.spectral_tables, ge, ga)
        return ga

    def noise_amplitudes(self, viscosity_contrast, viscosity, radius, thermal_energy):
        """sqrt(2 kT Gamma_l / (eta r0^3)) per real mode: <xi_i(t) xi_i(t')> = amplitude^2 delta(t - t')."""
        gamma, _ = self._coefficients(viscosity_contrast)
        return np.sqrt(2.0 * thermal_energy * gamma / (viscosity * radius ** 3))


def load_kernel(path: str, key: TruncationKey | None = None) -> Kernel:
    """Verify and import a kernel file (numba caches its compiled code next to it)."""
    path = os.path.abspath(path)
    inputs = verify_kernel_file(path)
    if key is not None and json.loads(key.canonical_json()) != inputs:
        raise KernelError(f"{path}: made for {inputs}, requested {key.canonical_json()}")
    name = os.path.splitext(os.path.basename(path))[0]
    if name in sys.modules and getattr(sys.modules[name], "__file__", None) == path:
        module = sys.modules[name]
    else:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return Kernel(module, path, inputs)


def kernel_path(key: TruncationKey, cache_dir: str | None = None) -> str:
    return os.path.join(cache_dir or _default_cache_dir(), key.validate().file_name())


def find_kernel(key: TruncationKey, cache_dir: str | None = None) -> Kernel:
    """Load the cached kernel of a key, or explain how to generate it."""
    path = kernel_path(key, cache_dir)
    if not os.path.exists(path):
        flags = f"--q-max {key.q_max}{'' if key.odd else ' --no-odd'}{' --symmetric-only' if key.symmetric_only else ''}" \
                f" --hydrodynamics {key.hydrodynamics} --energy-order {key.energy_order}"
        raise KernelError(f"no kernel at {path}; generate it with: python -m codegen {flags}"
                          + (f" --out {cache_dir}" if cache_dir else ""))
    return load_kernel(path, key)
