"""The constants of a spectral sweep: the sweep file's tables, the reported harmonics, the record's status flags.

Stage: sweeps (the sweep spec). May import: numpy only (every sweeps module may import this one)."""

from __future__ import annotations

import numpy as np

TOP_KEYS = {"model", "flow", "scene", "fixed", "axes", "duration", "initial", "numerics"}
SCENE_TABLES = ("vesicle", "medium", "model", "run")
MAX_AXES = 2
MAX_POINTS = 1_000_000
Q_REPORT = (2, 3, 4, 5)               # the contour harmonics A_q a point reports
DEFAULT_DURATION = {"flow_periods": 20.0}
DURATION_UNITS = {"flow_periods": "flow periods 2 pi/omega (2 pi/s without vorticity)",
                  "tau": "tau = S Lambda/(2 omega)", "strain_times": "strain times 1/s"}
DEFAULT_RADIUS_UM = 10.0
# the defaults of the scene format, applied in this order where the inputs leave a quantity open
OPEN_DEFAULTS = (("temperature_K", 295.0), ("viscosity_contrast", 1.0), ("bending_rigidity_kT", 25.0),
                 ("viscosity_mPa_s", 1.1), ("radius_um", DEFAULT_RADIUS_UM))
VESICLE_INPUTS = ("radius_um", "excess_area", "reduced_volume", "viscosity_contrast", "bending_rigidity_kT",
                  "bending_rigidity_J")
MEDIUM_INPUTS = ("viscosity_mPa_s", "temperature_K")
FLOW_INPUTS = ("S", "Lambda", "chi", "omega_over_s", "strain_rate_per_s", "vorticity_per_s", "shear_rate_per_s")
INTEGER_FIELDS = {"model.q_max", "model.energy_order", "run.ensemble", "run.seed", "run.chunk_samples"}
SEARCH_SAMPLES_PER_FLOW_TIME = 40     # samples of the noise-free search per min(1/s, 2 pi/omega)
REFINE_SAMPLES = 32                   # re-integrated samples across a Poincare return
DEFAULT_RETRIES = 2
STATUS_FLAGS = {"flag_values": np.array([0, 1, 2, 3, 4], dtype=np.int8),
                "flag_meanings": "fixed_point limit_cycle time_limit step_limit failed"}
ST_FIXED_POINT, ST_CYCLE, ST_TIME_LIMIT, ST_STEP_LIMIT, ST_FAILED = range(5)
