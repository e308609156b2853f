"""Load an emitted kernel without sympy, verifying it first (stage: kernel, runtime side).

Imports only the standard library, numpy and numba (through the kernel).
A kernel file is accepted only if

* its header parses and the recorded inputs hash to the recorded input_sha256,
* the body hashes to the recorded body_sha256 (corruption, hand edits),
* its codegen_version equals this package's (stale files from older codegen),
* and, when a key is requested, its inputs equal the key's.

Otherwise :class:`KernelError` is raised, naming the file and the reason; the
fix is to regenerate with ``python -m codegen ...``.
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
from .keys import TruncationKey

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
    for need in ("inputs", "input_sha256", "codegen_version", "body_sha256"):
        if need not in fields:
            raise KernelError(f"{path}: header lacks {need!r} (corrupted)")
    if hashlib.sha256(body.encode()).hexdigest() != fields["body_sha256"]:
        raise KernelError(f"{path}: body does not match body_sha256 (corrupted or edited); regenerate it")
    if hashlib.sha256(fields["inputs"].encode()).hexdigest() != fields["input_sha256"]:
        raise KernelError(f"{path}: inputs do not match input_sha256 (corrupted header)")
    if fields["codegen_version"] != CODEGEN_VERSION:
        raise KernelError(f"{path}: made by codegen {fields['codegen_version']}, runtime expects "
                          f"{CODEGEN_VERSION} (stale); regenerate it")
    inputs = json.loads(fields["inputs"])
    if inputs.get("codegen_version") != fields["codegen_version"]:
        raise KernelError(f"{path}: inconsistent codegen versions in header (corrupted)")
    if fields["input_sha256"][:16] not in os.path.basename(path):
        raise KernelError(f"{path}: file name does not carry its input hash (renamed or stale)")
    return inputs


@dataclass
class Kernel:
    """A verified, imported kernel module with its tables bound."""

    module: object
    path: str
    inputs: dict

    def __post_init__(self):
        self.tables = self.module.tables()
        self.modes = self.module.mode_table()
        # tables of the area/energy functionals: (quad, cubic_index, cubic_coef) and, for energy
        # order 4, the quartic_index, quartic_coef appended after the flow tables
        self.functional_tables = self.tables[:3] + self.tables[7:]

    def drift(self, u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius):
        return self.module.drift(np.ascontiguousarray(u, dtype=np.float64), strain_rate, vorticity,
                                 viscosity_contrast, bending_rigidity, viscosity, radius, *self.tables)

    def tension(self, u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius):
        return self.module.tension(np.ascontiguousarray(u, dtype=np.float64), strain_rate, vorticity,
                                   viscosity_contrast, bending_rigidity, viscosity, radius, *self.tables)

    def area(self, u):
        return self.module.area(np.ascontiguousarray(u, dtype=np.float64), *self.functional_tables)

    def area_gradient(self, u):
        return self.module.area_gradient(np.ascontiguousarray(u, dtype=np.float64), *self.functional_tables)

    def energy(self, u):
        return self.module.energy(np.ascontiguousarray(u, dtype=np.float64), *self.functional_tables)

    def noise_amplitudes(self, viscosity_contrast, viscosity, radius, thermal_energy):
        return self.module.noise_amplitudes(viscosity_contrast, viscosity, radius, thermal_energy)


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
