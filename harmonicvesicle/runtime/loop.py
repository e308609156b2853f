"""The one run loop: advance -> monitor -> observe -> hand the chunk to its consumers.

Stage: runtime. Serves ``harmonicvesicle run``, every point of a noisy spectral sweep and the
studies. The loop reads only the plan; what is done with the records is up to the consumers it is
given (:class:`RecordBuffer` keeps them in memory for the analysis, the run's writer appends them to
the crash-safe file, a progress bar counts them). A chunk never crosses a change of the flow. The
energy monitor runs before the observers, so a record it stops is NaN in every observable.
May import model, solvers, observe and the runtime's monitors.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from harmonicvesicle.model import sphere_state
from harmonicvesicle.observe import section_observables
from harmonicvesicle.runtime.monitors import EXTRA_RECORDS, apply_energy_monitor, expansion_errors
from harmonicvesicle.solvers import (CONSTRAINT_FAILED, LEFT_SMALL_DEFORMATION, NON_FINITE, OK, STATUS_NAMES,
                                     STEPPERS, monitor_harmonics, realization_streams)

MAX_STEP_HALVINGS = 4            # a failing realisation is retried at h/2, h/4, h/8 and h/16 before it is lost
BLOWUP_FACTOR = 2.0              # max |r/r0 - 1| beyond this times max_deformation: a numerical blow-up


def numerical_failure(row, max_deformation: float) -> bool:
    """A stepper's failure that a smaller step can cure (see the module docstring)."""
    code = int(row[0])
    return code in (NON_FINITE, CONSTRAINT_FAILED) or (
        code == LEFT_SMALL_DEFORMATION and not row[2] <= BLOWUP_FACTOR * max_deformation)


def beyond_small_deformation(modes, u, max_deformation: float) -> bool:
    """Whether the shape u is already beyond max |r/r0 - 1| = max_deformation (the validity monitor's
    directions): a chunk that starts there fails at its first record whatever the step, so it is not retried."""
    return bool(np.max(np.abs(monitor_harmonics(modes) @ u)) > max_deformation)


@dataclass
class LoopState:
    """What the loop continues from: the ensemble's states, random streams, status rows, records made."""

    u: np.ndarray                  # (n_real, n_modes) state at record ``done``
    streams: list                  # one numpy Generator per realisation
    status: np.ndarray             # (n_real, 3): code, time, value (solvers.Status)
    done: int = 0                  # records made
    n_steps: int = 0               # steps taken by the adaptive steppers (0 for fixed steps)
    warned: set = field(default_factory=set)
    halvings: np.ndarray | None = None   # (n_real,) how often each realisation's step was halved (retries)

    def __post_init__(self):
        if self.halvings is None:
            self.halvings = np.zeros(self.u.shape[0], dtype=np.int64)

    @classmethod
    def fresh(cls, plan) -> "LoopState":
        """The start of a run: every realisation the sphere on the area, streams from the plan's seed."""
        n_real = plan.n_realizations
        return cls(np.repeat(sphere_state(plan.problem)[None], n_real, axis=0),
                   realization_streams(plan.seed, n_real), np.zeros((n_real, 3)))

    @property
    def all_stopped(self) -> bool:
        return bool(np.all(self.status[:, 0] != OK))


@dataclass(frozen=True)
class Chunk:
    """The records of one chunk, as every consumer receives them (dims (realization, time, ...))."""

    start: int                     # index of the first record
    time_s: np.ndarray             # (k,)
    theta: np.ndarray              # (n_real, k)
    amplitudes: np.ndarray         # (n_real, k, q_obs + 1), um
    tension: np.ndarray            # (n_real, k)
    segment: np.ndarray            # (k,) flow segment of each record
    modes: np.ndarray              # (n_real, k, n_modes)
    extras: dict                   # EXTRA_RECORDS: name -> (n_real, k)
    messages: tuple                # the monitors' notices of this chunk

    @property
    def size(self) -> int:
        return self.time_s.shape[0]


def observe_records(plan, u: np.ndarray):
    """theta (n_real, k) and A_q (n_real, k, q_obs + 1) in um of recorded states (NaN where not simulated)."""
    ok = np.all(np.isfinite(u), axis=-1)
    theta = np.full(u.shape[:2], np.nan)
    amps = np.full(u.shape[:2] + (plan.q_obs + 1,), np.nan)
    for e in range(u.shape[0]):      # one realisation at a time: its records do not depend on the ensemble size
        if np.any(ok[e]):
            obs = section_observables(plan.problem.modes, u[e, ok[e]], plan.radius_um, plan.q_obs)
            theta[e, ok[e]] = obs.theta
            amps[e, ok[e]] = obs.amplitudes
    return theta, amps


