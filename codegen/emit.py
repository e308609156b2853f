"""Emission of a numba module for a truncation key (stage: codegen -> kernel).

The emitted file is a build artefact: never edited, named by the sha256 of
its inputs, with a header recording the inputs, their hash, the codegen
version and the sha256 of the body (checked by ``runtime_loader``). Output is
byte-identical for identical inputs (no timestamps, sorted tables, floats
printed with ``repr`` of the correctly rounded value of the exact surd).

Two code styles exist for the coupling sums: ``table`` (sparse coefficient
arrays passed as arguments to one loop) and ``straight`` (one statement per
coefficient). ``table`` is the default; codegen/NOTES.md has the measurements.
"""

from __future__ import annotations

import hashlib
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


def render(model: SpectralModel, style: str = "table") -> str:
    """Source text of the module (header + body)."""
    if style not in ("table", "straight"):
        raise ValueError(f"style = {style!r}; allowed: table, straight")
    key = model.key
    q4 = key.energy_order == 4
    if q4 and style != "table":
        raise ValueError("style = 'straight' is emitted for energy order 3 only (tables are faster to compile)")
    # energy order 4: quartic tables appended to tables() and to the functional signatures;
    # everything below is unchanged (byte for byte) for energy order 3
    qa = ", quartic_index, quartic_coef" if q4 else ""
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
    B = []
    w = B.append
    w("import math\n\nimport numpy as np\nfrom numba import njit\n\n")
    w(f"N_MODES = {n}\nN_CUBIC = {len(model.cubic)}\n" + (f"N_QUARTIC = {len(model.quartic)}\nENERGY_ORDER = 4\n" if q4 else "")
      + f"Q_MAX = {key.q_max}\nSTYLE = {style!r}\n\n\n")
    w("def mode_table():\n    \"\"\"(l, m) of every real mode, in state-vector order.\"\"\"\n")
    w("    return np.array((\n" + _tuple_lines([v for p in zip(ls, ms) for v in p], 16) +
      "\n    ), dtype=np.int64).reshape(-1, 2)\n\n\n")
    w("def tables():\n    \"\"\"Coefficient tables, passed as arguments to the jitted functions:\n\n"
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
    w(f"    return quad, cubic_index, cubic_coef, rot_index, rot_coef, strain_index, strain_value{qa}\n\n\n")
    # mobility
    w("@njit(cache=True)\ndef mobility(viscosity_contrast):\n"
      "    \"\"\"Gamma_l(lambda) per mode (derived from Lamb's solution).\"\"\"\n"
      f"    out = np.empty({n})\n")
    for l in degrees:
        w(f"    out[{first[l]}:{first[l] + count[l]}] = {_rational_code(model.mobility_by_degree[l])}  # l = {l}\n")
    w("    return out\n\n\n")
    w("@njit(cache=True)\ndef strain_coefficient(viscosity_contrast):\n"
      "    \"\"\"c(lambda) in du_2m/dt = c s e_2m.\"\"\"\n"
      f"    return {_rational_code(model.strain_coef)}\n\n\n")
    # gradients
    w(f"@njit(cache=True)\ndef gradients(u, quad, cubic_index, cubic_coef{qa}, grad_energy, grad_area):\n"
      "    \"\"\"d(F/kappa)/du and d(A/r0^2)/du (volume held fixed through u_00), written into the outputs.\"\"\"\n"
      "    for i in range(u.shape[0]):\n"
      "        grad_energy[i] = 2.0 * quad[i, 0] * u[i]\n"
      "        grad_area[i] = 2.0 * quad[i, 1] * u[i]\n")
    if style == "table":
        w("    for t in range(cubic_index.shape[0]):\n"
          "        i = cubic_index[t, 0]\n        j = cubic_index[t, 1]\n        k = cubic_index[t, 2]\n"
          "        ce = cubic_coef[t, 0]\n        ca = cubic_coef[t, 1]\n"
          "        ujk = u[j] * u[k]\n        uik = u[i] * u[k]\n        uij = u[i] * u[j]\n"
          "        grad_energy[i] += ce * ujk\n        grad_energy[j] += ce * uik\n        grad_energy[k] += ce * uij\n"
          "        grad_area[i] += ca * ujk\n        grad_area[j] += ca * uik\n        grad_area[k] += ca * uij\n")
    else:
        for (i, j, k, _, _), e, a in zip(model.cubic, ce, ca):
            w(f"    grad_energy[{i}] += {e!r} * u[{j}] * u[{k}]\n    grad_energy[{j}] += {e!r} * u[{i}] * u[{k}]\n"
              f"    grad_energy[{k}] += {e!r} * u[{i}] * u[{j}]\n    grad_area[{i}] += {a!r} * u[{j}] * u[{k}]\n"
              f"    grad_area[{j}] += {a!r} * u[{i}] * u[{k}]\n    grad_area[{k}] += {a!r} * u[{i}] * u[{j}]\n")
    if q4:
        w("    for t in range(quartic_index.shape[0]):\n"
          "        i = quartic_index[t, 0]\n        j = quartic_index[t, 1]\n"
          "        k = quartic_index[t, 2]\n        l = quartic_index[t, 3]\n"
          "        ce = quartic_coef[t, 0]\n        ca = quartic_coef[t, 1]\n"
          "        ukl = u[k] * u[l]\n        uij = u[i] * u[j]\n"
          "        ujkl = u[j] * ukl\n        uikl = u[i] * ukl\n        uijl = uij * u[l]\n        uijk = uij * u[k]\n"
          "        grad_energy[i] += ce * ujkl\n        grad_energy[j] += ce * uikl\n"
          "        grad_energy[k] += ce * uijl\n        grad_energy[l] += ce * uijk\n"
          "        grad_area[i] += ca * ujkl\n        grad_area[j] += ca * uikl\n"
          "        grad_area[k] += ca * uijl\n        grad_area[l] += ca * uijk\n")
    w("\n\n")
    w(f"@njit(cache=True)\ndef _functional(u, quad, cubic_index, cubic_coef{qa}, col, constant):\n"
      "    s = constant\n    for i in range(u.shape[0]):\n        s += quad[i, col] * u[i] * u[i]\n"
      "    for t in range(cubic_index.shape[0]):\n"
      "        s += cubic_coef[t, col] * u[cubic_index[t, 0]] * u[cubic_index[t, 1]] * u[cubic_index[t, 2]]\n"
      + ("    for t in range(quartic_index.shape[0]):\n"
         "        s += quartic_coef[t, col] * u[quartic_index[t, 0]] * u[quartic_index[t, 1]] * "
         "u[quartic_index[t, 2]] * u[quartic_index[t, 3]]\n" if q4 else "") +
      "    return s\n\n\n")
    order_word = "quartic" if q4 else "cubic"
    w(f"@njit(cache=True)\ndef area(u, quad, cubic_index, cubic_coef{qa}):\n"
      f"    \"\"\"A/r0^2 to {order_word} order at fixed volume (4 pi + excess area).\"\"\"\n"
      f"    return _functional(u, quad, cubic_index, cubic_coef{qa}, 1, {float(model.area_constant)!r})\n\n\n")
    w(f"@njit(cache=True)\ndef energy(u, quad, cubic_index, cubic_coef{qa}):\n"
      f"    \"\"\"Helfrich energy F/kappa to {order_word} order at fixed volume.\"\"\"\n"
      f"    return _functional(u, quad, cubic_index, cubic_coef{qa}, 0, {float(model.energy_constant)!r})\n\n\n")
    w(f"@njit(cache=True)\ndef area_gradient(u, quad, cubic_index, cubic_coef{qa}):\n"
      "    ge = np.empty(u.shape[0])\n    ga = np.empty(u.shape[0])\n"
      f"    gradients(u, quad, cubic_index, cubic_coef{qa}, ge, ga)\n    return ga\n\n\n")
    w("@njit(cache=True)\ndef unconstrained_rates(u, strain_rate, vorticity, viscosity_contrast, rot_index, rot_coef,\n"
      "                        strain_index, strain_value, out):\n"
      "    \"\"\"Rotation plus strain forcing, in 1/s (flow u = s (y, x, 0) + omega (y, -x, 0)).\"\"\"\n"
      "    for i in range(u.shape[0]):\n        out[i] = 0.0\n"
      "    for t in range(rot_index.shape[0]):\n"
      "        out[rot_index[t, 0]] += vorticity * rot_coef[t] * u[rot_index[t, 1]]\n"
      "    c = strain_rate * strain_coefficient(viscosity_contrast)\n"
      "    for t in range(strain_index.shape[0]):\n        out[strain_index[t]] += c * strain_value[t]\n\n\n")
    w("@njit(cache=True)\ndef tension_of_rates(rates, gamma, mobility_factor, grad_energy, grad_area):\n"
      "    \"\"\"sigma r0^2/kappa keeping dA/dt = 0 for unconstrained rates (affine in the rates).\n\n"
      "    mobility_factor = kappa/(eta r0^3); returns 0 where the area gradient vanishes (sphere).\n    \"\"\"\n"
      "    num = 0.0\n    den = 0.0\n"
      "    for i in range(rates.shape[0]):\n"
      "        num += grad_area[i] * (rates[i] - mobility_factor * gamma[i] * grad_energy[i])\n"
      "        den += mobility_factor * gamma[i] * grad_area[i] * grad_area[i]\n"
      "    if den == 0.0:\n        return 0.0\n    return num / den\n\n\n")
    sig = ("u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius,\n"
           f"          quad, cubic_index, cubic_coef, rot_index, rot_coef, strain_index, strain_value{qa}")
    w(f"@njit(cache=True)\ndef drift_and_tension(u, strain_rate, vorticity, viscosity_contrast, bending_rigidity,\n"
      "                      viscosity, radius, quad, cubic_index, cubic_coef, rot_index, rot_coef, strain_index,\n"
      f"                      strain_value{qa}, out):\n"
      "    \"\"\"Deterministic du/dt (1/s) written into out; returns sigma r0^2/kappa. SI units.\"\"\"\n"
      "    n = u.shape[0]\n    ge = np.empty(n)\n    ga = np.empty(n)\n"
      f"    gradients(u, quad, cubic_index, cubic_coef{qa}, ge, ga)\n"
      "    unconstrained_rates(u, strain_rate, vorticity, viscosity_contrast, rot_index, rot_coef,\n"
      "                        strain_index, strain_value, out)\n"
      "    gamma = mobility(viscosity_contrast)\n"
      "    mf = bending_rigidity / (viscosity * radius ** 3)\n"
      "    sigma = tension_of_rates(out, gamma, mf, ge, ga)\n"
      "    for i in range(n):\n        out[i] -= mf * gamma[i] * (ge[i] + sigma * ga[i])\n"
      "    return sigma\n\n\n")
    w(f"@njit(cache=True)\ndef drift({sig}):\n"
      "    \"\"\"Deterministic du/dt in 1/s (SI inputs; u dimensionless real modes).\"\"\"\n"
      "    out = np.empty(u.shape[0])\n"
      "    drift_and_tension(u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity, radius,\n"
      f"                      quad, cubic_index, cubic_coef, rot_index, rot_coef, strain_index, strain_value{qa}, out)\n"
      "    return out\n\n\n")
    w(f"@njit(cache=True)\ndef tension({sig}):\n"
      "    \"\"\"sigma r0^2 / kappa of the deterministic drift.\"\"\"\n"
      "    out = np.empty(u.shape[0])\n"
      "    return drift_and_tension(u, strain_rate, vorticity, viscosity_contrast, bending_rigidity, viscosity,\n"
      "                             radius, quad, cubic_index, cubic_coef, rot_index, rot_coef, strain_index,\n"
      f"                             strain_value{qa}, out)\n\n\n")
    w("@njit(cache=True)\ndef noise_amplitudes(viscosity_contrast, viscosity, radius, thermal_energy):\n"
      "    \"\"\"sqrt(2 kT Gamma_l / (eta r0^3)) per real mode: <xi_i(t) xi_i(t')> = amplitude^2 delta(t - t').\"\"\"\n"
      "    return np.sqrt(2.0 * thermal_energy * mobility(viscosity_contrast) / (viscosity * radius ** 3))\n")
    body = "".join(B)
    inputs = key.canonical_json()
    header = (
        "# Generated by harmonicvesicle codegen. Do not edit: regenerate with\n"
        f"#   python -m codegen --q-max {key.q_max}{'' if key.odd else ' --no-odd'}"
        f"{' --symmetric-only' if key.symmetric_only else ''} --hydrodynamics {key.hydrodynamics}"
        f" --energy-order {key.energy_order}\n"
        f"# inputs: {inputs}\n"
        f"# input_sha256: {key.sha256()}\n"
        f"# codegen_version: {CODEGEN_VERSION}\n"
        f"# body_sha256: {hashlib.sha256(body.encode()).hexdigest()}\n"
        f"\"\"\"Spectral vesicle kernel: q_max = {key.q_max}, {n} real modes, {len(model.cubic)} cubic couplings, "
        + (f"{len(model.quartic)} quartic couplings (energy order 4), " if q4 else "") +
        f"style {style}.\"\"\"\n"
        f"INPUTS_JSON = {inputs!r}\nINPUT_SHA256 = {key.sha256()!r}\nCODEGEN_VERSION = {CODEGEN_VERSION!r}\n"
    )
    return header + BODY_MARKER + body


def emit(key: TruncationKey, out_dir: str | None = None, style: str = "table") -> str:
    """Derive, render and write the module atomically; returns its path (reuses an identical file)."""
    key.validate()
    out_dir = out_dir or default_cache_dir()
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise TruncationError("--out", out_dir, "a writable directory", str(exc)) from None
    if not os.access(out_dir, os.W_OK):
        raise TruncationError("--out", out_dir, "a writable directory")
    text = render(build_model(key), style)
    name = key.file_name() if style == "table" else key.file_name().replace(".py", "_straight.py")
    path = os.path.join(out_dir, name)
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
