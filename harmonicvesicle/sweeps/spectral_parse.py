"""The spectral sweep file: parsed from a dict or a TOML file, its names, axes, [duration], [numerics] and
[initial] validated, every point built (:mod:`harmonicvesicle.sweeps.spectral_points`) before anything runs.

Stage: sweeps (the sweep spec). May import: numpy, errors and config through their packages, and the
sweeps' :mod:`~harmonicvesicle.sweeps.common`, :mod:`~harmonicvesicle.sweeps.spectral_spec` and
:mod:`~harmonicvesicle.sweeps.spectral_points`."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Mapping

import numpy as np

from harmonicvesicle.config import FIELDS, INPUT_NAMES
from harmonicvesicle.errors import ParameterError
from harmonicvesicle.sweeps.common import axes_table, axis_from_spec, check_numeric, range_axis_count
from harmonicvesicle.sweeps.spectral_points import _build_point
from harmonicvesicle.sweeps.spectral_spec import (DEFAULT_DURATION, DURATION_UNITS, INTEGER_FIELDS, MAX_POINTS,
                                                  NUMERIC_KEYS, SCENE_TABLES, TOP_KEYS, Axis, SearchOptions,
                                                  SpectralSweep)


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
        a = axis_from_spec(name, spec)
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
    o = SearchOptions()
    if not isinstance(num, dict):
        raise ParameterError("numerics", num, "a table of setting = value")
    vals = {}
    for k, v in num.items():
        if k not in NUMERIC_KEYS:
            raise ParameterError(f"numerics.{k}", v, None,
                                 f"unknown key numerics.{k}; allowed: {', '.join(NUMERIC_KEYS)}")
        vals[k] = check_numeric(k, v)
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


def _base_scene(d: Mapping[str, Any]) -> dict:
    """The [scene] table checked: the scene format without [[flow]] and [output]."""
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
    return base


def _check_contradictions(base, fixed, axes, flow: str):
    """A quantity set in two places, or omega_over_s set against flow = 'shear', is refused."""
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


def _run_length(d: Mapping[str, Any], fixed, base) -> tuple:
    """(noise, duration, search options): a noisy sweep's [duration], a noise-free one's [numerics] and [initial]."""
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
    return noise, duration, search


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
    base = _base_scene(d)
    fixed = d.get("fixed", {})
    if not isinstance(fixed, dict):
        raise ParameterError("fixed", fixed, "a table of parameter = value")
    for k in fixed:
        _check_name(f"fixed.{k}", k)
    axes = axes_table(d, fixed, _axis)
    _check_contradictions(base, fixed, axes, flow)
    n_points = int(np.prod([a.values.size for a in axes]))
    if n_points > MAX_POINTS:
        raise ParameterError("axes", n_points, f"<= {MAX_POINTS} grid points")
    noise, duration, search = _run_length(d, fixed, base)
    sw = SpectralSweep(fixed=dict(fixed), axes=axes, base=base, flow=flow, duration=duration, search=search,
                       points=(), noise=noise, source=source)
    points = tuple(_build_point(sw, idx) for idx in np.ndindex(*sw.shape))
    return replace(sw, points=points)


def load_spectral_sweep(path) -> SpectralSweep:
    from harmonicvesicle.config import read_toml

    d, text = read_toml(path, "sweep file")
    return spectral_sweep_from_dict(d, source=text)
