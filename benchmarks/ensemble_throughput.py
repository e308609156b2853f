"""Realisation-steps per second per core of exp_euler: batched ensembles against the single path.

Usage: python benchmarks/ensemble_throughput.py [--q 4 6 8 10] [--ensembles 1 8 32 128] [--seconds 1.5]

For every truncation q_max and ensemble size, both paths integrate the same ensemble (strain
rate = vorticity = 1/t_kappa, excess area 0.64, lambda = 1, kT/kappa = 1/25, the largest stable
step, a record every 10 steps) with all numba threads, compilation excluded (a
warm-up first); the throughput is realisation-steps per wall second divided by the number of
threads. Writes
benchmarks/results/ensemble_throughput.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numba
import numpy as np

from codegen.keys import TruncationKey
from harmonicvesicle.solvers import FlowProtocol, batch_block, max_stable_step, simulate_ensemble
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q", type=int, nargs="+", default=[4, 6, 8, 10])
    ap.add_argument("--ensembles", type=int, nargs="+", default=[1, 8, 32, 128])
    ap.add_argument("--seconds", type=float, default=1.5)
    args = ap.parse_args(argv)
    threads = numba.get_num_threads()
    rows = []
    for q in args.q:
        P = problem_from_kernel(kernel_for(TruncationKey(q_max=q)), viscosity_contrast=1.0, thermal=0.04,
                                excess_area=0.64)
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
    out = ROOT / "benchmarks" / "results" / "ensemble_throughput.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
