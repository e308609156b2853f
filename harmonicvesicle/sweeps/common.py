"""What the reduced-model and the spectral sweeps share: the axes of a sweep file, the [numerics] checks,
the output checks and the atomic netCDF write.

Stage: sweeps (the sweep spec and the output of both sweep kinds). May import: numpy,
:mod:`harmonicvesicle.errors`, :mod:`harmonicvesicle.config` and :mod:`harmonicvesicle.io` (through their
packages); nothing else of the sweeps."""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from harmonicvesicle.config import FIELDS, INPUT_NAMES
from harmonicvesicle.errors import ParameterError
from harmonicvesicle.io import atomic_write

MAX_AXES = 2


@dataclass(frozen=True)
class Axis:
    name: str
    values: np.ndarray
    log: bool = False

    def __post_init__(self):
        object.__setattr__(self, "values", np.asarray(self.values, dtype=float))


# ------------------------------------------------------------------ axes
def range_axis_count(where: str, spec: Mapping[str, Any]) -> int:
    """The keys of a range axis {start, stop, num[, spacing]} checked; returns num."""
    unknown = set(spec) - {"start", "stop", "num", "spacing"}
    if unknown:
        raise ParameterError(f"{where}.{sorted(unknown)[0]}", None, None,
                             f"unknown key(s) {sorted(unknown)} in {where}; allowed: start, stop, num, spacing")
    for k in ("start", "stop", "num"):
        if k not in spec:
            raise ParameterError(f"{where}.{k}", None, None, f"{where} needs start, stop and num; {k} is missing")
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ParameterError(f"{where}.num", num, "integer >= 1",
                             f"{where}.num = {num!r} must be an integer >= 1 (an empty axis computes nothing)")
    return num


def axis_from_spec(name: str, spec: Any) -> Axis:
    where = f"axes.{name}"
    if name not in FIELDS or FIELDS[name].derived_only:
        raise ParameterError(where, name, None,
                             f"unknown axis parameter {name!r}; allowed: {', '.join(INPUT_NAMES)}")
    if isinstance(spec, (list, tuple)):
        if len(spec) == 0:
            raise ParameterError(where, spec, "a non-empty list", f"{where} is empty; give at least one value")
        vals = [FIELDS[name].check(v, origin=where) for v in spec]
        return Axis(name, np.array(vals), log=False)
    if isinstance(spec, dict):
        num = range_axis_count(where, spec)
        start = FIELDS[name].check(spec["start"], origin=f"{where}.start")
        stop = FIELDS[name].check(spec["stop"], origin=f"{where}.stop")
        spacing = spec.get("spacing", "linear")
        if spacing not in ("linear", "log"):
            raise ParameterError(f"{where}.spacing", spacing, "'linear' or 'log'")
        if spacing == "log":
            if start <= 0 or stop <= 0:
                raise ParameterError(f"{where}.start", start, "> 0 for log spacing")
            vals = np.geomspace(start, stop, num)
        else:
            vals = np.linspace(start, stop, num)
        return Axis(name, vals, log=spacing == "log")
    raise ParameterError(where, spec, None,
                         f"{where} must be a list of values or a table {{start, stop, num[, spacing]}}")


def axes_table(d: Mapping[str, Any], fixed: Mapping[str, Any], make_axis) -> tuple:
    """The [axes] table of a sweep file as Axis objects (1 to MAX_AXES axes, none of them also fixed)."""
    axes_raw = d.get("axes")
    if not isinstance(axes_raw, dict) or not axes_raw:
        raise ParameterError("axes", axes_raw, f"1 to {MAX_AXES} axes",
                             "the sweep needs an [axes] table with one or two axes")
    if len(axes_raw) > MAX_AXES:
        raise ParameterError("axes", list(axes_raw), f"1 to {MAX_AXES} axes",
                             f"{len(axes_raw)} axes given ({', '.join(axes_raw)}); a sweep has 1 or 2")
    axes = tuple(make_axis(k, v) for k, v in axes_raw.items())
    for a in axes:
        if a.name in fixed:
            raise ParameterError(f"axes.{a.name}", None, None,
                                 f"contradictory parameters: {a.name} is both fixed and an axis")
    return axes


# ------------------------------------------------------------------ [numerics]
# [numerics]: kind ("int" or "float"), lower bound, lower bound open?, upper bound, upper bound open?, and
# the allowed range as the error message states it. Every field of ClassifyOptions but the initial state.
# The bounds keep the compiled attractor search finite: outside them it divides by zero (n_meas_periods
# ~ 1e-300, atol ~ 1e300, counts truncated to 0) or never ends (rtol ~ 1e-300).
NUMERICS = {
    "rtol": ("float", 1e-15, False, 0.5, False, "a number in [1e-15, 0.5]"),
    "atol": ("float", 0.0, True, 1.0, False, "a number in (0, 1] (the state is a unit vector)"),
    "t_max_factor": ("float", 0.0, True, None, False, "a finite number > 0"),
    "max_steps": ("int", 1, False, 10 ** 12, False, "an integer >= 1"),
    "fp_tol": ("float", 0.0, True, 2.0, False, "a number in (0, 2] (a distance on the unit sphere)"),
    "cycle_tol": ("float", 0.0, True, None, False, "a finite number > 0"),
    "min_cycle_length": ("float", 0.0, True, None, False, "a finite number > 0"),
    "n_meas_periods": ("float", 1e-3, False, 1e4, False, "a number in [0.001, 10000]"),
    "n_samples": ("int", 2, False, 10 ** 7, False, "an integer >= 2"),
}


def check_numeric(name: str, v: Any):
    """The value of numerics.<name> with its type and range checked (int for counts, float otherwise)."""
    where = f"numerics.{name}"
    if name not in NUMERICS:
        raise ParameterError(where, v, None, f"unknown key {where}; allowed: {', '.join(sorted(NUMERICS))}")
    kind, lo, lo_open, hi, hi_open, allowed = NUMERICS[name]
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ParameterError(where, v, allowed)
        if hi is not None and v > hi:
            raise ParameterError(where, v, f"an integer in [{lo}, {hi}]")
        return int(v)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or (v <= lo if lo_open else v < lo) or (hi is not None and (v >= hi if hi_open else v > hi)):
        raise ParameterError(where, v, allowed)
    return float(v)


# ------------------------------------------------------------------ output
def check_writable(path: str | os.PathLike, field_name: str = "-o", *, overwrite: bool = True) -> Path:
    """Fail early (before computing) when the output cannot be written.

    ``overwrite=False`` also refuses an existing file ("PATH exists; pass --overwrite to replace it"),
    as ``harmonicvesicle run`` does; the default (True) accepts it, for the callers that replace
    their output atomically anyway.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ParameterError(field_name, str(path), None, f"output directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ParameterError(field_name, str(path), None, f"output directory {parent} is not writable")
    try:        # os.access says yes to root everywhere (and to /proc, /sys): create a file to know
        fd, probe = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ParameterError(field_name, str(path), None, f"output directory {parent} is not writable (cannot "
                             f"create {path}: {exc.strerror or exc})") from None
    if path.exists() and path.is_dir():
        raise ParameterError(field_name, str(path), None, f"output path {path} is a directory")
    if not overwrite and (path.exists() or path.is_symlink()):
        raise ParameterError(field_name, str(path), None, f"{path} exists; pass --overwrite to replace it")
    return path


def write_atomic(ds, path: str | os.PathLike) -> Path:
    """Write a dataset to netCDF through a temporary file in the same directory, then rename."""
    path = check_writable(path)
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
