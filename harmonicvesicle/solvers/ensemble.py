"""The driver of the stochastic steppers: :func:`simulate_ensemble` (``exp_euler``, ``exp_heun``) and the
random streams of the realisations (:func:`realization_streams`).

Stage: solvers. Checks the arguments, projects the initial states, draws the noise chunk by chunk and runs
the compiled ensemble loop (single-realisation path :mod:`~harmonicvesicle.solvers.exponential` or batched
path :mod:`~harmonicvesicle.solvers.batched`). May import: harmonicvesicle.model (through the package), the
registry, flow, core, exponential, batched, block_kernels and second_order_noise modules (a problem with second-order
hydrodynamics goes to the latter: the mobility M(u)).

Random numbers: every realisation has its own ``numpy.random.Generator``
(``SeedSequence(seed).spawn``); noise blocks are drawn outside the compiled
loop, so the same seed gives the same bits whatever the thread count.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from harmonicvesicle.model import SpectralProblem, model_gradients, model_project
from harmonicvesicle.solvers.batched import (BATCH_MIN_ENSEMBLE, _exp_euler_ensemble_batched, batch_block,
                                             output_ordered_tables)
from harmonicvesicle.solvers.block_kernels import TABLE_DRIVEN, check_choice, generated_passes, use_generated
from harmonicvesicle.solvers.core import AREA_TOL, DEFAULT_MAX_DEFORMATION, _one_blas_thread_if_exact, monitor_harmonics
from harmonicvesicle.solvers.exponential import _exp_euler_ensemble
from harmonicvesicle.solvers.flow import FlowProtocol
from harmonicvesicle.solvers.registry import OK, SolverResult, status_message
from harmonicvesicle.solvers.second_order_noise import run_second_order_chunks


def realization_streams(seed: int, n: int) -> list[np.random.Generator]:
    """One independent generator per realisation (SeedSequence(seed).spawn(n))."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def _check_arguments(problem, step, record_every, ito_tension, scheme, constrained):
    """simulate_ensemble's argument checks, in its order."""
    if not (step > 0 and math.isfinite(step)):
        raise ValueError(f"step = {step!r} must be a finite number > 0")
    allowed = ("full", "frozen_mobility") if problem.second_order else ("full", "quadratic")
    if ito_tension not in allowed:
        raise ValueError(f"ito_tension = {ito_tension!r}; allowed: {', '.join(allowed)} ('quadratic': the "
                         f"leading-order scheme before the fix; 'frozen_mobility': second order without div(P M))")
    if scheme not in ("exp_euler", "exp_heun"):
        raise ValueError(f"scheme = {scheme!r}; allowed: exp_euler, exp_heun")
    if problem.second_order and not constrained:
        raise ValueError("constrained = False is a leading-order test problem; second order is always constrained")
    if record_every < 1:
        raise ValueError(f"record_every = {record_every!r} must be an integer >= 1")


def _initial_states(problem, u0, constrained):
    """A copy of the initial states (n_real, n_modes), projected onto the constraint; and the model's tables."""
    U = np.array(np.atleast_2d(u0), dtype=np.float64, copy=True)
    n_real, n = U.shape
    if n != problem.n_modes:
        raise ValueError(f"u0 has {n} modes; the truncation has {problem.n_modes}")
    tabs = problem.tables + (problem.geometry,)
    for e in range(n_real if constrained else 0):
        g = np.empty(n)
        ge = np.empty(n)
        model_gradients(U[e], *tabs, ge, g)
        model_project(U[e], problem.gamma * g, *tabs, problem.area_constant, problem.area0, AREA_TOL)
    return U, tabs


