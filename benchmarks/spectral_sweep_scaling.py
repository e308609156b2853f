"""Spectral sweeps at scale: grid points per minute against the number of workers, and the cost of one point.

Two measurements (run on demand; every time is measured here, nothing is extrapolated):

1. Throughput: one noisy sweep (q_max 4, odd and out-of-plane modes, excess area 0.64 with exact geometry,
   ensemble 2 and 5 flow periods per point unless ``--sweep-ensemble`` / ``--sweep-flow-periods``, S = 10, Lambda 0.8..2.6 over ``--points`` points) computed with
   1 and 2 local workers (``--workers 1 2``), or on a dask.distributed cluster (``--scheduler ADDRESS``:
   the same code path as ``harmonicvesicle sweep --scheduler``), each time from an empty partial store.
   Grid points per minute = points / wall time of the whole sweep (pool start-up included).
2. Cost of one point, in this process (one point at S = 10, Lambda = 1.5, 5 flow periods): against q_max
   (ensemble 2) and against the ensemble size (q_max 4). The plan (kernel load, exact-geometry grid,
   the run's per-segment accuracy pilot) is timed apart from the whole point.

Kernels are generated before the clock starts. Usage::

    python benchmarks/spectral_sweep_scaling.py [--out benchmarks/results/spectral_sweep_scaling.md]
    python benchmarks/spectral_sweep_scaling.py --scheduler tcp://HOST:8786 --points 64   # on a cluster
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

BASE = {"model": "spectral",
        "scene": {"vesicle": {"radius_um": 10.0, "excess_area": 0.64, "viscosity_contrast": 1.0},
                  "medium": {"viscosity_mPa_s": 10.0}, "model": {"q_max": 4}, "run": {"ensemble": 2, "seed": 1}},
        "fixed": {"S": 10.0}, "duration": {"flow_periods": 5.0}}


def sweep_dict(points: int, q_max: int = 4, ensemble: int = 2, lambdas=None, flow_periods: float = 5.0):
    import copy

    import numpy as np

    d = copy.deepcopy(BASE)
    d["scene"]["model"]["q_max"] = q_max
    d["scene"]["run"]["ensemble"] = ensemble
    d["duration"] = {"flow_periods": float(flow_periods)}
    d["axes"] = {"Lambda": [float(x) for x in (lambdas if lambdas is not None else np.linspace(0.8, 2.6, points))]}
    return d


def throughput(points: int, workers: list, scheduler: str | None, ensemble: int = 2, flow_periods: float = 5.0):
    from harmonicvesicle.sweeps import ensure_kernels, run_spectral_sweep, spectral_sweep_from_dict

    sw = spectral_sweep_from_dict(sweep_dict(points, ensemble=ensemble, flow_periods=flow_periods))
    ensure_kernels(sw)
    rows = []
    runs = [("dask " + scheduler, None)] if scheduler else [(f"local pool, {w} worker(s)", w) for w in workers]
    for label, w in runs:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            ds = run_spectral_sweep(sw, Path(tmp) / "bench.nc", workers=w, scheduler=scheduler)
            wall = time.perf_counter() - t0
        per_point = float(ds["point_wall_s"].values.sum())
        rows.append((label, points, wall, 60.0 * points / wall, per_point / points))
        print(rows[-1], flush=True)
    return rows


def point_cost(q_values, ensembles):
    from harmonicvesicle.runtime import make_plan
    from harmonicvesicle.sweeps import compute_point, ensure_kernels, point_scene, spectral_sweep_from_dict
    from harmonicvesicle.sweeps import options_dict

    rows = []
    cases = [(q, 2) for q in q_values] + [(4, n) for n in ensembles if n != 2]
    for q, n in cases:
        sw = spectral_sweep_from_dict(sweep_dict(1, q_max=q, ensemble=n, lambdas=[1.5]))
        ensure_kernels(sw)
        compute_point({"point": sw.points[0], "k": 0, "search": options_dict(sw.search)}) if (q, n) == cases[0] else None
        t0 = time.perf_counter()
        plan = make_plan(point_scene(sw, 0))
        t_plan = time.perf_counter() - t0
        t0 = time.perf_counter()
        rec = compute_point({"point": sw.points[0], "k": 0, "search": options_dict(sw.search)})
        wall = time.perf_counter() - t0
        rows.append((q, n, plan.problem.n_modes, plan.steps[0] * plan.t_kappa_s, int(rec["n_steps"]), t_plan, wall))
        print(rows[-1], flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "spectral_sweep_scaling.md"))
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--q", type=int, nargs="+", default=[2, 4, 6, 8])
    ap.add_argument("--ensembles", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    ap.add_argument("--skip-point-cost", action="store_true")
    ap.add_argument("--sweep-ensemble", type=int, default=2, help="ensemble of the throughput sweep's points")
    ap.add_argument("--sweep-flow-periods", type=float, default=5.0, help="run length of the throughput sweep's points")
    args = ap.parse_args()
    load0 = os.getloadavg()
    t0 = time.time()
    thr = throughput(args.points, args.workers, args.scheduler, args.sweep_ensemble, args.sweep_flow_periods)
    cost = [] if args.skip_point_cost else point_cost(args.q, args.ensembles)
    load1 = os.getloadavg()
    lines = [
        "# Spectral sweeps: throughput against workers, cost of one point",
        "",
        f"`python benchmarks/spectral_sweep_scaling.py` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(t0))}, "
        f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}; load average "
        f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end).",
        "",
        "**The machine is a 2-core machine shared with other jobs while this ran (among them a 2-worker "
        "phase-diagram sweep): the timings are indicative, not a clean scaling measurement.** On an idle "
        "machine or a cluster run the script unchanged (`--scheduler ADDRESS` for dask.distributed).",
        "",
        "## Grid points per minute",
        "",
        "One noisy sweep: q_max 4 (odd and out-of-plane modes, 21 modes), excess area 0.64 (exact geometry), "
        f"ensemble {args.sweep_ensemble}, {args.sweep_flow_periods:g} flow periods per point, S = 10, Lambda 0.8..2.6 "
        f"({args.points} points); wall time of the whole sweep from an empty partial store, pool start-up included.",
        "",
        "| backend | points | wall [s] | points per minute | mean point wall [s] |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, n, wall, ppm, mean in thr:
        lines.append(f"| {label} | {n} | {wall:.1f} | {ppm:.2f} | {mean:.1f} |")
    if len(thr) >= 2:
        lines += ["", f"Speed-up of {thr[-1][0]} over {thr[0][0]}: {thr[-1][3] / thr[0][3]:.2f}."]
    if cost:
        lines += [
            "",
            "## Cost of one point",
            "",
            "One point at S = 10, Lambda = 1.5 (omega/s = 2.65), 5 flow periods (excess area 0.64, exact geometry), "
            "in one process; \"plan\" is the run plan with its accuracy pilot (kernel from the cache), part of "
            "the point's time.",
            "",
            "| q_max | ensemble | modes | step [s] | steps (all realisations) | plan [s] | point [s] |",
            "|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for q, n, modes, h, steps, tp, wall in cost:
            lines.append(f"| {q} | {n} | {modes} | {h:.3g} | {steps} | {tp:.2f} | {wall:.2f} |")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
