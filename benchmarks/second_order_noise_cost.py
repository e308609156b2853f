"""Cost of a noisy step with the second-order mobility M(u) against a leading-order one (run on demand).

For q_max 4, 6, 8 (odd modes, energy order 3, Delta 0.64, kappa = 25 kT, lambda 1, zero flow): the wall time
per step and realisation of ``simulate_ensemble`` with exp_euler and exp_heun, leading order (single path and
the batched path the run takes for ensembles of 8 or more) and second order (the single path with the mobility
M(u): solvers.second_order_noise), the same step (max_stable_step / 2 of the leading-order problem), the same
ensemble, one thread (numba.set_num_threads(1)), compiled and warmed beforehand; the best of ``--repeat``
timings. Target: second order at most 3 times leading order, against either leading-order path (both
reported). Also the time of one ``model_drift`` call, leading and second order (the second order's table
passes are fused in ``spectral.mobility_pair``; the noisy step itself takes its drift from the M1 and the
gradients it builds anyway, ``spectral.drift_with_mobility``).

Usage: python benchmarks/second_order_noise_cost.py [--q 4 6 8] [--out benchmarks/results/second_order_noise_cost.md]
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model import model_drift, problem_from_kernel, sphere_state
from harmonicvesicle.solvers import max_stable_step, simulate_ensemble

DELTA, KT, LAM = 0.64, 0.04, 1.0


def _time(P, u0, h, n_steps, scheme, batched, repeat):
    simulate_ensemble(P, u0, t_end=2 * h, step=h, scheme=scheme, batched=batched, seed=1)       # compile, warm
    best = np.inf
    for r in range(repeat):
        t = time.perf_counter()
        res = simulate_ensemble(P, u0, t_end=n_steps * h, step=h, scheme=scheme, batched=batched, seed=2 + r,
                                record_every=n_steps)
        best = min(best, time.perf_counter() - t)
        assert res.ok, res.message
    return best / (n_steps * u0.shape[0]) * 1e6


def _drift_time(P, u0, calls=2000, repeat=5):
    """Wall time of one model_drift call (us) in shear (s = omega = 1), best of repeat, over the ensemble's states."""
    out = np.empty(P.n_modes)
    args = (P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, P.hydro, out)
    model_drift(u0[0], 1.0, 1.0, *args)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for c in range(calls):
            model_drift(u0[c % u0.shape[0]], 1.0, 1.0, *args)
        best = min(best, time.perf_counter() - t)
    return best / calls * 1e6


def measure(q, n_real, n_steps, repeat):
    lead = problem_from_kernel(kernel_for(TruncationKey(q), notify=None), viscosity_contrast=LAM, thermal=KT,
                               excess_area=DELTA)
    second = problem_from_kernel(kernel_for(TruncationKey(q, hydrodynamics="second"), notify=None),
                                 viscosity_contrast=LAM, thermal=KT, excess_area=DELTA)
    h = max_stable_step(lead) / 2
    u0 = np.array([sphere_state(lead, np.random.default_rng(i)) for i in range(n_real)])
    row = dict(q=q, n=lead.n_modes, couplings=int(second.hydro[0].shape[0]), h=h,
               drift_leading=_drift_time(lead, u0), drift_second=_drift_time(second, u0))
    for scheme in ("exp_euler", "exp_heun"):
        row[f"{scheme} single"] = _time(lead, u0, h, n_steps, scheme, False, repeat)
        row[f"{scheme} batched"] = _time(lead, u0, h, n_steps, scheme, True, repeat)
        row[f"{scheme} second"] = _time(second, u0, h, n_steps, scheme, None, repeat)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--q", type=int, nargs="+", default=[4, 6, 8])
    ap.add_argument("--ensemble", type=int, default=8)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/results/second_order_noise_cost.md")
    a = ap.parse_args()
    numba.set_num_threads(1)
    rows = [measure(q, a.ensemble, a.steps, a.repeat) for q in a.q]
    load = os.getloadavg()[0]
    lines = [f"Wall time per step and realisation (us), one thread, ensemble {a.ensemble}, {a.steps} steps, best of "
             f"{a.repeat}; Delta {DELTA}, kT/kappa {KT}, lambda {LAM}, zero flow; load average {load:.1f} on "
             f"{os.cpu_count()} cores. Ratio: second order over the leading order's batched path (what a run uses).",
             "",
             "| q_max | modes | M1 rows | scheme | leading, single (us) | leading, batched (us) | second order (us) | "
             "ratio to single | ratio to batched |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for s in ("exp_euler", "exp_heun"):
            a1, a2, b = r[f"{s} single"], r[f"{s} batched"], r[f"{s} second"]
            lines.append(f"| {r['q']} | {r['n']} | {r['couplings']} | {s} | {a1:.1f} | {a2:.1f} | {b:.1f} | "
                         f"{b / a1:.2f} | {b / a2:.2f} |")
    lines += ["", "One `model_drift` call (us, shear s = omega = 1, the same states):", "",
              "| q_max | leading order | second order | ratio |", "|---|---|---|---|"]
    lines += [f"| {r['q']} | {r['drift_leading']:.1f} | {r['drift_second']:.1f} | "
              f"{r['drift_second'] / r['drift_leading']:.2f} |" for r in rows]
    single = [r[f"{s} second"] / r[f"{s} single"] for r in rows for s in ("exp_euler", "exp_heun")]
    batched = [r[f"{s} second"] / r[f"{s} batched"] for r in rows for s in ("exp_euler", "exp_heun")]
    def met(path):
        schemes = ("exp_euler", "exp_heun")
        return [r["q"] for r in rows if all(r[f"{s} second"] <= 3.0 * r[f"{s} {path}"] for s in schemes)]

    def verdict(path):
        m = met(path)
        return "met at every q_max" if len(m) == len(rows) else f"met at q_max {', '.join(map(str, m)) or 'none'}"
    lines += ["", f"Target, second order at most 3 times a leading-order step: against the single path "
              f"{verdict('single')}, against the batched path {verdict('batched')}; {min(single):.2f} to "
              f"{max(single):.2f} times the single path, {min(batched):.2f} to {max(batched):.2f} times the batched "
              f"path."]
    text = "\n".join(lines) + "\n"
    print(text)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()
