"""Emission of a kernel module for a truncation key (stage: codegen -> kernel).

The emitted file is a build artefact holding the model's *data* only (mode
table, sparse coefficient tables, mobility(lambda), strain coefficient(lambda),
the constants of the area and energy series); it imports numpy alone. The
dynamics that use the data (gradients, functionals, tension, drift) exist once,
in :mod:`harmonicvesicle.spectral`, shared by ``runtime_loader.Kernel`` and
the integrators.

The file is never edited and is named by the sha256 of its inputs (the
truncation key, the codegen version and the digest of the derivation sources,
:func:`codegen.keys.source_digest`), with a header recording the inputs, their
hash, the codegen version, the source digest and the sha256 of the body
(checked by ``runtime_loader``). Output is byte-identical for identical inputs
(no timestamps, sorted tables, floats printed with ``repr`` of the correctly
rounded value of the exact surd).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile

import sympy as sp

from . import CODEGEN_VERSION
from .hydro import viscosity_contrast
from .keys import TruncationError, TruncationKey
from .model import SpectralModel, build_model

__all__ = ["BODY_MARKER", "render", "emit", "default_cache_dir"]

BODY_MARKER = "# ---- body (hashed) ----\n"


def default_cache_dir() -> str:
    return os.environ.get("HARMONICVESICLE_CACHE") or os.path.join(os.path.expanduser("~"), ".cache",
                                                                   "harmonicvesicle")


def _rational_code(expr) -> str:
    lam_code = sp.Symbol("viscosity_contrast")
    e = sp.factor(expr).subs(viscosity_contrast, lam_code)
    num, den = sp.fraction(sp.together(e))
    return f"({sp.pycode(sp.expand(num))}) / ({sp.pycode(sp.expand(den))})"


def _tuple_lines(values, per_line=8):
    vals = [repr(v) for v in values]
    lines = []
    for i in range(0, len(vals), per_line):
        lines.append("    " + ", ".join(vals[i:i + per_line]) + ",")
    return "\n".join(lines) if lines else ""


def render(model: SpectralModel) -> str:
    """Source text of the module (header + body): the model's data, no dynamics.

    The body defines ``mode_table()``, ``tables()``, ``mobility(viscosity_contrast)``,
    ``strain_coefficient(viscosity_contrast)`` and the constants of the area and energy series; the
    drift, tension, gradients and functionals that use them are :mod:`harmonicvesicle.spectral`'s
    (one runtime implementation for the loader and the integrators).
    """
    key = model.key
    q4 = key.energy_order == 4
    n = len(model.modes)
    ls = [m.l for m in model.modes]
    ms = [m.m for m in model.modes]
    eq = [float(c) for c in model.energy_quadratic]
    aq = [float(c) for c in model.area_quadratic]
    cidx = [x for (i, j, k, _, _) in model.cubic for x in (i, j, k)]
    ce = [c.to_float() for (_, _, _, c, _) in model.cubic]
    ca = [c.to_float() for (_, _, _, _, c) in model.cubic]
    ridx = [x for (i, j, _) in model.rotation for x in (i, j)]
    rc = [float(c) for (_, _, c) in model.rotation]
    sidx = sorted(model.strain)
    sval = [model.strain[i].to_float() for i in sidx]
    degrees = model.degrees
    first = {l: ls.index(l) for l in degrees}
    count = {l: ls.count(l) for l in degrees}
    mob_code = {l: _rational_code(model.mobility_by_degree[l]) for l in degrees}
    strain_code = _rational_code(model.strain_coef)
    needs_math = any("math." in c for c in [strain_code, *mob_code.values()])
    B = []
    w = B.append
    w(("import math\n" if needs_math else "") + "import numpy as np\n\n")
    w(f"N_MODES = {n}\nN_CUBIC = {len(model.cubic)}\nN_QUARTIC = {len(model.quartic)}\n"
      f"ENERGY_ORDER = {key.energy_order}\nQ_MAX = {key.q_max}\n"
      f"AREA_CONSTANT = {float(model.area_constant)!r}  # A/r0^2 of the sphere\n"
      f"ENERGY_CONSTANT = {float(model.energy_constant)!r}  # F/kappa of the sphere\n\n\n")
    w("def mode_table():\n    \"\"\"(l, m) of every real mode, in state-vector order.\"\"\"\n")
    w("    return np.array((\n" + _tuple_lines([v for p in zip(ls, ms) for v in p], 16) +
      "\n    ), dtype=np.int64).reshape(-1, 2)\n\n\n")
    w("def tables():\n    \"\"\"Coefficient tables of the model (the arguments of harmonicvesicle.spectral's functions):\n\n"
      "    (quad (n,2): coefficient of u_i^2 in F/kappa and A/r0^2; cubic_index (nc,3) i<=j<=k;\n"
      "     cubic_coef (nc,2): coefficient of u_i u_j u_k in F/kappa and A/r0^2;\n"
      "     rot_index (nr,2), rot_coef (nr,): (R u)_i += c u_j; strain_index, strain_value: int Y_i x.E.x / s"
      + (";\n     quartic_index (nq,4) i<=j<=k<=l; quartic_coef (nq,2): coefficient of u_i u_j u_k u_l in F/kappa and A/r0^2"
         if q4 else "") + ")\n    \"\"\"\n")
    w("    quad = np.array((\n" + _tuple_lines([v for p in zip(eq, aq) for v in p]) +
      "\n    ), dtype=np.float64).reshape(-1, 2)\n")
    w("    cubic_index = np.array((\n" + _tuple_lines(cidx, 24) + "\n    ), dtype=np.int64).reshape(-1, 3)\n")
    w("    cubic_coef = np.array((\n" + _tuple_lines([v for p in zip(ce, ca) for v in p]) +
      "\n    ), dtype=np.float64).reshape(-1, 2)\n")
    w("    rot_index = np.array((\n" + _tuple_lines(ridx, 24) + "\n    ), dtype=np.int64).reshape(-1, 2)\n")
    w("    rot_coef = np.array((\n" + _tuple_lines(rc, 12) + "\n    ), dtype=np.float64)\n")
    w("    strain_index = np.array((\n" + _tuple_lines(sidx, 24) + "\n    ), dtype=np.int64)\n")
    w("    strain_value = np.array((\n" + _tuple_lines(sval) + "\n    ), dtype=np.float64)\n")
    if q4:
        qidx = [x for (i, j, k, l, _, _) in model.quartic for x in (i, j, k, l)]
        qe = [c.to_float() for (_, _, _, _, c, _) in model.quartic]
        qar = [c.to_float() for (_, _, _, _, _, c) in model.quartic]
        w("    quartic_index = np.array((\n" + _tuple_lines(qidx, 24) + "\n    ), dtype=np.int64).reshape(-1, 4)\n")
        w("    quartic_coef = np.array((\n" + _tuple_lines([v for p in zip(qe, qar) for v in p]) +
          "\n    ), dtype=np.float64).reshape(-1, 2)\n")
    qa = ", quartic_index, quartic_coef" if q4 else ""
    w(f"    return quad, cubic_index, cubic_coef, rot_index, rot_coef, strain_index, strain_value{qa}\n\n\n")
    w("def mobility(viscosity_contrast):\n"
      "    \"\"\"Gamma_l(lambda) per mode, in state-vector order (derived from Lamb's solution).\"\"\"\n"
      f"    out = np.empty({n})\n")
    for l in degrees:
        w(f"    out[{first[l]}:{first[l] + count[l]}] = {mob_code[l]}  # l = {l}\n")
    w("    return out\n\n\n")
    w("def strain_coefficient(viscosity_contrast):\n"
      "    \"\"\"c(lambda) in du_2m/dt = c s e_2m.\"\"\"\n"
      f"    return {strain_code}\n")
    body = "".join(B)
    inputs = key.canonical_json()
    digest = json.loads(inputs)["source_sha256"]
    header = (
        "# Generated by harmonicvesicle codegen. Do not edit: regenerate with\n"
        f"#   python -m codegen --q-max {key.q_max}{'' if key.odd else ' --no-odd'}"
        f"{' --symmetric-only' if key.symmetric_only else ''} --hydrodynamics {key.hydrodynamics}"
        f" --energy-order {key.energy_order}\n"
        f"# inputs: {inputs}\n"
        f"# input_sha256: {hashlib.sha256(inputs.encode()).hexdigest()}\n"
        f"# codegen_version: {CODEGEN_VERSION}\n"
        f"# source_sha256: {digest}\n"
        f"# body_sha256: {hashlib.sha256(body.encode()).hexdigest()}\n"
        f"\"\"\"Spectral vesicle kernel data: q_max = {key.q_max}, {n} real modes, {len(model.cubic)} cubic couplings"
        + (f", {len(model.quartic)} quartic couplings (energy order 4)" if q4 else "") +
        ".\n\nThe drift and functionals are harmonicvesicle.spectral's; codegen.runtime_loader binds them.\n\"\"\"\n"
        f"INPUTS_JSON = {inputs!r}\nINPUT_SHA256 = {hashlib.sha256(inputs.encode()).hexdigest()!r}\n"
        f"CODEGEN_VERSION = {CODEGEN_VERSION!r}\nSOURCE_SHA256 = {digest!r}\n"
    )
    return header + BODY_MARKER + body


def emit(key: TruncationKey, out_dir: str | None = None) -> str:
    """Derive, render and write the module atomically; returns its path (reuses an identical file)."""
    key.validate()
    out_dir = out_dir or default_cache_dir()
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise TruncationError("--out", out_dir, "a writable directory", str(exc)) from None
    if not os.access(out_dir, os.W_OK):
        raise TruncationError("--out", out_dir, "a writable directory")
    text = render(build_model(key))
    path = os.path.join(out_dir, key.file_name())
    if os.path.exists(path):
        with open(path, encoding="utf-8") as fh:
            if fh.read() == text:
                return path
    fd, tmp = tempfile.mkstemp(prefix=".tmp_", suffix=".py", dir=out_dir)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
