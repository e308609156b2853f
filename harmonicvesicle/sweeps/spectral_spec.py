"""The spectral sweep's definitions: the constants of the sweep file and of a point's record, the search
options, the axes and the validated sweep (:class:`SpectralSweep`, with its identity).

Stage: sweeps (the sweep spec). May import: numpy, the standard library and harmonicvesicle.config (the
scene's own defaults and types; every module of the spectral sweep may import this one)."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from harmonicvesicle.config import OPTION_TABLES, Medium, Vesicle, options_of

TOP_KEYS = {"model", "flow", "scene", "fixed", "axes", "duration", "initial", "numerics"}
SCENE_TABLES = ("vesicle", "medium", "model", "run")
MAX_AXES = 2
MAX_POINTS = 1_000_000
Q_REPORT = (2, 3, 4, 5)               # the contour harmonics A_q a point reports
DEFAULT_DURATION = {"flow_periods": 20.0}
DURATION_UNITS = {"flow_periods": "flow periods 2 pi/omega (2 pi/s without vorticity)",
                  "tau": "tau = S Lambda/(2 omega)", "strain_times": "strain times 1/s"}
DEFAULT_RADIUS_UM = 10.0
# the defaults of the scene format (the Vesicle's and Medium's own), applied in this order where the inputs
# leave a quantity open; the radius, which a scene requires, is the sweep's own default
OPEN_DEFAULTS = (("temperature_K", Medium.temperature_K), ("viscosity_contrast", Vesicle.viscosity_contrast),
                 ("bending_rigidity_kT", Vesicle.bending_rigidity_kT), ("viscosity_mPa_s", Medium.viscosity_mPa_s),
                 ("radius_um", DEFAULT_RADIUS_UM))
VESICLE_INPUTS = ("radius_um", "excess_area", "reduced_volume", "viscosity_contrast", "bending_rigidity_kT",
                  "bending_rigidity_J")
MEDIUM_INPUTS = ("viscosity_mPa_s", "temperature_K")
FLOW_INPUTS = ("S", "Lambda", "chi", "omega_over_s", "strain_rate_per_s", "vorticity_per_s", "shear_rate_per_s")
INTEGER_FIELDS = {f"{table}.{name}" for table, cls in OPTION_TABLES.items() if table in SCENE_TABLES
                  for name, _, opt in options_of(cls) if opt.kind == "int"}
SEARCH_SAMPLES_PER_FLOW_TIME = 40     # samples of the noise-free search per min(1/s, 2 pi/omega)
REFINE_SAMPLES = 32                   # re-integrated samples across a Poincare return
DEFAULT_RETRIES = 2
STATUS_FLAGS = {"flag_values": np.array([0, 1, 2, 3, 4], dtype=np.int8),
                "flag_meanings": "fixed_point limit_cycle time_limit step_limit failed"}
ST_FIXED_POINT, ST_CYCLE, ST_TIME_LIMIT, ST_STEP_LIMIT, ST_FAILED = range(5)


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
                             "search": options_dict(self.search) if not self.noise else None},
                            sort_keys=True, default=float).encode())
        return h.hexdigest()


def options_dict(o):
    """A dataclass of options as a plain dict (field name -> value), as the point tasks carry it."""
    return {f.name: getattr(o, f.name) for f in fields(o)}
