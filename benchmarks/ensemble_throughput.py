"""Realisation-steps per second per core of exp_euler: batched ensembles against the single path.

Usage: python benchmarks/ensemble_throughput.py [--q 4 6 8 10] [--ensembles 1 8 32 128] [--seconds 1.5]
                                                [--pieces-block 32]

For every truncation q_max and ensemble size, both paths integrate the same ensemble (strain
rate = vorticity = 1/t_kappa, excess area 0.64, lambda = 1, kT/kappa = 1/25, the largest stable
step, a record every 10 steps) with all numba threads, compilation excluded (a
warm-up first); the throughput is realisation-steps per wall second divided by the number of
threads. Then, per q_max, the pieces of one batched block step at a block of --pieces-block realisations
(each compiled piece called in a compiled loop, best of 5, at the ensemble's states after a short run): the
three passes over the coupling tables (gradients of energy and area, the area-Hessian product, the area
polynomial along the projection line) and the exponential factors with the noise, against the single path's
cost per realisation-step: what bounds the batched path's speed-up. Writes
benchmarks/results/ensemble_throughput.md.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numba
import numpy as np

from codegen.keys import TruncationKey
from numba import njit

from harmonicvesicle.solvers import FlowProtocol, batch_block, max_stable_step, simulate_ensemble
from harmonicvesicle.solvers.batched import (_area_along_b, _area_hessian_times_b, _block_exponential, _gradients_b,
                                             output_ordered_tables)
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.spectral import problem_from_kernel, sphere_state

ROOT = Path(__file__).resolve().parents[1]


def measure(P, n_real, batched, seconds):
    h = max_stable_step(P, 1.0, 1.0)
    flow = FlowProtocol.constant(1.0, 1.0)
    u0 = np.repeat(sphere_state(P)[None], n_real, axis=0)
    simulate_ensemble(P, u0, t_end=20 * h, step=h, record_every=10, flow=flow, seed=1, batched=batched)
    n_steps = 100
    while True:
        t0 = time.perf_counter()
        r = simulate_ensemble(P, u0, t_end=n_steps * h, step=h, record_every=10, flow=flow, seed=1, batched=batched)
        wall = time.perf_counter() - t0
        if wall > seconds or n_steps > 10 ** 7:
            return n_real * n_steps / wall / numba.get_num_threads(), r
        n_steps = int(n_steps * max(2.0, 1.2 * seconds / max(wall, 1e-3)) // 10 * 10)


@njit(cache=False)
def _loop_gradients(reps, u, quad, t, ge, ga, nb, a1, a2):
    for _ in range(reps):
        _gradients_b(u, quad, t[0], t[1], t[2], t[3], t[4], t[5], ge, ga, nb, a1, a2)


@njit(cache=False)
def _loop_hessian(reps, u, v, quad, t, out, nb, a1):
    for _ in range(reps):
        _area_hessian_times_b(u, v, quad, t[0], t[1], t[2], t[3], t[4], t[5], out, nb, a1)


@njit(cache=False)
def _loop_area(reps, u, v, quad, ci, cc, qi, qc, ac, coef, nb):
    for _ in range(reps):
        _area_along_b(u, v, quad, ci, cc, qi, qc, ac, coef, nb)


@njit(cache=False)
def _loop_exponential(reps, u, f, gamma, quad, amp, sig, h, XI, nb, u0, Lk, phi2):
    for _ in range(reps):
        _block_exponential(u, f, gamma, quad, amp, sig, sig, h, XI, 0, 0, False, u0, Lk, phi2, nb)


def pieces(P, nb, reps=200, repeat=5) -> dict:
    """us per call of each piece of a batched block step at a block of nb realisations (module docstring)."""
    h = max_stable_step(P, 1.0, 1.0)
    u0 = np.repeat(sphere_state(P)[None], nb, axis=0)
    r = simulate_ensemble(P, u0, t_end=200 * h, step=h, record_every=200, flow=FlowProtocol.constant(1.0, 1.0),
                          seed=3, batched=True)
    u = np.ascontiguousarray(r.u[:, -1, :].T)               # (mode, realisation): the block's layout
    n = P.n_modes
    grad_t, hess_t = output_ordered_tables(P)
    ge, ga, v, hv, f = (np.empty((n, nb)) for _ in range(5))
    a1, a2, sig = np.empty(nb), np.empty(nb), np.zeros(nb)
    coef = np.empty((5, nb))
    XI = np.random.default_rng(0).standard_normal((nb, 1, n))
    u0b, Lk, phi2 = (np.empty((n, nb)) for _ in range(3))
    _loop_gradients(1, u, P.quad, grad_t, ge, ga, nb, a1, a2)
    v[:] = P.gamma[:, None] * ga
    f[:] = -P.gamma[:, None] * ge
    amp = np.sqrt(2.0 * P.thermal * P.gamma)
    calls = {"gradients": lambda k: _loop_gradients(k, u, P.quad, grad_t, ge, ga, nb, a1, a2),
             "area-Hessian product": lambda k: _loop_hessian(k, u, v, P.quad, hess_t, hv, nb, a1),
             "area polynomial": lambda k: _loop_area(k, u, v, P.quad, P.cubic_index, P.cubic_coef, P.quartic_index,
                                                     P.quartic_coef, P.area_constant, coef, nb),
             "exponential and noise": lambda k: _loop_exponential(k, u.copy(), f, P.gamma, P.quad, amp, sig, h, XI,
                                                                   nb, u0b, Lk, phi2)}
    out = {}
    for name, call in calls.items():
        call(1)
        best = min(_timed(call, reps) for _ in range(repeat))
        out[name] = best / reps * 1e6
    return out


def _timed(call, reps):
    t0 = time.perf_counter()
    call(reps)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q", type=int, nargs="+", default=[4, 6, 8, 10])
    ap.add_argument("--ensembles", type=int, nargs="+", default=[1, 8, 32, 128])
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--pieces-block", type=int, default=32)
    args = ap.parse_args(argv)
    threads = numba.get_num_threads()
    rows = []
    problems = {q: problem_from_kernel(kernel_for(TruncationKey(q_max=q)), viscosity_contrast=1.0, thermal=0.04,
                                       excess_area=0.64) for q in args.q}
    for q, P in problems.items():
        for n in args.ensembles:
            old, r_old = measure(P, n, False, args.seconds)
            new, r_new = measure(P, n, None if n < 8 else True, args.seconds)
            rows.append((q, P.n_modes, n, batch_block(n, threads) if n >= 8 else "-", old, new, new / old))
            print(rows[-1], flush=True)
    lines = ["# exp_euler throughput: batched ensembles against the single path\n",
             f"`python benchmarks/ensemble_throughput.py` on {platform.processor() or platform.machine()}, "
             f"{os.cpu_count()} cores, {threads} numba threads; realisation-steps per second per thread "
             "(strain rate = vorticity = 1/t_kappa, excess area 0.64, lambda = 1, kT/kappa = 1/25, the largest "
             "stable step, a record every 10 steps). Ensembles below 8 take the single path (ratio 1 by "
             "construction).\n",
             "| q_max | modes | ensemble | block | single path [1/s/core] | batched [1/s/core] | ratio |",
             "|---|---|---|---|---|---|---|"]
    for q, nm, n, blk, old, new, ratio in rows:
        lines.append(f"| {q} | {nm} | {n} | {blk} | {old:.3g} | {new:.3g} | {ratio:.2f} |")
    single = {q: old for q, _, n, _, old, _, _ in rows if n == args.pieces_block}
    lines += ["", f"Pieces of one batched block step at a block of {args.pieces_block} realisations (us per call, best "
              "of 5; the module docstring), against the single path's cost per realisation-step at the same "
              "ensemble (1/throughput). A speed-up of 4 needs the whole block step within "
              f"{args.pieces_block}/4 single steps; the table passes alone take the fraction shown of that budget:",
              "", "| q_max | gradients | area-Hessian product | area polynomial | exponential and noise | table passes "
              "| single step (us) | budget for 4x (us) | table passes / budget |", "|---|---|---|---|---|---|---|---|---|"]
    for q, P in problems.items():
        pc = pieces(P, args.pieces_block)
        tables = pc["gradients"] + pc["area-Hessian product"] + pc["area polynomial"]
        one = 1e6 / single[q] if q in single else math.nan
        budget = args.pieces_block * one / 4.0
        lines.append(f"| {q} | {pc['gradients']:.1f} | {pc['area-Hessian product']:.1f} | {pc['area polynomial']:.1f} "
                     f"| {pc['exponential and noise']:.1f} | {tables:.1f} | {one:.2f} | {budget:.1f} "
                     f"| {tables / budget:.2f} |")
        print(lines[-1], flush=True)
    lines += ["", f"Load average {os.getloadavg()[0]:.2f} / {os.getloadavg()[1]:.2f} (1 / 5 min) at the end."]
    out = ROOT / "benchmarks" / "results" / "ensemble_throughput.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