def _noise_chunk(problem, noise, streams, done, k, n_real, n, out=None):
    """The standard normals of steps done .. done + k - 1: given, drawn from the streams, or zero without noise.

    ``out``: a (n_real, >= k, n) buffer kept between chunks, whose first k steps are filled (each realisation's
    normals drawn in place: the same numbers as a fresh array, without its allocation and first-touch page
    faults in every chunk) and which is returned whole (the compiled loops read only the first k steps)."""
    if noise is not None:
        return np.ascontiguousarray(noise[:, done:done + k, :])
    if out is None:
        out = np.zeros((n_real, k, n))
    if problem.thermal > 0:
        for e, g in enumerate(streams):
            g.standard_normal(out=out[e, :k])
    return out


def _run_chunks(problem, U, STATUS, REC_U, REC_S, tabs, *, n_steps, step, t0, record_every, chunk, flow, amp,
                correction, ito_full, heun, constrained, noise, streams, ygrid, max_deformation, use_batch, ordered,
                block, passes=TABLE_DRIVEN, generated=False):
    """The compiled ensemble loop, chunk_steps steps at a time (the noise of a chunk drawn before it)."""
    n_real, n = U.shape
    done = 0
    buffer = np.zeros((n_real, min(chunk, n_steps), n)) if noise is None else None
    while done < n_steps:
        k = min(chunk, n_steps - done)
        XI = _noise_chunk(problem, noise, streams, done, k, n_real, n, buffer)
        r0, r1 = done // record_every, (done + k) // record_every
        sub_u = np.full((n_real, r1 - r0, n), np.nan)
        sub_s = np.full((n_real, r1 - r0), np.nan)
        running = STATUS[:, 0] == OK
        args = (U, t0 + done * step, step, k, record_every, flow.starts, flow.strain_rate, flow.vorticity,
                problem.strain_coefficient, problem.gamma, amp, problem.thermal, correction, ito_full, constrained,
                *tabs, *problem.flow_tables, problem.area_constant, problem.area0, XI, ygrid, max_deformation, sub_u,
                sub_s, STATUS)
        args = args[:14] + (heun,) + args[14:]
        if use_batch:
            _exp_euler_ensemble_batched(*args, block, *ordered[0], *ordered[1], passes, generated)
        else:
            _exp_euler_ensemble(*args)
        REC_U[:, r0:r1] = sub_u
        REC_S[:, r0:r1] = sub_s
        stopped_now = running & (STATUS[:, 0] != OK)
        STATUS[stopped_now, 1] += done         # global step index of the stop
        done += k
        STATUS[STATUS[:, 0] == OK, 1] = done   # steps taken so far by the running realisations
        if np.all(STATUS[:, 0] != OK):
            break