def segment_index(plan, t_s: np.ndarray) -> np.ndarray:
    """The flow segment of each record time."""
    starts = np.array([g["start_s"] for g in plan.segments])
    return (np.searchsorted(starts, t_s - 1e-9 * plan.sample_interval_s, side="right") - 1).astype(np.int32)


def _advance(plan, state: LoopState, idx: np.ndarray, k: int, step: float, t0: float):
    """Advance realisations ``idx`` by k records at ``step`` (their states updated); the stepper's result."""
    sub = len(idx) != state.u.shape[0]
    U = state.u[idx].copy() if sub else state.u
    streams = [state.streams[e] for e in idx] if sub else state.streams
    r = STEPPERS[plan.stepper].advance(plan.problem, U, t0=t0, record_dt=plan.sample_dt, n_records=k, flow=plan.flow,
                                       streams=streams, status=state.status[idx] if sub else state.status,
                                       max_deformation=plan.max_deformation, step=step)
    if sub:
        state.u[idx] = U
    return r


def _advance_with_retries(plan, state: LoopState, k: int, step: float, t0: float):
    """The chunk's records (u, sigma, status rows, steps) of every realisation, each at its own step (the
    segment's step halved ``state.halvings`` times); a realisation that fails numerically
    (:func:`numerical_failure`) is started again from the chunk's start at half its step, up to MAX_STEP_HALVINGS. Returns the records
    and the notices."""
    n_real = plan.n_realizations
    fixed = np.isfinite(step)
    start_u = state.u.copy()
    start_rng = [copy.deepcopy(g.bit_generator.state) for g in state.streams] if fixed else None
    factors = np.unique(state.halvings) if fixed else np.zeros(1, dtype=np.int64)
    u = np.full((n_real, k, state.u.shape[1]), np.nan)
    sigma = np.full((n_real, k), np.nan)
    rows = np.array(state.status, dtype=float, copy=True)
    n_steps = 0
    notices = []
    for h in factors:                       # one call per step size (one call when no realisation was retried)
        idx = np.nonzero(state.halvings == h)[0] if fixed else np.arange(n_real)
        r = _advance(plan, state, idx, k, step / 2.0 ** h if fixed else step, t0)
        u[idx], sigma[idx], rows[idx] = r.u, r.sigma, r.status
        n_steps += int(np.sum(r.n_steps)) if r.n_steps is not None else 0
    for e in range(n_real) if fixed else ():
        while (state.status[e, 0] == OK and numerical_failure(rows[e], plan.max_deformation)
                and state.halvings[e] < MAX_STEP_HALVINGS
                and not beyond_small_deformation(plan.problem.modes, start_u[e], plan.max_deformation)):
            why = STATUS_NAMES.get(int(rows[e, 0]), int(rows[e, 0]))
            state.halvings[e] += 1
            state.u[e] = start_u[e]
            state.streams[e].bit_generator.state = copy.deepcopy(start_rng[e])
            h_s = step / 2.0 ** state.halvings[e] * plan.t_kappa_s
            notices.append(f"realization {e} failed ({why}) in the chunk from t = {t0 * plan.t_kappa_s:.6g} s; "
                           f"started again from there at the step {h_s:.4g} s (halved {state.halvings[e]} times)")
            r = _advance(plan, state, np.array([e]), k, step / 2.0 ** state.halvings[e], t0)
            u[e], sigma[e], rows[e] = r.u[0], r.sigma[0], r.status[0]
    return u, sigma, rows, n_steps, notices


def advance_chunk(plan, state: LoopState, k: int, step: float) -> Chunk:
    """Advance the ensemble by k records at ``step`` (each realisation at its own, see the module docstring),
    run the energy monitor, observe; updates ``state``."""
    dt = plan.sample_dt
    t0 = state.done * dt
    u, sigma, rows, n_steps, notices = _advance_with_retries(plan, state, k, step, t0)
    for e in range(plan.n_realizations):
        if rows[e, 0] != OK and state.status[e, 0] == OK:
            state.status[e] = _absolute_row(rows[e], t0, step / 2.0 ** state.halvings[e])
    de, da = expansion_errors(plan.problem, plan.monitor, u, sigma)
    messages = apply_energy_monitor(plan.monitor, u, sigma, t0, dt, plan.max_deformation, state.status, de,
                                    state.warned)
    da[~np.isfinite(de)] = np.nan
    theta, amps = observe_records(plan, u)
    t_s = (t0 + dt * (np.arange(k) + 1)) * plan.t_kappa_s
    state.n_steps += n_steps
    extras = {"energy_expansion_error": de, "area_expansion_error": da,
              "step_halvings": np.repeat(state.halvings[:, None].astype(float), k, axis=1)}
    chunk = Chunk(state.done, t_s, theta, amps, sigma, segment_index(plan, t_s), u, extras,
                  tuple(notices) + tuple(messages))
    state.done += k
    return chunk


