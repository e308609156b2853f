"""Benchmark of the reduced-model machinery (run on demand, not a test).

Measures, side by side in one run:

1. time per trajectory of the compiled integrator (harmonicvesicle.reduced.solve) against
   scipy.integrate.solve_ivp (RK45, the same Dormand-Prince 5(4) pair) with a Python right-hand
   side, same equations, same tolerances, same output times; tank-treading, trembling and
   tumbling trajectories at S = 10, 100, 1000;
2. a 200 x 200 LTV phase diagram in (S log-spaced 0.1..1000, Lambda 0.5..2.5) with a local
   process pool of all cores, including the bisection of the fixed-point boundaries.

Usage:  python benchmarks/reduced_models.py [--grid N] [--out DIR]
Writes DIR/reduced_models.md (the tables), DIR/ltv_phase_diagram.nc and .png.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp


def python_rhs(t, n, S, L, a1, a2):
    x, y, z = n
    r2 = x * x + y * y
    q = 4.0 * r2 - 3.0
    B = z - 2.0 * a1 * r2 * q - a2 * (2.0 * r2 - 1.0)
    return [-S * x * y * (1.0 + 2.0 * a1 * z * q + 2.0 * a2 * z) - z * x * q + S * L * y,
            S * (1.0 - y * y + a2 * z - 2.0 * a1 * z * q * y * y - 2.0 * a2 * z * y * y) - z * y * q - S * L * x,
            -S * B * y + r2 * q]


def bench_trajectories(rtol=1e-8, atol=1e-10, repeats=5):
    from harmonicvesicle.reduced.integrate import solve
    from harmonicvesicle.reduced.models import polar_to_sphere

    cases = [("TT", 10.0, 0.8), ("TR", 100.0, 1.5), ("TU", 1000.0, 2.0)]
    rows = []
    n0 = polar_to_sphere(0.1, math.pi / 4)
    for label, S, L in cases:
        p = np.array([S, L, 0.0, 0.0])
        t_end = 200.0 / S          # about 30 turns of the fast rotation at every S
        t = np.linspace(0.0, t_end, 201)
        solve(p, n0, t, rtol=rtol, atol=atol)   # compile / load from cache
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = solve(p, n0, t, rtol=rtol, atol=atol)
            best = min(best, time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref = solve_ivp(python_rhs, (0.0, t_end), n0, method="RK45", rtol=rtol, atol=atol, t_eval=t,
                        args=(S, L, 0.0, 0.0))
        t_py = time.perf_counter() - t0
        dev = np.max(np.abs(ref.y.T / np.linalg.norm(ref.y.T, axis=1)[:, None] - r.n))
        rows.append((label, S, L, t_end, r.n_steps, best, ref.t.size and len(ref.t), t_py, t_py / best, dev,
                     ref.nfev, r.nfev))
    return rows


def bench_diagram(n, out_dir: Path, workers: int):
    from harmonicvesicle.plots import plot_sweep
    from harmonicvesicle.sweeps import run_sweep, sweep_from_dict, write_atomic

    spec = sweep_from_dict({"model": "ltv", "axes": {
        "S": {"start": 0.1, "stop": 1000.0, "num": n, "spacing": "log"},
        "Lambda": {"start": 0.5, "stop": 2.5, "num": n}}})
    # warm the numba cache in this process and in the workers' (first call compiles)
    run_sweep(sweep_from_dict({"model": "ltv", "axes": {"S": [1.0, 10.0], "Lambda": [0.5, 2.0]}}),
              workers=workers)
    t0 = time.perf_counter()
    ds = run_sweep(spec, workers=workers)
    elapsed = time.perf_counter() - t0
    write_atomic(ds, out_dir / "ltv_phase_diagram.nc")
    try:
        plot_sweep(ds, out_dir / "ltv_phase_diagram.png")
    except ImportError:
        pass
    counts = {k: int((ds["regime"].values == v).sum()) for k, v in
              (("undetermined", -1), ("TT", 0), ("TR", 1), ("TU", 2), ("TT_negative_psi", 3))}
    return elapsed, float(ds.attrs["compute_time_s"]), counts, int(ds["n_steps"].sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grid", type=int, default=200)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default="benchmarks/results")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
             f"Python {platform.python_version()}", ""]
    rows = bench_trajectories()
    lines += ["| attractor | S | Lambda | t_end [tau] | steps | compiled [ms] | solve_ivp RK45 [ms] | speed-up |"
              " max deviation |",
              "|---|---|---|---|---|---|---|---|---|"]
    for (label, S, L, t_end, steps, tc, _, tp, ratio, dev, *_r) in rows:
        lines.append(f"| {label} | {S:g} | {L:g} | {t_end:g} | {steps} | {1e3 * tc:.3f} | {1e3 * tp:.1f} | "
                     f"{ratio:.0f}x | {dev:.1e} |")
    print("\n".join(lines), flush=True)
    elapsed, classify_s, counts, steps = bench_diagram(a.grid, out, a.workers)
    diag = ["", f"{a.grid} x {a.grid} LTV diagram (S 0.1..1000 log, Lambda 0.5..2.5), {a.workers} worker processes: "
            f"{elapsed:.1f} s wall in all ({classify_s:.1f} s classification, the rest boundary bisection "
            f"and Hopf/saddle-node lines); {steps} integration steps; regimes: "
            + ", ".join(f"{k} {v}" for k, v in counts.items())]
    print("\n".join(diag))
    (out / "reduced_models.md").write_text("\n".join(lines + diag) + "\n")


if __name__ == "__main__":
    main()