@_one_blas_thread_if_exact
def simulate_ensemble(problem: SpectralProblem, u0: np.ndarray, *, t_end: float, step: float,
                      record_every: int = 1, flow: FlowProtocol | None = None, seed: int = 0,
                      streams: list | None = None, correction: bool = True, ito_tension: str = "full",
                      max_deformation: float = DEFAULT_MAX_DEFORMATION, chunk_steps: int = 4096,
                      noise: np.ndarray | None = None, constrained: bool = True,
                      t0: float = 0.0, initial_status: np.ndarray | None = None,
                      batched: bool | None = None, block_size: int | None = None,
                      scheme: str = "exp_euler", block_kernels: str = "auto") -> SolverResult:
    """Fixed-step stochastic integration (``exp_euler``) of an ensemble.

    u0: (n_realizations, n_modes) initial states (projected onto the constraint first).
    Times in t_kappa, starting at t0 (the flow protocol's clock). ``initial_status`` (n_real, 3):
    realisations whose code is not OK are not advanced (continuing a run in chunks). ``noise`` (optional,
    (n_real, n_steps, n_modes)) replaces the
    generated standard normals, for convergence studies on common Brownian paths. ``ito_tension``:
    "full" applies the Ito part of the tension along Gamma grad A (the correct law); "quadratic" along
    the quadratic area's gradient only, as the scheme did before (kept to measure that bias).
    ``batched``: advance blocks of realisations together (structure of arrays, one pass over the
    tables per block; ``block_size`` realisations, default :func:`batch_block`); None chooses it for
    ensembles of at least BATCH_MIN_ENSEMBLE. Both paths give the same bits for the same streams.
    ``block_kernels``: the batched path's passes over the coupling tables, "generated" (straight-line code
    per truncation, :mod:`~harmonicvesicle.solvers.block_kernels`: compiled once per truncation and cached,
    about three times faster), "tables" (the table-driven loops) or "auto" (generated where they are compiled
    already or their first compilation is estimated at most block_kernels.AUTO_MAX_COMPILE_S); the same bits
    either way.
    """
    _check_arguments(problem, step, record_every, ito_tension, scheme, constrained)
    ito_full = ito_tension == "full"
    heun = scheme == "exp_heun"
    flow = flow or FlowProtocol.constant(0.0, 0.0)
    U, tabs = _initial_states(problem, u0, constrained)
    n_real, n = U.shape
    n_steps = int(round(t_end / step))
    if abs(n_steps * step - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(f"t_end = {t_end} is not a whole number of steps of {step}")
    n_rec = n_steps // record_every
    REC_U = np.full((n_real, n_rec, n), np.nan)     # records a stopped realisation never reached stay NaN
    REC_S = np.full((n_real, n_rec), np.nan)
    # realisations that stopped in an earlier call stay stopped (their records stay NaN)
    STATUS = np.zeros((n_real, 3)) if initial_status is None else np.array(initial_status, dtype=float, copy=True)
    amp = np.sqrt(2.0 * problem.thermal * problem.gamma)
    ygrid = monitor_harmonics(problem.modes)
    if streams is None:
        streams = realization_streams(seed, n_real)
    chunk = max(record_every, (chunk_steps // record_every) * record_every)
    use_batch = n_real >= BATCH_MIN_ENSEMBLE if batched is None else bool(batched)
    if problem.exact or problem.second_order:
        use_batch = False      # the batched tables are the expansion's; exact geometry takes the single path
    ordered = output_ordered_tables(problem) if use_batch else None
    check_choice(block_kernels)
    generated = use_batch and use_generated(block_kernels, problem, ordered)
    passes = TABLE_DRIVEN
    if generated:
        try:
            passes = generated_passes(problem, ordered)
        except OSError:
            if block_kernels == "generated":
                raise
            generated = False          # "auto": a cache that cannot be written costs the speed, not the run
    block = batch_block(n_real, numba.get_num_threads()) if block_size is None else int(block_size)
    if problem.second_order:   # the mobility M(u): solvers.second_order_noise
        run_second_order_chunks(problem, U, STATUS, REC_U, REC_S, n_steps=n_steps, step=step, t0=t0,
                                record_every=record_every, chunk=chunk, flow=flow, heun=heun,
                                frozen_mobility=ito_tension == "frozen_mobility", ygrid=ygrid,
                                max_deformation=max_deformation,
                                noise_chunk=lambda done, k: _noise_chunk(problem, noise, streams, done, k, n_real, n))
    else:
        _run_chunks(problem, U, STATUS, REC_U, REC_S, tabs, n_steps=n_steps, step=step, t0=t0,
                    record_every=record_every, chunk=chunk, flow=flow, amp=amp, correction=correction,
                    ito_full=ito_full, heun=heun, constrained=constrained, noise=noise, streams=streams, ygrid=ygrid,
                    max_deformation=max_deformation, use_batch=use_batch, ordered=ordered, block=block,
                    passes=passes, generated=generated)
    t = t0 + step * record_every * (np.arange(n_rec) + 1)
    msgs = [status_message(STATUS[e], step, max_deformation, e, t0) for e in range(n_real)]
    taken = STATUS[:, 1].copy()
    return SolverResult(t, REC_U, REC_S, STATUS, scheme, step, [m for m in msgs if m], n_steps=taken,
                        n_evals=taken * (2 if heun else 1))