def _absolute_row(row: np.ndarray, t0: float, step: float) -> np.ndarray:
    """A stepper's status row with its time made absolute (t_kappa): a fixed-step stepper counts steps from
    the chunk's start t0, an adaptive one (step NaN) writes the time in the last field. The run's status rows
    are [code, time, value] (value NaN where the stepper gives none)."""
    if np.isfinite(step):
        return np.array([row[0], t0 + (row[1] + 1) * step, row[2]])
    return np.array([row[0], row[2], np.nan])


def run_loop(plan, state: LoopState, consumers: Iterable[Callable[[Chunk, LoopState], None]], *,
             stop_after_chunks: int | None = None) -> bool:
    """Advance from ``state`` to the plan's end (or until every realisation stopped), handing each chunk
    to every consumer in order. Returns False when it stopped after ``stop_after_chunks`` chunks with
    records left to make (an interruption on purpose, for tests), True otherwise."""
    consumers = list(consumers)
    ends = plan.segment_ends()
    chunks = 0
    while state.done < plan.n_samples:
        seg = next(j for j, e in enumerate(ends) if e > state.done)
        k = min(plan.chunk_samples, ends[seg] - state.done)      # a chunk never crosses a change of the flow
        chunk = advance_chunk(plan, state, k, plan.steps[seg])
        for consume in consumers:
            consume(chunk, state)
        chunks += 1
        if state.all_stopped:
            break
        if stop_after_chunks is not None and chunks >= stop_after_chunks and state.done < plan.n_samples:
            return False
    return True


class RecordBuffer:
    """The records of a run in memory, filled chunk by chunk: what the analysis reads.

    ``keep_modes`` keeps the mode amplitudes (the analysis' simulated spectrum and contour snapshots).
    Records not made (a run whose realisations all stopped) stay NaN.
    """

    def __init__(self, plan, *, keep_modes: bool):
        n, n_real = plan.n_samples, plan.n_realizations
        self.plan = plan
        self.time_s = np.full(n, np.nan)
        self.theta = np.full((n_real, n), np.nan)
        self.amplitudes = np.full((n_real, n, plan.q_obs + 1), np.nan)
        self.tension = np.full((n_real, n), np.nan)
        self.extras = {name: np.full((n_real, n), np.nan) for name, *_ in EXTRA_RECORDS}
        self.modes = np.full((n_real, n, plan.problem.n_modes), np.nan) if keep_modes else None
        self.done = 0

    def __call__(self, chunk: Chunk, state: LoopState | None = None) -> None:
        s = slice(chunk.start, chunk.start + chunk.size)
        self.time_s[s] = chunk.time_s
        self.theta[:, s] = chunk.theta
        self.amplitudes[:, s] = chunk.amplitudes
        self.tension[:, s] = chunk.tension
        for name in self.extras:
            self.extras[name][:, s] = chunk.extras[name]
        if self.modes is not None:
            self.modes[:, s] = chunk.modes
        self.done = max(self.done, s.stop)

    def load(self, rec: dict) -> None:
        """Fill the buffer with the records a resumed run made before (as :func:`records` returns them)."""
        n = rec["time"].shape[0]
        self.time_s[:n] = rec["time"]
        self.theta[:, :n], self.amplitudes[:, :n], self.tension[:, :n] = rec["theta"], rec["A"], rec["tension"]
        for name in self.extras:
            if name in rec:
                self.extras[name][:, :n] = rec[name]
        if self.modes is not None:
            self.modes[:, :n] = rec["u"]
        self.done = n

    def records(self, *, made_only: bool) -> dict:
        """The records as the analysis takes them: ``made_only`` the records made (as the run's file holds
        them), else every record of the plan, the times of those not made filled in and their values NaN."""
        n = self.done if made_only else self.plan.n_samples
        t = self.time_s[:n].copy()
        if not made_only and self.done < n:
            p = self.plan
            t[self.done:] = p.sample_dt * (np.arange(self.done, n) + 1) * p.t_kappa_s
        out = {"time": t, "theta": self.theta[:, :n], "A": self.amplitudes[:, :n], "tension": self.tension[:, :n],
               **{name: v[:, :n] for name, v in self.extras.items()}}
        if self.modes is not None:
            out["u"] = self.modes[:, :n]
        return out
