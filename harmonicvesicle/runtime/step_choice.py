"""The step of a flow segment, chosen by accuracy: the pilot runs of the plan, and their cache.

Stage: runtime (called by :func:`harmonicvesicle.runtime.plan.make_plan` only). May import model,
solvers, observe, kernels (the cache directory) and io (atomic writes).

The pilots are deterministic (fixed seeds): the same bound problem, flow, sampling, stepper and tolerances
give the same step and the same measurements. :func:`cached_accuracy_step` keeps each choice in
``<cache>/pilots/<digest>.json`` (the kernel cache's directory), the digest taken over every input of the
pilot: every array and number of the bound problem, the flow, the record interval, the stepper, the
tolerances, the ensemble and duration caps, and the sources of the code the pilot runs (model, solvers,
observe, this module) with the numpy and numba versions. A repeated run, a ``--resume`` and every sweep point
with the same problem and flow read the choice instead of running the pilots again; a file that cannot be read
or does not match its digest is computed again and replaced. HARMONICVESICLE_PILOT_CACHE=0 turns the cache off.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

from harmonicvesicle.io import atomic_write_bytes
from harmonicvesicle.kernels import cache_directory
from harmonicvesicle.model import sphere_state
from harmonicvesicle.observe import regime_from_inclination, section_observables
from harmonicvesicle.runtime.loop import beyond_small_deformation, numerical_failure
from harmonicvesicle.solvers import STEPPERS, FlowProtocol, max_stable_step


PILOT_MAX_RECORDS = 20_000       # the pilots' records (their interval a multiple of the run's beyond this)
NOISY_PILOT_REALIZATIONS = 8     # the noisy pilot's ensemble
NOISY_PILOT_HALVINGS = 4         # at most this many halvings for the noisy pilot's stability
PILOT_MAX_DEFORMATION = 0.8      # the accuracy pilot's validity bound on max |r/r0 - 1|


def accuracy_step(problem, strain_rate: float, vorticity: float, *, record_dt: float, stepper: str,
                  tol_theta: float = 0.01, tol_relative: float = 0.02, q_obs: int = 6, max_halvings: int = 10,
                  ensemble: int | None = None, duration: float | None = None):
    """The step of a segment for the run as it will run: chosen by accuracy (:func:`_accurate_step`), then,
    for a noisy run, halved until a short noisy pilot of the same scheme loses no realisation to a numerical
    failure (:func:`_stable_with_noise`; at most ``ensemble`` realisations over at most ``duration``, the
    run's own, when given). Returns (step, what was measured)."""
    h, info = _accurate_step(problem, strain_rate, vorticity, record_dt=record_dt, stepper=stepper,
                             tol_theta=tol_theta, tol_relative=tol_relative, q_obs=q_obs, max_halvings=max_halvings)
    if problem.thermal > 0:
        h, info["noisy_pilot"] = _stable_with_noise(problem, h, strain_rate, vorticity, record_dt, stepper,
                                                    ensemble=ensemble, duration=duration)
    return h, info


PILOT_CACHE_FORMAT = 1


def _digest_into(h, obj) -> None:
    """Feed ``obj`` (arrays, numbers, strings, tuples, lists, dataclasses of them) into the hash ``h``."""
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        h.update(f"nd{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    elif dataclasses.is_dataclass(obj):
        h.update(type(obj).__name__.encode())
        for f in dataclasses.fields(obj):
            if f.init:
                h.update(f.name.encode())
                _digest_into(h, getattr(obj, f.name))
    elif isinstance(obj, (tuple, list)):
        h.update(f"seq{len(obj)}".encode())
        for x in obj:
            _digest_into(h, x)
    elif obj is None or isinstance(obj, (bool, int, float, str, np.floating, np.integer)):
        h.update(repr(obj).encode())
    else:
        raise TypeError(f"cannot digest {type(obj).__name__}")


@functools.lru_cache(maxsize=1)
def _code_digest() -> str:
    """sha256 of the sources the pilots run (model, solvers, observe, this module) and the numpy/numba versions;
    read once per process."""
    import numba

    pkg = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(f"numpy {np.__version__} numba {numba.__version__}".encode())
    files = [Path(__file__).resolve()] + sorted(p for d in ("model", "solvers", "observe")
                                                for p in (pkg / d).glob("*.py"))
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def pilot_key(problem, strain_rate: float, vorticity: float, **settings) -> str:
    """The digest of every input of :func:`accuracy_step` (module docstring)."""
    h = hashlib.sha256(f"pilot {PILOT_CACHE_FORMAT} {_code_digest()}".encode())
    _digest_into(h, problem)
    _digest_into(h, (float(strain_rate), float(vorticity)))
    for k in sorted(settings):
        h.update(k.encode())
        _digest_into(h, settings[k])
    return h.hexdigest()


def cached_accuracy_step(problem, strain_rate: float, vorticity: float, *, cache_dir: str | None = None,
                         **settings):
    """:func:`accuracy_step` through the pilot cache (module docstring): (step, what was measured, whether it
    came from the cache)."""
    if os.environ.get("HARMONICVESICLE_PILOT_CACHE", "1") == "0":
        return (*accuracy_step(problem, strain_rate, vorticity, **settings), False)
    key = pilot_key(problem, strain_rate, vorticity, **settings)
    path = Path(cache_directory(cache_dir)) / "pilots" / f"{key}.json"
    try:
        doc = json.loads(path.read_text())
        if doc["format"] == PILOT_CACHE_FORMAT and doc["key"] == key:
            return float(doc["step"]), doc["info"], True
    except (OSError, ValueError, KeyError, TypeError):
        pass                                   # missing or unreadable: computed again and replaced
    step, info = accuracy_step(problem, strain_rate, vorticity, **settings)
    doc = {"format": PILOT_CACHE_FORMAT, "key": key, "step": step, "info": info}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, json.dumps(doc).encode(), fsync=False)
    except OSError:
        pass                                   # a cache that cannot be written only costs the pilots again
    return step, info, False


def _pilot_records(strain_rate: float, record_dt: float) -> tuple[int, float]:
    """The pilots' record count and interval: 20 strain times 1/s (at least 40 records), at most
    PILOT_MAX_RECORDS records (the interval then a multiple of the run's)."""
    n_rec = max(40, math.ceil(20.0 / max(strain_rate, 1e-12) / record_dt)) if strain_rate > 0 else 40
    m = math.ceil(n_rec / PILOT_MAX_RECORDS)
    return math.ceil(n_rec / m), record_dt * m


def _stable_with_noise(problem, h: float, strain_rate: float, vorticity: float, record_dt: float, stepper: str,
                       ensemble: int | None = None, duration: float | None = None):
    """Halve ``h`` until NOISY_PILOT_REALIZATIONS noisy realisations of the run's scheme, from the run's initial
    state over the pilot's records, have no numerical failure (runtime.loop.numerical_failure; at most
    NOISY_PILOT_HALVINGS halvings). Returns the step and the pilot's record.

    The pilot is never larger than the run it serves: at most ``ensemble`` realisations over at most
    ``duration`` (t_kappa; the run's, when given). A pilot as large as the run costs more than the run's own
    retries would (a realisation that fails is started again from its chunk at half its step, runtime.loop),
    and it cannot see a failure the run would not meet itself."""
    from harmonicvesicle.solvers import DEFAULT_MAX_DEFORMATION, realization_streams

    n_rec, rec_dt = _pilot_records(strain_rate, record_dt)
    if duration is not None:
        n_rec = max(1, min(n_rec, int(duration / rec_dt * (1 + 1e-12))))
    n_real = NOISY_PILOT_REALIZATIONS if ensemble is None else max(1, min(NOISY_PILOT_REALIZATIONS, ensemble))
    flow = FlowProtocol.constant(strain_rate, vorticity)
    start = sphere_state(problem)
    if beyond_small_deformation(problem.modes, start, DEFAULT_MAX_DEFORMATION):
        return h, {"realizations": 0, "records": 0, "halvings": 0, "failures": [],
                   "note": "the initial shape is beyond the small-deformation bound: no noisy pilot"}
    u0 = np.repeat(start[None], n_real, axis=0)
    failures = []
    for halvings in range(NOISY_PILOT_HALVINGS + 1):
        step = h / 2 ** halvings
        r = STEPPERS[stepper].advance(problem, u0.copy(), t0=0.0, record_dt=rec_dt, n_records=n_rec, flow=flow,
                                      streams=realization_streams(2 ** 31 - 1, n_real),
                                      status=np.zeros((n_real, 3)),
                                      max_deformation=DEFAULT_MAX_DEFORMATION, step=step)
        n_bad = sum(numerical_failure(row, DEFAULT_MAX_DEFORMATION) for row in r.status)
        failures.append(int(n_bad))
        if n_bad == 0:
            break
    return step, {"realizations": n_real, "records": n_rec, "halvings": halvings, "failures": failures}


def _accurate_step(problem, strain_rate: float, vorticity: float, *, record_dt: float, stepper: str,
                   tol_theta: float = 0.01, tol_relative: float = 0.02, q_obs: int = 6, max_halvings: int = 10):
    """The step of a segment chosen by accuracy, not by stability alone (times in t_kappa).

    Start from the largest stable step (``max_stable_step`` at the segment's flow, fitted into the
    sample interval) and halve it until halving once more moves the noise-free observables of a pilot
    run by less than the tolerances: the mean and the rms of theta by less than ``tol_theta`` [rad],
    the mean of every contour harmonic A_q, 2 <= q <= q_obs, by less than ``tol_relative`` times the
    mean A_2, and the experiments' regime not at all, over the second half of the pilot (the first
    half is the transient from the initial shape). The pilot is
    the deterministic part of the scheme the run uses, from the run's initial state, over 20 strain
    times 1/s (at least 40 samples). Without flow a quarter of the stability limit is taken: there is
    nothing to resolve but the equilibrium law, whose O(h) bias (measured against an exact reference,
    studies/fixed_area_law.py) is up to 3 % at the odd degrees at the limit and about 1 % at a
    quarter of it. Returns (step, what was measured).
    """
    start = sphere_state(problem)
    h = max_stable_step(problem, strain_rate, vorticity, start)
    h = record_dt / math.ceil(record_dt / h * (1 - 1e-12))
    if beyond_small_deformation(problem.modes, start, PILOT_MAX_DEFORMATION):
        # every pilot would stop at its first record, at any step: nothing to compare (the run reports it)
        return h, {"rule": f"the stability limit (the initial shape is beyond max |r/r0 - 1| = "
                           f"{PILOT_MAX_DEFORMATION:g}: no pilot can measure the step)", "stable_step": h}
    if strain_rate == 0.0 and vorticity == 0.0:
        # nothing to resolve but the equilibrium law, whose O(h) bias at the stability limit is up to
        # 3 % at the odd degrees and falls below ~1 % at a quarter of it (studies/fixed_area_law.py)
        return h / 4, {"rule": "a quarter of the stability limit (no flow: the fixed-area law's O(h) bias)",
                       "stable_step": h}
    quiet = problem.with_thermal(0.0)
    n_rec, record_dt_run = _pilot_records(strain_rate, record_dt)
    record_dt = record_dt_run                       # the run's interval, or a multiple of it for long pilots
    flow = FlowProtocol.constant(strain_rate, vorticity)
    u0 = sphere_state(quiet)[None]

    def pilot(step):
        every = int(round(record_dt / step))
        r = STEPPERS[stepper].advance(quiet, u0.copy(), t0=0.0, record_dt=record_dt, n_records=n_rec, flow=flow,
                                      streams=[np.random.default_rng(0)], status=np.zeros((1, 3)),
                                      max_deformation=PILOT_MAX_DEFORMATION, step=record_dt / every)
        if not r.ok:
            return None
        obs = section_observables(quiet.modes, r.u[0, n_rec // 2:], 1.0, q_obs)
        return obs.theta, obs.amplitudes

    coarse = pilot(h)
    measured = {"rule": f"halving moves mean and rms theta by < {tol_theta:g} rad, mean A_q by < "
                        f"{tol_relative:g} <A_2> and not the regime (noise-free pilot, {n_rec} samples)",
                "stable_step": h}
    for _ in range(max_halvings):
        fine = pilot(h / 2)
        if coarse is not None and fine is not None:
            d_theta = max(abs(float(np.mean(coarse[0]) - np.mean(fine[0]))),
                          abs(float(np.std(coarse[0]) - np.std(fine[0]))))
            d_amp = float(np.max(np.abs(coarse[1][:, 2:].mean(axis=0) - fine[1][:, 2:].mean(axis=0)))
                          / np.mean(fine[1][:, 2]))
            same = regime_from_inclination(coarse[0]) == regime_from_inclination(fine[0])
            if d_theta <= tol_theta and d_amp <= tol_relative and same:
                return h, {**measured, "halvings": round(math.log2(measured["stable_step"] / h)),
                           "theta_change_rad": d_theta, "amplitude_change": d_amp}
        h /= 2
        coarse = fine
    return h, {**measured, "halvings": max_halvings, "note": "tolerance not reached"}
