"""Phase diagrams of the spectral model: sweeps over scenes, resumable, on a local pool or a dask cluster.

Stage: studies front end (``harmonicvesicle sweep`` with ``model = "spectral"``). A sweep file names a
base scene and the axes; every grid point is a scene with one constant flow, built and validated
(:func:`harmonicvesicle.config.scene.scene_from_dict`) before anything is computed. Each point is then either

* noise free (``model.noise = false``): an attractor search like the reduced models' (Poincare
  returns at the maxima of n_z of the l = 2 modes mapped to the reduced models' unit vector, fixed
  points by stationarity or by a spiral contracting into a focus, cycles by repeating returns;
  TT / TT_negative_psi / TR / TU by the sign of psi and the winding of the longitude 2 psi), so that a
  q_max = 2 sweep reads like an LTV sweep; or
* with noise: an ensemble run as ``harmonicvesicle run`` runs it (its plan, stepper, per-segment
  accuracy step, energy monitor, observers and :func:`harmonicvesicle.runtime.run.analyse`), reduced to the
  fractions of realisations and of time in each regime, mean and rms theta, mean A_2..A_5, the period
  and the most frequent regime.

Every finished point is written at once to ``OUT.nc.part/`` (one ``.npz`` per point, atomically) with
the sweep's identity (``sweep.json``); ``--resume`` computes only the points missing there, and the
finished file (written aside, renamed) is the same whatever the interruptions. Points run in a local
process pool (``multiprocessing.Pool``: a worker that dies is replaced by the pool and its point is
submitted again) or, with a scheduler address, on a dask.distributed cluster (``retries`` of
``Client.submit``; the scheduler reschedules the tasks of a worker that died).

Sweep file::

    model = "spectral"
    flow = "shear"                  # optional: omega_over_s = 1 (a Lambda axis then moves the vesicle)
    [scene.vesicle]                 # the scene format without [[flow]] and [output]
    excess_area = 0.64              # radius_um defaults to 10 (it sets the seconds, not the regimes)
    [scene.model]
    q_max = 6
    [scene.run]
    ensemble = 8
    seed = 1
    [fixed]                         # flow groups and vesicle/medium inputs, or dotted scene fields
    "model.energy" = "auto"
    [axes]                          # one or two
    S = { start = 2.0, stop = 40.0, num = 12, spacing = "log" }
    Lambda = { start = 0.6, stop = 3.0, num = 16 }
    [duration]                      # run length of each noisy point: the longest of those given
    flow_periods = 20               # 2 pi/omega (2 pi/s without vorticity); also tau = ..., strain_times = ...
    [initial]                       # noise free only: the reduced models' initial state (radians)
    [numerics]                      # noise free only: rtol, atol, t_max_factor, fp_tol, cycle_tol, ...
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from harmonicvesicle import __version__
from harmonicvesicle.errors import ParameterError
from harmonicvesicle.config import FIELDS, INPUT_NAMES, resolve
from harmonicvesicle.runtime import progress_bar
from harmonicvesicle.observe import REGIME_FLAG_MEANINGS, REGIME_FLAG_VALUES, TR, TT, TT_NEGATIVE_PSI, TU, UNDETERMINED, regime_name
from harmonicvesicle.sweeps.noisy_point import _noisy_point, _tau_of
from harmonicvesicle.sweeps.spectral_spec import (DEFAULT_DURATION, DEFAULT_RADIUS_UM, DEFAULT_RETRIES, DURATION_UNITS,
                                                  FLOW_INPUTS, INTEGER_FIELDS, MAX_AXES, MAX_POINTS, MEDIUM_INPUTS,
                                                  OPEN_DEFAULTS, Q_REPORT, REFINE_SAMPLES, SCENE_TABLES,
                                                  SEARCH_SAMPLES_PER_FLOW_TIME, ST_CYCLE, ST_FAILED, ST_FIXED_POINT,
                                                  ST_STEP_LIMIT, ST_TIME_LIMIT, STATUS_FLAGS, TOP_KEYS, VESICLE_INPUTS)


@dataclass(frozen=True)
class SearchOptions:
    """The noise-free attractor search (times in tau; names and meaning as the reduced models' ClassifyOptions).

    ``cycle_tol`` is looser than the reduced models' 1e-6: the returns are located on re-integrated samples
    (quadratic interpolation, about 1e-7 of the state), not on the integrator's dense output."""

    rtol: float = 1e-8
    atol: float = 1e-10
    t_max_factor: float = 500.0      # time limit = t_max_factor / min(S, 1) tau
    max_steps: int = 3_000_000
    fp_tol: float = 1e-5             # stationarity: the scaled state moves less than this over a chunk
    cycle_tol: float = 1e-5          # Poincare-return mismatch (with extrapolation) that counts as a cycle
    min_cycle_length: float = 1e-3   # path length per period below which a "cycle" is a spiral into a focus
    n_meas_periods: float = 2.0
    n_samples: int = 512
    Theta0: float = 0.1
    psi0: float = math.pi / 4


NUMERIC_KEYS = ("rtol", "atol", "t_max_factor", "max_steps", "fp_tol", "cycle_tol", "min_cycle_length",
                "n_meas_periods", "n_samples")


@dataclass(frozen=True)
class Axis:
    name: str
    values: np.ndarray
    log: bool = False


@dataclass(frozen=True)
class SpectralSweep:
    """A validated spectral sweep: every point's scene (as a dict) and what it resolved to."""

    fixed: Mapping[str, Any]
    axes: tuple
    base: Mapping[str, Any]                 # the [scene] table
    flow: str
    duration: Mapping[str, float]
    search: SearchOptions
    points: tuple                           # per point (C order): dict(scene=..., groups=..., where=...)
    noise: bool
    source: str = ""
    model: str = "spectral"

    @property
    def shape(self) -> tuple:
        return tuple(a.values.size for a in self.axes)

    @property
    def identity(self) -> str:
        """sha256 of what determines the results (the points' scenes and the search options)."""
        h = hashlib.sha256()
        h.update(json.dumps({"points": [p["scene"] for p in self.points], "axes": [a.name for a in self.axes],
                             "search": _asdict(self.search) if not self.noise else None},
                            sort_keys=True, default=float).encode())
        return h.hexdigest()


def _asdict(o):
    return {f.name: getattr(o, f.name) for f in fields(o)}


# ------------------------------------------------------------------ parsing
def _is_scene_field(name: str) -> bool:
    from harmonicvesicle.config import MEDIUM_KEYS, MODEL_KEYS, RUN_KEYS, VESICLE_KEYS

    table, _, key = name.partition(".")
    allowed = {"vesicle": VESICLE_KEYS, "medium": MEDIUM_KEYS, "model": MODEL_KEYS, "run": RUN_KEYS}
    return table in allowed and key in allowed[table]


def _allowed_names() -> str:
    return (", ".join(INPUT_NAMES) + ", or a scene field such as model.q_max, model.energy, run.ensemble, "
            "vesicle.bending_rigidity_kT")


def _check_name(where: str, name: str):
    if "." in name:
        if not _is_scene_field(name):
            raise ParameterError(where, name, None,
                                 f"unknown scene field {where}; allowed: vesicle.*, medium.*, model.*, run.* fields of "
                                 f"the scene format (the flow is set by the sweep, the output by -o)")
        if name == "model.noise" and where.startswith("axes"):
            raise ParameterError(where, name, None,
                                 f"{where} cannot be an axis: a sweep is noisy or noise free (set model.noise in "
                                 "[fixed] or [scene.model])")
        return
    if name not in FIELDS or FIELDS[name].derived_only:
        raise ParameterError(where, name, None, f"unknown parameter {where}; allowed: {_allowed_names()}")


def _axis(name: str, spec: Any) -> Axis:
    where = f"axes.{name}"
    _check_name(where, name)
    if "." not in name:
        from harmonicvesicle.sweeps.reduced import _axis_from_spec

        a = _axis_from_spec(name, spec)
        return Axis(name, a.values, a.log)
    integer = name in INTEGER_FIELDS
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise ParameterError(where, spec, "a non-empty list", f"{where} is empty; give at least one value")
        for v in spec:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or (integer and not float(v).is_integer()):
                raise ParameterError(where, v, "integers" if integer else "finite numbers",
                                     f"{where} = {v!r}: an axis of a scene field takes "
                                     f"{'integers' if integer else 'finite numbers'} (set other values in [fixed])")
        vals = np.array([int(v) if integer else float(v) for v in spec])
        return Axis(name, vals, False)
    if isinstance(spec, dict):
        from harmonicvesicle.sweeps.reduced import range_axis_count
        num = range_axis_count(where, spec)
        for k in ("start", "stop"):
            v = spec[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{where}.{k}", v, "a finite number")
        spacing = spec.get("spacing", "linear")
        if spacing not in ("linear", "log"):
            raise ParameterError(f"{where}.spacing", spacing, "'linear' or 'log'")
        if spacing == "log" and (spec["start"] <= 0 or spec["stop"] <= 0):
            raise ParameterError(f"{where}.start", spec["start"], "> 0 for log spacing")
        vals = np.geomspace(spec["start"], spec["stop"], num) if spacing == "log" else \
            np.linspace(spec["start"], spec["stop"], num)
        if integer:
            if not np.allclose(vals, np.round(vals), rtol=0, atol=1e-9):
                raise ParameterError(where, spec, "integer values",
                                     f"{where}: start, stop and num give non-integer values {vals.tolist()}; "
                                     f"{name} takes integers")
            vals = np.round(vals).astype(int)
        return Axis(name, vals, spacing == "log")
    raise ParameterError(where, spec, None,
                         f"{where} must be a list of values or a table {{start, stop, num[, spacing]}}")


def _number(where, v, *, positive=True):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        raise ParameterError(where, v, "a finite number > 0")
    return float(v)


def _duration(d) -> dict:
    if d is None:
        return dict(DEFAULT_DURATION)
    if not isinstance(d, dict) or not d:
        raise ParameterError("duration", d, None,
                             f"[duration] must be a table with one or more of {', '.join(DURATION_UNITS)}")
    out = {}
    for k, v in d.items():
        if k not in DURATION_UNITS:
            raise ParameterError(f"duration.{k}", v, None,
                                 f"unknown key duration.{k}; allowed: {', '.join(DURATION_UNITS)} (the point runs "
                                 f"for the longest of those given)")
        out[k] = _number(f"duration.{k}", v)
    return out


def _search_options(num, init) -> SearchOptions:
    from harmonicvesicle.sweeps.reduced import _check_numeric

    o = SearchOptions()
    if not isinstance(num, dict):
        raise ParameterError("numerics", num, "a table of setting = value")
    vals = {}
    for k, v in num.items():
        if k not in NUMERIC_KEYS:
            raise ParameterError(f"numerics.{k}", v, None,
                                 f"unknown key numerics.{k}; allowed: {', '.join(NUMERIC_KEYS)}")
        vals[k] = _check_numeric(k, v)
    o = replace(o, **vals)
    if not isinstance(init, dict):
        raise ParameterError("initial", init, "a table with Theta and/or psi")
    unknown = set(init) - {"Theta", "psi"}
    if unknown:
        raise ParameterError(f"initial.{sorted(unknown)[0]}", None, None,
                             f"unknown key(s) {sorted(unknown)} in [initial]; allowed: Theta, psi")
    for nm, key in (("initial.Theta", "Theta"), ("initial.psi", "psi")):
        if key in init:
            v = init[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > math.pi / 2:
                raise ParameterError(nm, v, f"finite number in [-{math.pi / 2:g}, {math.pi / 2:g}]")
    return replace(o, Theta0=float(init.get("Theta", o.Theta0)), psi0=float(init.get("psi", o.psi0)))


def spectral_sweep_from_dict(d: Mapping[str, Any], source: str = "") -> SpectralSweep:
    """Validate a spectral sweep (the parsed TOML); every point's scene is built and checked here."""
    unknown = set(d) - TOP_KEYS
    if unknown:
        raise ParameterError(sorted(unknown)[0], None, None,
                             f"unknown key(s) {sorted(unknown)} in the sweep file; allowed: "
                             f"{', '.join(sorted(TOP_KEYS))}")
    flow = d.get("flow", "planar")
    if flow not in ("planar", "shear"):
        raise ParameterError("flow", flow, "'planar' or 'shear'")
    base = d.get("scene", {})
    if not isinstance(base, dict):
        raise ParameterError("scene", base, "a table (the scene format without [[flow]] and [output])")
    for k in base:
        if k in ("flow", "output"):
            raise ParameterError(f"scene.{k}", None, None,
                                 f"[scene.{k}] is not part of a sweep's base scene: the flow of every point comes from "
                                 f"[fixed]/[axes] and [duration], the output from -o")
        if k not in SCENE_TABLES + ("name",):
            raise ParameterError(f"scene.{k}", None, None,
                                 f"unknown key scene.{k}; allowed: {', '.join(SCENE_TABLES)}, name")
    for t in SCENE_TABLES:
        if t in base and not isinstance(base[t], dict):
            raise ParameterError(f"scene.{t}", base[t], "a table")
    from harmonicvesicle.config import MEDIUM_KEYS, VESICLE_KEYS

    for t, keys in (("vesicle", VESICLE_KEYS), ("medium", MEDIUM_KEYS)):
        for k in base.get(t, {}):
            if k not in keys:
                raise ParameterError(f"scene.{t}.{k}", None, None,
                                     f"unknown key scene.{t}.{k}; allowed in [scene.{t}]: {', '.join(sorted(keys))}")
    fixed = d.get("fixed", {})
    if not isinstance(fixed, dict):
        raise ParameterError("fixed", fixed, "a table of parameter = value")
    for k in fixed:
        _check_name(f"fixed.{k}", k)
    from harmonicvesicle.sweeps.reduced import axes_table
    axes = axes_table(d, fixed, _axis)
    # a quantity set in two places (the base scene, [fixed], [axes], bare or dotted) is refused
    seen = {}
    for t in ("vesicle", "medium"):
        for k in base.get(t, {}):
            seen[k] = f"scene.{t}.{k}"
    for where, names in (("fixed", list(fixed)), ("axes", [a.name for a in axes])):
        for n in names:
            bare = n.split(".", 1)[1] if n.startswith(("vesicle.", "medium.")) else n
            if bare in seen:
                raise ParameterError(f"{where}.{n}", None, None,
                                     f"contradictory parameters: {bare} is set both by {seen[bare]} and by {where}.{n}")
            seen[bare] = f"{where}.{n}"
    if flow == "shear":
        for src in ("omega_over_s",):
            if src in seen and src in fixed and fixed[src] != 1.0:
                raise ParameterError("fixed.omega_over_s", fixed[src], "1 in simple shear",
                                     f"contradictory parameters: flow = 'shear' has omega_over_s = 1, but "
                                     f"fixed.omega_over_s = {fixed[src]:g}")
            if src in [a.name for a in axes]:
                raise ParameterError("axes.omega_over_s", None, None,
                                     "flow = 'shear' fixes omega_over_s = 1; it cannot be an axis")
    n_points = int(np.prod([a.values.size for a in axes]))
    if n_points > MAX_POINTS:
        raise ParameterError("axes", n_points, f"<= {MAX_POINTS} grid points")
    model_base = dict(base.get("model", {}))
    noise = fixed.get("model.noise", model_base.get("noise", True))
    if not isinstance(noise, bool):
        raise ParameterError("fixed.model.noise" if "model.noise" in fixed else "scene.model.noise", noise,
                             "true or false")
    if noise:
        for k in ("initial", "numerics"):
            if k in d:
                raise ParameterError(k, None, None,
                                     f"[{k}] applies to noise-free sweeps (model.noise = false): a noisy point runs as "
                                     f"its scene's run does, from the run's initial shape, for [duration]")
        duration = _duration(d.get("duration"))
        search = SearchOptions()
    else:
        if "duration" in d:
            raise ParameterError("duration", None, None,
                                 "[duration] sets the length of noisy runs; a noise-free point runs until its "
                                 "attractor "
                                 "is identified, at most numerics.t_max_factor / min(S, 1) tau")
        duration = {}
        search = _search_options(d.get("numerics", {}), d.get("initial", {}))
    sw = SpectralSweep(fixed=dict(fixed), axes=axes, base=base, flow=flow, duration=duration, search=search,
                       points=(), noise=noise, source=source)
    points = tuple(_build_point(sw, idx) for idx in np.ndindex(*sw.shape))
    return replace(sw, points=points)


def _where(sw, index) -> str:
    return ", ".join(f"{a.name} = {_fmt(a.values[i])}" for a, i in zip(sw.axes, index))


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)


def _build_point(sw: SpectralSweep, index: tuple) -> dict:
    """The scene (as a dict) of one grid point and its resolved groups; errors name the sweep's field."""
    from harmonicvesicle.config import SAMPLES_PER_FLOW_TIME, scene_from_dict

    where = _where(sw, index)
    settings = dict(sw.fixed)
    origin = {k: f"fixed.{k}" for k in sw.fixed}
    for a, i in zip(sw.axes, index):
        v = a.values[i]
        settings[a.name] = int(v) if isinstance(v, (np.integer,)) else (float(v) if isinstance(v, np.floating) else v)
        origin[a.name] = f"axes.{a.name}"
    inputs, src = {}, {}
    for t in ("vesicle", "medium"):
        for k, v in sw.base.get(t, {}).items():
            inputs[k], src[k] = v, f"scene.{t}.{k}"
    scene_fields = {}
    for k, v in settings.items():
        if k.startswith(("vesicle.", "medium.")):
            bare = k.split(".", 1)[1]
            inputs[bare], src[bare] = v, origin[k]
        elif "." in k:
            scene_fields[k] = (v, origin[k])
        else:
            inputs[k], src[k] = v, origin[k]
    if sw.flow == "shear":
        inputs["omega_over_s"], src["omega_over_s"] = 1.0, "flow = 'shear'"
    groups = _resolve_point(inputs, src, where)
    # the scene of the point
    model = dict(sw.base.get("model", {}))
    run = dict(sw.base.get("run", {}))
    for k, (v, _o) in scene_fields.items():
        t, key = k.split(".", 1)
        (model if t == "model" else run)[key] = v
    s, w = groups["strain_rate_per_s"], groups["vorticity_per_s"]
    noise = model.get("noise", True)
    if noise:
        units = {"flow_periods": 2 * math.pi / w if w > 0 else 2 * math.pi / s, "tau": groups["tau_s"],
                 "strain_times": 1.0 / s}
        dur = max(n * units[k] for k, n in sw.duration.items())
    else:
        dur = sw.search.t_max_factor / min(groups["S"], 1.0) * groups["tau_s"]
    if "sample_interval_s" in run and isinstance(run["sample_interval_s"], (int, float)) \
            and not isinstance(run["sample_interval_s"], bool) and run["sample_interval_s"] > 0:
        dt = float(run["sample_interval_s"])
        n = max(2, math.ceil(dur / dt * (1 - 1e-12)))
    else:
        target = min(1.0 / s, 2 * math.pi / w if w > 0 else math.inf) / SAMPLES_PER_FLOW_TIME
        n = max(50, math.ceil(dur / target * (1 - 1e-12)))
        dt = dur / n
        run["sample_interval_s"] = dt
    scene = {"name": sw.base.get("name", "") or "spectral sweep point",
             "vesicle": {"radius_um": groups["radius_um"], "excess_area": groups["excess_area"],
                         "viscosity_contrast": groups["viscosity_contrast"],
                         "bending_rigidity_kT": groups["bending_rigidity_kT"]},
             "medium": {"viscosity_mPa_s": groups["viscosity_mPa_s"], "temperature_K": groups["temperature_K"]},
             "flow": [{"duration_s": n * dt, "strain_rate_per_s": s, "vorticity_per_s": w, "label": where}],
             "model": model, "run": run}
    try:
        sc = scene_from_dict(scene)
    except ParameterError as e:
        f = e.field
        if f in origin:
            blame = origin[f]
        elif f.startswith("flow"):
            blame = "duration"
        elif "." in f and f.split(".", 1)[1] in src and f.startswith(("vesicle.", "medium.")):
            blame = src[f.split(".", 1)[1]]
        else:
            blame = f"scene.{f}"
        raise ParameterError(blame, e.value, e.allowed, f"{blame}: {e} (at {where})") from None
    if sc.model.noise != noise:
        raise AssertionError("noise flag mismatch")
    return {"scene": scene, "groups": groups, "where": where, "index": [int(i) for i in index]}


def _resolve_point(inputs: dict, src: dict, where: str) -> dict:
    def attempt(vals):
        try:
            return resolve(vals)
        except ParameterError as e:
            name = src.get(e.field, e.field)
            raise ParameterError(name, e.value, e.allowed, f"{e} (at {where})") from None

    vals = dict(inputs)
    r = attempt(vals)
    for name, default in OPEN_DEFAULTS:
        if name not in r:
            vals[name] = default
            r = attempt(vals)
    for need, hint in (("excess_area", "scene.vesicle.excess_area (or reduced_volume)"),
                       ("strain_rate_per_s", "S (or chi, or strain_rate_per_s) in [fixed] or [axes]"),
                       ("vorticity_per_s", "Lambda (or omega_over_s) in [fixed] or [axes], or flow = 'shear'")):
        if need not in r:
            raise ParameterError(need, None, None,
                                 f"the sweep does not determine {need} (at {where}); add {hint}")
    if r["strain_rate_per_s"] <= 0:
        raise ParameterError("S", r.get("S"), "> 0", f"the flow of a point needs a strain rate > 0 (at {where})")
    if "S" not in r or "Lambda" not in r:
        raise ParameterError("S", None, None, f"the sweep does not determine S and Lambda (at {where})")
    return {k: float(v) for k, v in r.items()}


def load_spectral_sweep(path) -> SpectralSweep:
    from harmonicvesicle.config import read_toml

    d, text = read_toml(path, "sweep file")
    return spectral_sweep_from_dict(d, source=text)


def point_scene(sw: SpectralSweep, k: int):
    """The :class:`~harmonicvesicle.config.scene.Scene` of point k (flat C index); run.seed is the base seed + k."""
    from harmonicvesicle.config import scene_from_dict

    d = json.loads(json.dumps(sw.points[k]["scene"]))
    d["run"]["seed"] = int(d["run"].get("seed", 0)) + k
    return scene_from_dict(d)


# ------------------------------------------------------------------ one point
def _l2_indices(modes) -> tuple:
    idx = {}
    for i, (l, m) in enumerate(np.asarray(modes)):
        if l == 2 and m in (2, -2, 0):
            idx[int(m)] = i
    return idx[2], idx[-2], idx[0]


def _state_from_angles(P, Theta: float, psi: float) -> np.ndarray:
    """The l = 2 shape of the reduced models' mapping (docs/physics.md section 2) on the area constraint."""
    from harmonicvesicle.model import onto_area

    u = np.zeros(P.n_modes)
    i22, i2m2, i20 = _l2_indices(P.modes)
    u[i22] = math.cos(Theta) * math.cos(2 * psi)
    u[i2m2] = math.cos(Theta) * math.sin(2 * psi)
    u[i20] = -math.sin(Theta)
    return onto_area(P, u)


def _unit_vector(u, idx):
    """n = (a_22, a_2-2, -a_20)/|.|: the reduced models' (cos Theta cos 2psi, cos Theta sin 2psi, sin Theta)."""
    i22, i2m2, i20 = idx
    v = np.stack([u[..., i22], u[..., i2m2], -u[..., i20]], axis=-1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def compute_point(task: dict) -> dict:
    """Compute one grid point (a task: the sweep's point dict, k, the search options); returns its record."""
    t0 = time.perf_counter()
    fault = task.get("fault")
    if fault:
        _inject_fault(fault)
    from harmonicvesicle.config import scene_from_dict

    d = json.loads(json.dumps(task["point"]["scene"]))
    d["run"]["seed"] = int(d["run"].get("seed", 0)) + int(task["k"])
    scene = scene_from_dict(d)
    from harmonicvesicle.runtime import make_plan

    plan = make_plan(scene)
    if scene.model.noise:
        rec = _noisy_point(plan)
    else:
        rec = _search_point(plan, SearchOptions(**task["search"]), task["point"]["groups"])
    rec["point_wall_s"] = np.float64(time.perf_counter() - t0)
    rec["point_failed"] = np.int8(0)
    return rec


def _inject_fault(fault: dict):
    """Tests of the retries: the first attempt of a point dies (or raises); the marker file makes the next one run."""
    marker = Path(fault["marker"])
    if marker.exists():
        return
    marker.write_text(str(os.getpid()))
    if fault.get("kind") == "raise":
        raise RuntimeError("injected failure (test)")
    os._exit(3)


def _search_point(plan, opts: SearchOptions, groups: dict) -> dict:
    """The noise-free attractor search of one point (see the module docstring)."""
    from harmonicvesicle.solvers import OK, STEPPERS, integrate_deterministic
    from harmonicvesicle.observe import regime_from_inclination, section_observables

    sc = plan.scene
    P = plan.problem
    stepper = STEPPERS[plan.stepper]
    tk = plan.t_kappa_s
    tau = _tau_of(plan) / tk                          # tau in t_kappa
    s, w = float(plan.flow.strain_rate[0]), float(plan.flow.vorticity[0])
    dt = min(1.0 / s, 2 * math.pi / w if w > 0 else math.inf) / SEARCH_SAMPLES_PER_FLOW_TIME
    t_max = opts.t_max_factor / min(groups["S"], 1.0) * tau
    idx = _l2_indices(P.modes)
    scale = math.sqrt(sc.vesicle.excess_area / 2.0)
    u0 = _state_from_angles(P, opts.Theta0, opts.psi0)
    U = u0[None].copy()
    status = np.zeros((1, 3))
    rng = [np.random.default_rng(0)]
    chunk = max(20, min(400, math.ceil(4.0 * tau / dt)))     # samples per chunk: about 4 tau
    t = 0.0
    steps = 0
    hist_t = [0.0]
    hist_u = [u0.copy()]
    lon_prev = math.atan2(u0[idx[1]], u0[idx[0]])
    lon_hist = [lon_prev]
    path_hist = [0.0]
    secs = []       # (t, x, lon, path)
    result_status = ST_TIME_LIMIT
    period = math.nan
    winding = math.nan
    focus = None

    def run(U, t0, record_dt, n_records):
        return stepper.advance(P, U, t0=t0, record_dt=record_dt, n_records=n_records, flow=plan.flow, streams=rng,
                               status=status, max_deformation=sc.run.max_deformation, step=math.nan,
                               rtol=opts.rtol, atol=opts.atol)

    def refine(ta, ua, lon_a, path_a):
        """The maximum of n_z between ta and ta + 2 dt, on re-integrated samples."""
        tf = ta + np.linspace(0.0, 2 * dt, REFINE_SAMPLES + 1)
        r = integrate_deterministic(P, ua, tf, flow=plan.flow, rtol=opts.rtol, atol=opts.atol,
                                    max_deformation=sc.run.max_deformation, method=plan.stepper, t0=ta)
        uf = r.u[0]
        if not np.all(np.isfinite(uf)):
            return None
        nz = _unit_vector(uf, idx)[:, 2]
        j = int(np.clip(np.argmax(nz), 1, REFINE_SAMPLES - 1))
        y0, y1, y2 = nz[j - 1], nz[j], nz[j + 1]
        den = y0 - 2 * y1 + y2
        delta = 0.5 * (y0 - y2) / den if den != 0 else 0.0
        delta = float(np.clip(delta, -1.0, 1.0))
        c0, c1, c2 = 0.5 * delta * (delta - 1), 1 - delta * delta, 0.5 * delta * (delta + 1)
        us = c0 * uf[j - 1] + c1 * uf[j] + c2 * uf[j + 1]
        lon = lon_a + np.concatenate([[0.0], np.cumsum(_wrap(np.diff(np.arctan2(uf[:, idx[1]], uf[:, idx[0]]))))])
        x = uf / scale
        path = path_a + np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
        lon_s = c0 * lon[j - 1] + c1 * lon[j] + c2 * lon[j + 1]
        path_s = c0 * path[j - 1] + c1 * path[j] + c2 * path[j + 1]
        return tf[j] + delta * (tf[1] - tf[0]), us / scale, lon_s, path_s

    def cycle_found():
        n = len(secs)
        for k in range(1, 5):
            if n < 2 * k + 1:
                break
            x0, x1, x2 = secs[-1][1], secs[-1 - k][1], secs[-1 - 2 * k][1]
            d1 = float(np.linalg.norm(x0 - x1))
            d2 = float(np.linalg.norm(x1 - x2))
            if d1 >= opts.cycle_tol:
                continue
            noise = 100.0 * opts.rtol
            if d1 > noise and d2 > 0.0:
                mu = d1 / d2
                if mu >= 1.0 or d1 / (1.0 - mu) >= opts.cycle_tol:
                    continue
            if secs[-1][3] - secs[-1 - k][3] < opts.min_cycle_length:
                continue
            return secs[-1][0] - secs[-1 - k][0], (secs[-1][2] - secs[-1 - k][2]) / (2 * math.pi)
        return None

    def focus_found():
        """Returns contracting geometrically, their path per period too: a spiral into a stable focus."""
        if len(secs) < 5:
            return False
        d = [float(np.linalg.norm(secs[-i][1] - secs[-i - 1][1])) for i in range(1, 4)]
        p = [secs[-i][3] - secs[-i - 1][3] for i in range(1, 4)]
        if min(d) <= 0 or min(p) <= 0:
            return False
        mu1, mu2 = d[0] / d[1], d[1] / d[2]
        nu1 = p[0] / p[1]
        return mu1 < 0.98 and abs(mu1 - mu2) < 0.1 * mu1 and abs(nu1 - mu1) < 0.1 * mu1 and p[0] < 1.0

    while True:
        if t >= t_max - 1e-12 * t_max:
            result_status = ST_TIME_LIMIT
            break
        if steps >= opts.max_steps:
            result_status = ST_STEP_LIMIT
            break
        k = max(1, min(chunk, int(math.ceil((t_max - t) / dt - 1e-9))))
        r = run(U, t, dt, k)
        steps += int(r.n_steps[0])
        if status[0, 0] != OK or not np.all(np.isfinite(r.u[0])):
            result_status = ST_FAILED
            break
        ts = t + dt * (np.arange(k) + 1)
        new_u = r.u[0]
        lon_new = lon_hist[-1] + np.cumsum(_wrap(np.diff(np.concatenate(
            [[lon_hist[-1]], np.arctan2(new_u[:, idx[1]], new_u[:, idx[0]])]))))
        xall = np.concatenate([hist_u[-1][None], new_u]) / scale
        path_new = path_hist[-1] + np.cumsum(np.linalg.norm(np.diff(xall, axis=0), axis=1))
        T = np.concatenate([hist_t[-2:], ts])
        UU = np.concatenate([np.array(hist_u[-2:]), new_u])
        LON = np.concatenate([lon_hist[-2:], lon_new])
        PATH = np.concatenate([path_hist[-2:], path_new])
        nz = _unit_vector(UU, idx)[:, 2]
        off = len(T) - k
        for j in range(max(1, off - 1), len(T) - 1):
            if nz[j - 1] < nz[j] >= nz[j + 1]:
                sec = refine(T[j - 1], UU[j - 1], LON[j - 1], PATH[j - 1])
                if sec is not None and (not secs or sec[0] > secs[-1][0] + 1e-9 * dt):
                    secs.append(sec)
        hist_t = list(T[-2:])
        hist_u = list(UU[-2:])
        lon_hist = list(LON[-2:])
        path_hist = list(PATH[-2:])
        t = float(ts[-1])
        cyc = cycle_found()
        if cyc is not None:
            period, winding = cyc
            result_status = ST_CYCLE
            break
        if focus_found():
            # the focus itself, by Aitken extrapolation of the returns x_j = x* + c mu^j (the state at the
            # end of the stretch still circles it, with the sign of psi possibly the other one)
            x1, x0, xm = secs[-1][1], secs[-2][1], secs[-3][1]
            mu = float(np.linalg.norm(x1 - x0) / np.linalg.norm(x0 - xm))
            focus = (x1 + (x1 - x0) * mu / (1.0 - mu)) * scale
            result_status = ST_FIXED_POINT
            break
        x = new_u / scale
        if k >= 2 and float(np.max(np.linalg.norm(x - x[-1], axis=1))) < opts.fp_tol:
            result_status = ST_FIXED_POINT
            break
    regime = UNDETERMINED
    u_end = U[0].copy()
    if result_status == ST_FIXED_POINT:
        if focus is not None:
            u_end = focus
        states = u_end[None]
        psi = 0.5 * math.atan2(u_end[idx[1]], u_end[idx[0]])
        regime = TT if psi > 0 else TT_NEGATIVE_PSI
    elif result_status in (ST_CYCLE, ST_TIME_LIMIT, ST_STEP_LIMIT):
        window = opts.n_meas_periods * period if result_status == ST_CYCLE else 0.1 * max(t, dt)
        r = run(U, t, window / opts.n_samples, opts.n_samples)
        steps += int(r.n_steps[0])
        states = r.u[0]
        if not np.all(np.isfinite(states)):
            result_status = ST_FAILED
            states = u_end[None]
        elif result_status == ST_CYCLE:
            regime = TU if abs(winding) >= 0.5 else TR
    else:
        states = u_end[None]
    n = _unit_vector(states, idx)
    psi_t = 0.5 * np.arctan2(n[:, 1], n[:, 0])
    Theta_t = np.arcsin(np.clip(n[:, 2], -1, 1))
    obs = section_observables(P.modes, states, sc.vesicle.radius_um, max(Q_REPORT))
    th = np.asarray(obs.theta).reshape(-1)
    emp = int(regime_from_inclination(th)) if th.size >= 2 else (TT if th[0] > 0 else TR)
    if result_status == ST_FAILED:
        emp = UNDETERMINED
    cyc_T = period / tau if result_status == ST_CYCLE else math.nan
    per = (2.0 * cyc_T / abs(winding) if regime == TU else cyc_T)
    tau_s = _tau_of(plan)
    A = np.asarray(obs.amplitudes).reshape(-1, max(Q_REPORT) + 1)[:, list(Q_REPORT)].mean(axis=0)
    return {
        "regime": np.int8(regime),
        "regime_empirical": np.int8(emp),
        "psi_mean": np.float64(psi_t.mean()),
        "psi_rms": np.float64(psi_t.std() if states.shape[0] > 1 else 0.0),
        "Theta_mean": np.float64(Theta_t.mean()),
        "theta_mean": np.float64(th.mean()),
        "theta_rms": np.float64(th.std() if th.size > 1 else 0.0),
        "A_mean": np.asarray(A, dtype=float),
        "period": np.float64(per),
        "period_s": np.float64(per * tau_s),
        "cycle_period": np.float64(cyc_T),
        "winding": np.float64(winding if result_status == ST_CYCLE else 0.0),
        "status": np.int8(result_status),
        "t_end": np.float64(t / tau),
        "n_steps": np.int64(steps),
    }


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def failed_record(sw: SpectralSweep, message: str) -> dict:
    """The record of a point whose every attempt failed (its worker died or it raised)."""
    rec = {k: np.asarray(v) for k, v in _template(sw).items()}
    rec["point_failed"] = np.int8(1)
    rec["point_message"] = np.asarray(message[:500])
    return rec


def _template(sw: SpectralSweep) -> dict:
    nan = np.float64(math.nan)
    nq = len(Q_REPORT)
    if sw.noise:
        n_real = 1
        return {"regime": np.int8(UNDETERMINED), "realization_fraction": np.full(3, math.nan),
                "undetermined_fraction": nan, "time_fraction": np.full(3, math.nan),
                "negative_inclination_fraction": nan, "steady_negative_fraction": nan, "theta_mean": nan,
                "theta_rms": nan, "theta_mean_spread": nan, "A_mean": np.full(nq, math.nan), "period": nan,
                "period_s": nan, "period_spread_s": nan, "period_count": np.int32(0), "regime_switches": nan,
                "n_realizations": np.int32(0), "n_stopped": np.int32(0), "step_s": nan, "n_steps": np.int64(0),
                "realization_regime": np.full(n_real, UNDETERMINED, dtype=np.int8), "point_wall_s": nan,
                "point_failed": np.int8(1)}
    return {"regime": np.int8(UNDETERMINED), "regime_empirical": np.int8(UNDETERMINED), "psi_mean": nan,
            "psi_rms": nan, "Theta_mean": nan, "theta_mean": nan, "theta_rms": nan, "A_mean": np.full(nq, math.nan),
            "period": nan, "period_s": nan, "cycle_period": nan, "winding": nan, "status": np.int8(ST_FAILED),
            "t_end": nan, "n_steps": np.int64(0), "point_wall_s": nan, "point_failed": np.int8(1)}


# ------------------------------------------------------------------ the partial store
def partial_dir(out) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".part")


class PointStore:
    """``OUT.nc.part/``: ``sweep.json`` (the sweep's identity) and one ``point_K.npz`` per finished point."""

    def __init__(self, out, sw: SpectralSweep):
        self.dir = partial_dir(out)
        self.sw = sw

    def identity(self) -> dict:
        return {"identity": self.sw.identity, "n_points": len(self.sw.points), "harmonicvesicle_version": __version__,
                "axes": [a.name for a in self.sw.axes]}

    def exists(self) -> bool:
        return self.dir.exists()

    def create(self):
        from harmonicvesicle.io import atomic_write_bytes

        self.dir.mkdir()
        atomic_write_bytes(self.dir / "sweep.json", json.dumps(self.identity(), indent=1).encode())

    def check(self):
        p = self.dir / "sweep.json"
        try:
            got = json.loads(p.read_text())
        except (OSError, ValueError):
            raise ParameterError("--resume", str(self.dir), None,
                                 f"{self.dir} is not the partial store of a spectral sweep (no readable sweep.json)") \
                from None
        want = self.identity()
        diff = [k for k in ("identity", "n_points", "axes") if got.get(k) != want.get(k)]
        if diff:
            raise ParameterError("--resume", str(self.dir), None,
                                 f"the partial store {self.dir} belongs to another sweep (its {', '.join(diff)} "
                                 "differ: "
                                 "other points, scenes or numerics); run it with its own sweep file, or pass "
                                 "--overwrite to discard it")

    def path(self, k: int) -> Path:
        return self.dir / f"point_{k:07d}.npz"

    def save(self, k: int, rec: dict):
        import io

        from harmonicvesicle.io import atomic_write_bytes

        buf = io.BytesIO()
        np.savez(buf, **{n: np.asarray(v) for n, v in rec.items()})
        atomic_write_bytes(self.path(k), buf.getvalue(), fsync=False)

    def load(self, k: int) -> dict | None:
        p = self.path(k)
        if not p.exists():
            return None
        try:
            with np.load(p, allow_pickle=False) as z:
                return {n: z[n] for n in z.files}
        except Exception:
            return None         # a damaged point (it cannot be: written atomically) is computed again

    def done(self) -> dict:
        out = {}
        for k in range(len(self.sw.points)):
            r = self.load(k)
            if r is not None and int(r.get("point_failed", 0)) == 0:
                out[k] = r
        return out

    def remove(self):
        shutil.rmtree(self.dir, ignore_errors=True)


# ------------------------------------------------------------------ execution
def _pool_init(queue):
    import numba

    numba.set_num_threads(1)
    global _START_QUEUE
    _START_QUEUE = queue


_START_QUEUE = None


def _pool_task(task):
    if _START_QUEUE is not None:
        _START_QUEUE.put((task["k"], task["attempt"], os.getpid()))
    return task["k"], task["attempt"], compute_point(task)


def _dask_task(task):
    import numba

    numba.set_num_threads(1)
    return compute_point(task)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:        # a zombie (dead, not yet reaped by the pool) counts as dead
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


def run_points(tasks: list, on_result, *, workers: int = 1, scheduler: str | None = None,
               retries: int = DEFAULT_RETRIES,
               progress: bool = False, scheduler_timeout: float = 10.0, stop_after: int | None = None):
    """Compute the tasks; ``on_result(k, record_or_None, message)`` as each finishes (None: every attempt failed).

    Local pool: ``multiprocessing.Pool`` (spawned workers, one numba thread each). The pool replaces a worker
    that dies; the point it was computing (known from the start notice every task sends) is submitted
    again, up to ``retries`` times. dask.distributed: ``Client.submit(..., retries=retries)``; a task whose
    worker died is rescheduled by the scheduler (``distributed.scheduler.allowed-failures``)."""
    bar = progress_bar(progress, len(tasks), "point", "sweep")
    finished = 0

    def report(k, rec, msg):
        nonlocal finished
        on_result(k, rec, msg)
        finished += 1
        if bar:
            bar.update()

    try:
        if scheduler:
            from harmonicvesicle.sweeps.reduced import _connect

            client = _connect(scheduler, scheduler_timeout)
            from distributed import as_completed

            with client, client.as_current():
                futs = {}
                for t in tasks:
                    f = client.submit(_dask_task, t, pure=False, retries=retries, key=f"hv-point-{t['k']}-{t['token']}")
                    futs[f] = t["k"]
                for f in as_completed(list(futs)):
                    k = futs[f]
                    try:
                        rec = f.result()
                        report(k, rec, "")
                    except Exception as e:              # retries spent, or the worker died too often
                        report(k, None, f"{type(e).__name__}: {' '.join(str(e).split())}")
                    if stop_after is not None and finished >= stop_after:
                        for g in futs:
                            g.cancel()
                        return
        elif workers <= 1:
            for t in tasks:
                rec, msg = None, ""
                for attempt in range(retries + 1):
                    try:
                        rec = compute_point({**t, "attempt": attempt})
                        break
                    except Exception as e:
                        msg = f"{type(e).__name__}: {' '.join(str(e).split())}"
                report(t["k"], rec, msg)
                if stop_after is not None and finished >= stop_after:
                    return
        else:
            _run_pool(tasks, report, workers, retries, lambda: stop_after is not None and finished >= stop_after)
    finally:
        if bar:
            bar.close()


def _run_pool(tasks, report, workers, retries, stop):
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    q = ctx.SimpleQueue()       # put() writes at once: the notice is out before the task can die
    by_k = {t["k"]: t for t in tasks}
    attempts = {k: 0 for k in by_k}
    running = {}            # k -> (attempt, pid)
    pending = {}            # (k, attempt) -> AsyncResult
    errors = {}
    pool = ctx.Pool(processes=workers, initializer=_pool_init, initargs=(q,))
    try:
        for t in tasks:
            pending[t["k"], 0] = pool.apply_async(_pool_task, ({**t, "attempt": 0},))
        while pending:
            while not q.empty():
                k, a, pid = q.get()
                if (k, a) in pending:
                    running[k] = (a, pid)
            progressed = False
            for key in list(pending):
                ar = pending[key]
                if not ar.ready():
                    continue
                progressed = True
                del pending[key]
                k, a = key
                running.pop(k, None)
                try:
                    _, _, rec = ar.get()
                    report(k, rec, "")
                except Exception as e:
                    errors[k] = f"{type(e).__name__}: {' '.join(str(e).split())}"
                    _again(pool, pending, by_k, attempts, k, retries, report, errors)
                if stop():
                    return
            for k, (a, pid) in list(running.items()):
                if (k, a) in pending and not _alive(pid):       # its worker died: the pool replaces it
                    del pending[k, a]
                    del running[k]
                    errors[k] = f"its worker (process {pid}) died"
                    _again(pool, pending, by_k, attempts, k, retries, report, errors)
            if not progressed:
                time.sleep(0.05)
    finally:
        pool.terminate()
        pool.join()


def _again(pool, pending, by_k, attempts, k, retries, report, errors):
    if attempts[k] < retries:
        attempts[k] += 1
        pending[k, attempts[k]] = pool.apply_async(_pool_task, ({**by_k[k], "attempt": attempts[k]},))
    else:
        report(k, None, errors.get(k, "failed"))


def ensure_kernels(sw: SpectralSweep):
    """Every truncation the sweep needs, generated once (here, before any worker starts)."""
    from harmonicvesicle.kernels import kernel_for

    keys = {}
    for k in range(len(sw.points)):
        sc = point_scene(sw, k)
        keys[repr(sc.truncation())] = sc.truncation()
    for key in keys.values():
        kernel_for(key)
    return list(keys)


def run_spectral_sweep(sw: SpectralSweep, out, *, resume: bool = False, overwrite: bool = False,
                       workers: int | None = None, scheduler: str | None = None, retries: int = DEFAULT_RETRIES,
                       progress: bool = False, stop_after_points: int | None = None, faults: dict | None = None,
                       log=None):
    """Compute the sweep into ``out`` (netCDF, atomically), through the partial store ``out.part/``.

    Returns the finished dataset, or None when ``stop_after_points`` stopped it (the store is kept).
    ``faults``: {k: {"marker": path[, "kind": "raise"]}} makes the first attempt of point k fail (tests)."""
    from harmonicvesicle.io import PathLock, PathBusyError
    from harmonicvesicle.sweeps.reduced import check_writable

    out = Path(out)
    check_writable(out, "-o", overwrite=True)
    store = PointStore(out, sw)
    if resume and overwrite:
        raise ParameterError("--resume", None, None, "--resume and --overwrite exclude each other")
    lock = PathLock(out)
    try:
        lock.acquire()
    except PathBusyError as e:
        raise ParameterError("-o", str(out), None, str(e)) from None
    try:
        if store.exists():
            if resume:
                store.check()
            elif overwrite:
                store.remove()
            else:
                raise ParameterError("-o", str(out), None,
                                     f"an interrupted sweep's partial store {store.dir} exists; pass --resume to "
                                     "continue "
                                     "it, or --overwrite to discard it and start afresh")
        elif resume:
            if out.exists():
                raise ParameterError("--resume", str(out), None, f"{out} is finished; nothing to resume")
            raise ParameterError("--resume", str(out), None, f"nothing to resume: no partial store {store.dir}")
        if out.exists() and not overwrite:
            raise ParameterError("-o", str(out), None, f"{out} exists; pass --overwrite to replace it")
        ensure_kernels(sw)
        if not store.exists():
            store.create()
        done = store.done()
        t0 = time.perf_counter()
        token = sw.identity[:12]
        tasks = [{"point": sw.points[k], "k": k, "search": _asdict(sw.search), "token": token, "attempt": 0,
                  **({"fault": faults[k]} if faults and k in faults else {})}
                 for k in range(len(sw.points)) if k not in done]
        failed = {}

        def on_result(k, rec, msg):
            if rec is None:
                rec = failed_record(sw, msg)
                failed[k] = msg
            store.save(k, rec)
            done[k] = rec

        if log:
            log(f"{len(sw.points) - len(tasks)} of {len(sw.points)} points already in {store.dir}; "
                f"computing {len(tasks)}")
        run_points(tasks, on_result, workers=workers or os.cpu_count() or 1, scheduler=scheduler, retries=retries,
                   progress=progress, stop_after=stop_after_points)
        if len(done) < len(sw.points):
            return None
        ds = assemble(sw, done, compute_time_s=time.perf_counter() - t0)
        from harmonicvesicle.sweeps.reduced import write_atomic

        write_atomic(ds, out)
        store.remove()
        return ds
    finally:
        lock.release()


# ------------------------------------------------------------------ the file
def _axis_attrs(a: Axis) -> dict:
    if a.name in FIELDS:
        f = FIELDS[a.name]
        return {"units": f.unit, "long_name": f.long_name, "spacing": "log" if a.log else "linear"}
    return {"units": "1", "long_name": f"scene field {a.name}", "spacing": "log" if a.log else "linear"}


def flow_kind(sw: SpectralSweep) -> str:
    """What a Lambda axis moves: simple shear (omega/s = 1) or a four-roll-mill scan (omega/s varies)."""
    ratio = np.array([p["groups"]["omega_over_s"] for p in sw.points])
    names = [a.name for a in sw.axes]
    if sw.flow == "shear":
        vals = {q: np.array([p["groups"][q] for p in sw.points]) for q in ("viscosity_contrast", "excess_area")}
        moved = [q for q, v in vals.items() if np.ptp(v) > 1e-12 * max(1.0, float(np.max(v)))]
        return ("simple shear (omega/s = 1)" + (f"; the vesicle changes along the grid ({', '.join(moved)})"
                                                 if moved else ""))
    if np.ptp(ratio) > 1e-12 * max(1.0, ratio.max()):
        return ("planar flow, four-roll-mill scan: omega/s varies from "
                f"{ratio.min():.4g} to {ratio.max():.4g}"
                + (" (a Lambda axis at fixed vesicle)" if "Lambda" in names else ""))
    return f"planar flow with omega/s = {ratio[0]:.6g}" + (" (simple shear)" if abs(ratio[0] - 1) < 1e-12 else "")


def assemble(sw: SpectralSweep, recs: Mapping[int, dict], compute_time_s: float = math.nan):
    """The sweep's dataset from the per-point records (the same records give the same dataset)."""
    import xarray as xr

    from harmonicvesicle.runtime import REGIME_CLASSES

    shape = sw.shape
    dims = tuple(a.name for a in sw.axes)
    n = len(sw.points)
    tmpl = _template(sw)
    keys = [k for k in tmpl if k not in ("point_message",)]
    if sw.noise:
        n_real = max([int(np.asarray(r["realization_regime"]).size) for r in recs.values()] + [1])
    grids = {}
    for name in keys:
        proto = np.asarray(tmpl[name])
        if name == "realization_regime":
            arr = np.full((n, n_real), UNDETERMINED, dtype=np.int8)
        else:
            if name in ("regime", "regime_empirical"):
                fill = UNDETERMINED
            elif name == "status":
                fill = ST_FAILED
            else:
                fill = 0 if proto.dtype.kind in "iu" else np.nan
            arr = np.full((n,) + proto.shape, fill, dtype=proto.dtype)
        for k, r in recs.items():
            v = np.asarray(r[name])
            if name == "realization_regime":
                arr[k, :v.size] = v
            else:
                arr[k] = v
        grids[name] = arr.reshape(shape + arr.shape[1:])
    flags = {"flag_values": REGIME_FLAG_VALUES, "flag_meanings": REGIME_FLAG_MEANINGS}
    C = ("regime_class",)
    Q = ("q",)
    R = ("realization",)
    long = _long_names(sw)
    data = {}
    for name, arr in grids.items():
        extra = C if name in ("realization_fraction", "time_fraction") else Q if name == "A_mean" else \
            R if name == "realization_regime" else ()
        attrs = dict(long[name])
        if name in ("regime", "regime_empirical", "realization_regime"):
            attrs.update(flags)
        if name == "status":
            attrs.update(STATUS_FLAGS)
        data[name] = (dims + extra, arr, attrs)
    groups = {}
    for q in ("S", "Lambda", "omega_over_s", "excess_area", "viscosity_contrast", "chi", "strain_rate_per_s",
              "vorticity_per_s", "tau_s", "radius_um", "bending_rigidity_kT", "viscosity_mPa_s"):
        groups[q] = np.array([p["groups"][q] for p in sw.points]).reshape(shape)
    for q, arr in groups.items():
        if q in dims:
            continue
        data[q] = (dims, arr, {"units": FIELDS[q].unit, "long_name": FIELDS[q].long_name + " at the point"})
    dur = np.array([p["scene"]["flow"][0]["duration_s"] for p in sw.points]).reshape(shape)
    dts = np.array([p["scene"]["run"]["sample_interval_s"] for p in sw.points]).reshape(shape)
    data["duration_s"] = (dims, dur, {"units": "s", "long_name": (
        "length of each point's run" if sw.noise else "time limit of the noise-free attractor search")})
    data["sample_interval_s"] = (dims, dts, {"units": "s", "long_name": "sample interval of the point's run"})
    msgs = {k: str(np.asarray(r["point_message"])) for k, r in recs.items() if "point_message" in r}
    coords = {a.name: (a.name, a.values, _axis_attrs(a)) for a in sw.axes}
    if sw.noise:
        coords["regime_class"] = ("regime_class", np.array(REGIME_CLASSES, dtype=np.int8),
                                  {"long_name": "regime class of the fractions", "units": "1", **flags})
        coords["realization"] = ("realization", np.arange(n_real, dtype=np.int32),
                                 {"long_name": "realisation", "units": "1"})
    coords["q"] = ("q", np.array(Q_REPORT, dtype=np.int32), {"long_name": "contour harmonic", "units": "1"})
    base_scene = json.loads(json.dumps(sw.points[0]["scene"]))
    attrs = {
        "title": "harmonicvesicle sweep of the spectral model" + (" with noise" if sw.noise else " (noise free)"),
        "model": "spectral",
        "noise": int(sw.noise),
        "flow": sw.flow,
        "flow_kind": flow_kind(sw),
        "fixed_parameters": json.dumps(dict(sw.fixed), default=str),
        "axes": json.dumps([a.name for a in sw.axes]),
        "base_scene": json.dumps(sw.base, sort_keys=True, default=str),
        "first_point_scene": json.dumps(base_scene, sort_keys=True),
        "duration": (json.dumps({k: {"value": v, "unit": DURATION_UNITS[k]} for k, v in sw.duration.items()})
                     + "; a point runs for the longest of these") if sw.noise else
        f"noise free: until the attractor is identified, at most numerics.t_max_factor = {sw.search.t_max_factor:g} "
        f"/ min(S, 1) tau",
        "search_options": json.dumps(_asdict(sw.search)) if not sw.noise else "",
        "seeds": "point k of the grid (C order over the axes) runs with run.seed = the base seed + k",
        "sweep_file": sw.source,
        "failed_points": json.dumps(msgs),
        "time_unit": "tau = S Lambda / (2 omega) (leading-order mode equations)",
        "harmonicvesicle_version": __version__,
        "Conventions": "CF-1.10",
        "compute_time_s": compute_time_s,
        "history": f"harmonicvesicle sweep ({time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())})",
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _long_names(sw) -> dict:
    rule = "the experiments' rule on theta (rms > pi/5 TU, else mean > rms TT, else TR)"
    L = {
        "A_mean": ("mean contour harmonic <A_q>, mean over the realisations" if sw.noise else
                   "mean contour harmonic A_q on the attractor", "um"),
        "theta_mean": ("mean inclination theta of the equatorial section, mean over the realisations" if sw.noise
                       else "mean inclination theta of the equatorial section on the attractor", "rad"),
        "theta_rms": ("rms deviation of theta from its mean, mean over the realisations" if sw.noise else
                      "rms deviation of theta on the attractor", "rad"),
        "period": ("period (the experiments' definition: TU one revolution, TR the oscillation) of the most frequent "
                   "regime's realisations, mean" if sw.noise else
                   "oscillation period as in the experiments: TR the cycle's period, TU one full revolution "
                   "(psi through 2 pi); NaN at fixed points", "tau"),
        "period_s": ("period (as `period`) in seconds", "s"),
        "n_steps": ("integration steps taken (summed over the realisations)", "1"),
        "point_wall_s": ("wall-clock time of the point (the only variable that differs between identical sweeps)", "s"),
        "point_failed": ("1 where every attempt of the point failed (see the attribute failed_points)", "1"),
    }
    if sw.noise:
        L.update({
            "regime": ("most frequent regime of the realisations by " + rule + " over the analysis window (a tie goes "
                       "to the class with more of the time, else undetermined)", "1"),
            "realization_fraction": ("fraction of the realisations in each regime class", "1"),
            "undetermined_fraction": ("fraction of the realisations without a regime (stopped, not finite)", "1"),
            "time_fraction": ("fraction of the time in each regime class (the rule on windows of "
                              "run.regime_window_periods flow periods), mean over the realisations", "1"),
            "negative_inclination_fraction": ("fraction of the windows with a steady negative inclination (part of TR)",
                                              "1"),
            "steady_negative_fraction": ("fraction of the realisations flagged steady_negative_inclination", "1"),
            "theta_mean_spread": ("standard deviation (ddof 1) of the realisations' mean theta", "rad"),
            "period_spread_s": ("standard deviation of those realisations' periods", "s"),
            "period_count": ("realisations of the most frequent regime with a finite period", "1"),
            "regime_switches": ("changes of the window regime, mean over the realisations", "1"),
            "n_realizations": ("realisations of the point", "1"),
            "n_stopped": ("realisations stopped early (validity or energy monitor)", "1"),
            "step_s": ("integrator step of the point (the run's accuracy rule unless run.step_s)", "s"),
            "realization_regime": ("regime of each realisation by " + rule, "1"),
        })
    else:
        L.update({
            "regime": ("regime of the attractor reached from the initial state (Poincare returns of the l = 2 "
                       "unit vector; fixed point TT if psi > 0 else TT_negative_psi; cycles TU if 2 psi winds, "
                       "else TR)", "1"),
            "regime_empirical": (rule + " on the attractor", "1"),
            "psi_mean": ("mean angle psi of the l = 2 modes (the reduced models' psi) on the attractor", "rad"),
            "psi_rms": ("rms deviation of psi on the attractor", "rad"),
            "Theta_mean": ("mean angle Theta of the l = 2 modes on the attractor", "rad"),
            "cycle_period": ("time after which the state repeats (NaN at fixed points)", "tau"),
            "winding": ("turns of the longitude 2 psi per period", "1"),
            "status": ("how the attractor search ended", "1"),
            "t_end": ("integration time used by the search", "tau"),
        })
    return {k: {"long_name": v[0], "units": v[1]} for k, v in L.items()}


# ------------------------------------------------------------------ plot
REGIME_COLORS = {-1: "#bbbbbb", 0: "#4477aa", 1: "#ee7733", 2: "#228833", 3: "#aa3377"}


def experimental_dividers(S):
    """docs/physics.md section 5: TT below Lambda = 1.32 (all S); TR/TU near Lambda = 1.32 + 0.3 S^0.35 (S > 0.75)."""
    S = np.asarray(S, dtype=float)
    return np.full_like(S, 1.32), np.where(S > 0.75, 1.32 + 0.3 * S ** 0.35, np.nan)


def plot_spectral_sweep(ds, path, *, dividers: bool = False):
    """Regime map (noise free) or, with noise, the time fractions blended and per class, with dividers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap, to_rgb
    from matplotlib.patches import Patch

    from harmonicvesicle.io import atomic_write

    axes = json.loads(ds.attrs["axes"])
    noise = bool(int(ds.attrs.get("noise", 1)))
    names = REGIME_FLAG_MEANINGS.split()
    title = f"spectral model ({'with noise' if noise else 'noise free'}); {ds.attrs['flow_kind']}"
    fixed = json.loads(ds.attrs["fixed_parameters"])
    if fixed:
        title += "; " + ", ".join(f"{k} = {v}" for k, v in fixed.items())

    def draw_dividers(ax, x, y, X, Y):
        if not dividers or {x, y} != {"S", "Lambda"}:
            return
        Sv = ds["S"].values
        Sf = np.geomspace(Sv.min(), Sv.max(), 200) if ds["S"].attrs.get("spacing") == "log" else \
            np.linspace(Sv.min(), Sv.max(), 200)
        tt, tu = experimental_dividers(Sf)
        for L, style, lab in ((tt, "k--", "experiments: TT/TR, Lambda = 1.32"),
                              (tu, "k-", "experiments: TR/TU, Lambda = 1.32 + 0.3 S^0.35")):
            px, py = (Sf, L) if x == "S" else (L, Sf)
            ax.plot(px, py, style, lw=1.5, label=lab)

    if len(axes) == 2:
        x, y = axes
        X, Y = ds[x].values.astype(float), ds[y].values.astype(float)

        def setup(ax):
            if ds[x].attrs.get("spacing") == "log":
                ax.set_xscale("log")
            if ds[y].attrs.get("spacing") == "log":
                ax.set_yscale("log")
            ax.set_xlabel(f"{x} [{ds[x].attrs.get('units', '1')}]")
            ax.set_ylabel(f"{y} [{ds[y].attrs.get('units', '1')}]")

        if noise:
            fig, axs = plt.subplots(2, 2, figsize=(12, 10))
            frac = ds["time_fraction"].transpose(y, x, "regime_class").values
            rgb = np.zeros(frac.shape[:2] + (3,))
            cols = [np.array(to_rgb(REGIME_COLORS[c])) for c in (TT, TR, TU)]
            f = np.nan_to_num(frac)
            tot = f.sum(axis=-1, keepdims=True)
            f = np.where(tot > 0, f / np.where(tot > 0, tot, 1), 0)
            for j in range(3):
                rgb += f[..., j, None] * cols[j]
            rgb[tot[..., 0] == 0] = to_rgb(REGIME_COLORS[-1])
            ax = axs[0, 0]
            ax.pcolormesh(X, Y, rgb, shading="nearest")
            reg = ds["regime"].transpose(y, x).values
            rf = ds["realization_fraction"].transpose(y, x, "regime_class").values
            for iy in range(Y.size):
                for ix in range(X.size):
                    c = int(reg[iy, ix])
                    lab = {TT: "T", TR: "R", TU: "U"}.get(c, "?")
                    share = np.nanmax(rf[iy, ix]) if np.any(np.isfinite(rf[iy, ix])) else np.nan
                    ax.text(X[ix], Y[iy], lab if not np.isfinite(share) or share >= 0.999 else f"{lab}{share:.1f}"[0:4],
                            ha="center", va="center", fontsize=5.5, color="k")
            setup(ax)
            draw_dividers(ax, x, y, X, Y)
            ax.set_title("time fractions blended (TT blue, TR orange, TU green);\nletter: most frequent "
                         "realisation regime, with its share where not unanimous", fontsize=8)
            handles = [Patch(color=REGIME_COLORS[c], label=names[c + 1]) for c in (TT, TR, TU, UNDETERMINED)]
            h2, l2 = ax.get_legend_handles_labels()
            ax.legend(handles=handles + h2, fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3)
            for ax, (j, c) in zip((axs[0, 1], axs[1, 0], axs[1, 1]), enumerate((TT, TR, TU))):
                m = ax.pcolormesh(X, Y, frac[..., j], shading="nearest", vmin=0, vmax=1, cmap="viridis")
                fig.colorbar(m, ax=ax, fraction=0.046)
                setup(ax)
                draw_dividers(ax, x, y, X, Y)
                ax.set_title(f"fraction of time in {names[c + 1]}", fontsize=9)
            fig.suptitle(title, fontsize=9)
        else:
            fig, ax = plt.subplots(figsize=(10, 5.5))
            codes = [-1, 0, 1, 2, 3]
            cmap = ListedColormap([REGIME_COLORS[c] for c in codes])
            norm = BoundaryNorm(np.arange(-1.5, 4.5, 1.0), cmap.N)
            ax.pcolormesh(X, Y, ds["regime"].transpose(y, x).values, cmap=cmap, norm=norm, shading="nearest")
            setup(ax)
            draw_dividers(ax, x, y, X, Y)
            handles = [Patch(color=REGIME_COLORS[c], label=n) for c, n in zip(codes, names)]
            h2, _ = ax.get_legend_handles_labels()
            ax.legend(handles=handles + h2, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
            ax.set_title(title, fontsize=9)
    else:
        x = axes[0]
        ds = ds.sortby(x)
        X = ds[x].values.astype(float)
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
        a1.plot(X, ds["theta_mean"].values, "k-", lw=1, label="mean theta")
        a1.fill_between(X, ds["theta_mean"] - ds["theta_rms"], ds["theta_mean"] + ds["theta_rms"], color="k",
                        alpha=0.15, label="mean +- rms")
        R = ds["regime"].values
        for i in range(X.size):
            lo = X[i] if i == 0 else 0.5 * (X[i - 1] + X[i])
            hi = X[i] if i == X.size - 1 else 0.5 * (X[i] + X[i + 1])
            a1.axvspan(lo, hi, color=REGIME_COLORS[int(R[i])], alpha=0.35, lw=0)
        a1.set_ylabel("theta [rad]")
        a1.legend(fontsize=7)
        if noise:
            for j, c in enumerate((TT, TR, TU)):
                a2.plot(X, ds["time_fraction"].values[:, j], "-o", ms=3, color=REGIME_COLORS[c],
                        label=f"time in {names[c + 1]}")
                a2.plot(X, ds["realization_fraction"].values[:, j], ":s", ms=3, color=REGIME_COLORS[c],
                        label=f"realisations in {names[c + 1]}")
            a2.set_ylabel("fraction")
            a2.set_ylim(-0.02, 1.02)
        else:
            a2.plot(X, ds["period"].values, "k.-", label="period [tau]")
            a2.set_ylabel("period [tau]")
        a2.legend(fontsize=7)
        if ds[x].attrs.get("spacing") == "log":
            a2.set_xscale("log")
        a2.set_xlabel(f"{x} [{ds[x].attrs.get('units', '1')}]")
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130, format=path.suffix[1:] or "png"))
    finally:
        plt.close(fig)
    return path


def summary_counts(ds) -> dict:
    counts = {}
    for code in ds["regime"].values.ravel():
        counts[regime_name(code)] = counts.get(regime_name(code), 0) + 1
    return counts
