"""Cost of a noisy step with exact geometry against the same step with the cubic tables (run on demand).

For q_max 4, 6, 8 (the kernel of ``TruncationKey(q)``, Delta 0.64, kT/kappa 0.04, lambda 1): the wall time per
realisation-step of ``simulate_ensemble`` with energy "exact" (the default energy at this excess area: exact
area, Helfrich energy and constraint by quadrature on the run-time grid ``spectral.exact_grid``, at its noisy
tolerance) and with energy
"expanded" (the cubic tables), the same fixed step (max_stable_step / 2 of the expanded problem at rest), the
same ensemble and initial states, the single-realisation path (what a run of fewer than 8 realisations takes),
exp_heun (the run's default stepper) and exp_euler, in a shear flow of the default scene's kind (its first
segment: simple shear at S 30, the rates in t_kappa units) and at zero flow. One thread
(numba.set_num_threads(1), BLAS on one thread), compiled and warmed beforehand, best of ``--repeat`` timings; the
load average is printed (the machine may be shared). Also the cost of the exact pieces a step calls
(``exact_compiled.exact_evaluate`` by ``want``, ``exact_step.exact_gradients_hessian``, ``exact_step.
exact_line_project``), at the ensemble's states, and how far the run grid moves
the values and gradients against the noise-free grid (tol 1e-10) at the last states of the exact runs.

Target (issue 24): exact at most 5 times expanded at q_max 6, at most 3 times at q_max 8.

Usage: python benchmarks/exact_step_cost.py [--q 4 6 8] [--ensemble 4] [--steps 200] [--repeat 5]
                                            [--out benchmarks/results/exact_step_cost.md]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402

from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.config import default_scene  # noqa: E402
from harmonicvesicle.kernels.cache import kernel_for  # noqa: E402
from harmonicvesicle.model import problem_from_kernel, sphere_state  # noqa: E402
from harmonicvesicle.model.exact_compiled import evaluate_on, exact_evaluate, geometry_tables  # noqa: E402
from harmonicvesicle.model.exact_step import exact_gradients_hessian, exact_line_project  # noqa: E402
from harmonicvesicle.model.spectral import EXACT_GRID_TOL, EXACT_GRID_TOL_NOISY, exact_grid  # noqa: E402
from harmonicvesicle.solvers.core import AREA_TOL  # noqa: E402
from harmonicvesicle.solvers import FlowProtocol, max_stable_step, simulate_ensemble  # noqa: E402

DELTA, KT, LAM = 0.64, 0.04, 1.0
SCHEMES = ("exp_heun", "exp_euler")


def shear_rates():
    """(s, omega) of the default scene's first segment in t_kappa units (simple shear: omega = s)."""
    scene = default_scene()
    tk = scene.t_kappa_s
    seg = scene.flow[0]
    return seg.strain_rate_per_s * tk, seg.vorticity_per_s * tk


def _time(P, u0, h, n_steps, scheme, flow, repeat):
    kw = dict(step=h, scheme=scheme, batched=False, flow=flow)
    simulate_ensemble(P, u0, t_end=2 * h, seed=1, **kw)        # compile, warm
    best = np.inf
    for r in range(repeat):
        t = time.perf_counter()
        res = simulate_ensemble(P, u0, t_end=n_steps * h, seed=2 + r, record_every=n_steps, **kw)
        best = min(best, time.perf_counter() - t)
        assert res.ok, res.message
    return best / (n_steps * u0.shape[0]) * 1e6, res.u[:, -1]


def grid_change_at(P, U):
    """The run grid against the noise-free one (tol 1e-10) at the states U: max relative change of A, of F, of
    F in kT, and of grad A, grad F relative to their max."""
    fine = geometry_tables(P.modes, *exact_grid(P, EXACT_GRID_TOL))
    out = np.zeros(5)
    for u in U:
        (a0, f0, _), ga0, ge0 = evaluate_on(P.geometry, u)
        (a1, f1, _), ga1, ge1 = evaluate_on(fine, u)
        out = np.maximum(out, [abs(a0 - a1) / a1, abs(f0 - f1) / f1, abs(f0 - f1) / KT,
                               np.max(np.abs(ga0 - ga1)) / np.max(np.abs(ga1)),
                               np.max(np.abs(ge0 - ge1)) / np.max(np.abs(ge1))])
    return out, fine[0].shape[1], fine[1].shape[2]


def _evaluate_time(P, U, want, calls=400, repeat=5):
    """Wall time of one exact-geometry call (us) over the states U, best of repeat: exact_evaluate(want) for
    want 0-3; "hessian": exact_step.exact_gradients_hessian (the step's first evaluation); "project":
    exact_step.exact_line_project from U moved off the area by 1e-2 / l of a normal draw (a noisy step's size)
    along Gamma grad A."""
    n = P.n_modes
    ge, ga, hv = np.empty(n), np.empty(n), np.empty(n)
    rng = np.random.default_rng(0)
    X = U + 1e-2 * rng.normal(size=U.shape) / P.modes[:, 0]
    D = np.array([P.gamma * evaluate_on(P.geometry, u, 1)[1] for u in U])

    def call(c):
        k = c % U.shape[0]
        if want == "hessian":
            exact_gradients_hessian(U[k], P.geometry, P.gamma, ge, ga, hv)
        elif want == "project":
            exact_line_project(X[k].copy(), D[k], P.geometry, P.area0, AREA_TOL)
        else:
            exact_evaluate(U[k], P.geometry, want, ge, ga)

    call(0)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for c in range(calls):
            call(c)
        best = min(best, time.perf_counter() - t)
    return best / calls * 1e6


def measure(q, n_real, n_steps, repeat, wants):
    kernel = kernel_for(TruncationKey(q), notify=None)
    expanded = problem_from_kernel(kernel, viscosity_contrast=LAM, thermal=KT, excess_area=DELTA)
    exact = problem_from_kernel(kernel, viscosity_contrast=LAM, thermal=KT, excess_area=DELTA, energy="exact")
    h = max_stable_step(expanded) / 2
    u0 = np.array([sphere_state(exact, np.random.default_rng(i)) for i in range(n_real)])
    s, w = shear_rates()
    row = dict(q=q, n=exact.n_modes, grid=(exact.geometry[0].shape[1], exact.geometry[1].shape[2]), h=h)
    states = []
    for flow_name, flow in (("shear", FlowProtocol.constant(s, w)), ("rest", None)):
        for scheme in SCHEMES:
            for name, P in (("expanded", expanded), ("exact", exact)):
                row[flow_name, scheme, name], last = _time(P, u0, h, n_steps, scheme, flow, repeat)
                if name == "exact":
                    states.append(last)
    row["evaluate"] = {k: _evaluate_time(exact, u0, int(k) if k.isdigit() else k) for k in wants}
    row["grid_change"], *row["fine_grid"] = grid_change_at(exact, np.concatenate(states))
    return row


WANT_NAMES = {0: "values (A, F)", 1: "A and grad A", 2: "A, F and both gradients", 3: "A alone",
              "hessian": "want 2 and H (Gamma grad A)", "project": "projection onto A0"}


def report(rows, a, load):
    s, w = shear_rates()
    lines = ["# Exact geometry against the cubic tables: the cost of a noisy step", "",
             f"Written by `python benchmarks/exact_step_cost.py` (protocol in its docstring). Wall time per "
             f"realisation-step (us), one thread, ensemble {a.ensemble} (single-realisation path), {a.steps} steps, "
             f"best of {a.repeat}; Delta {DELTA}, kT/kappa {KT}, lambda {LAM}; shear: s = omega = {s:.4g} / t_kappa "
             f"(the default scene's first segment), rest: zero flow; step max_stable_step / 2 of the expanded "
             f"problem. Load average {load[0]:.2f} / {load[1]:.2f} (1 / 5 min) on {os.cpu_count()} cores.", "",
             "| q_max | modes | exact grid | step | flow | scheme | expanded (us) | exact (us) | exact / expanded |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for flow in ("shear", "rest"):
            for scheme in SCHEMES:
                e, x = r[flow, scheme, "expanded"], r[flow, scheme, "exact"]
                lines.append(f"| {r['q']} | {r['n']} | {r['grid']} | {r['h']:.3g} | {flow} | {scheme} | {e:.1f} | "
                             f"{x:.1f} | {x / e:.2f} |")
    lines += ["", "One exact-geometry call at the ensemble's states (us; the docstring of _evaluate_time says which):", "",
              "| q_max | " + " | ".join(f"{'want ' + k if k.isdigit() else k}: "
                                       f"{WANT_NAMES.get(int(k) if k.isdigit() else k, '')}"
                                       for k in rows[0]["evaluate"]) + " |",
              "|---|" + "---|" * len(rows[0]["evaluate"])]
    lines += [f"| {r['q']} | " + " | ".join(f"{v:.1f}" for v in r["evaluate"].values()) + " |" for r in rows]
    lines += ["", f"The run grid (noisy problems: tol {EXACT_GRID_TOL_NOISY:g}) against the noise-free grid (tol "
              f"{EXACT_GRID_TOL:g}) at the last states of the exact runs above (max over {len(SCHEMES) * 2} runs x "
              f"{a.ensemble} realisations):", "",
              "| q_max | run grid | tol 1e-10 grid | A (relative) | F (relative) | F (kT) | grad A (of max) | "
              "grad F (of max) |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['q']} | {r['grid']} | {tuple(r['fine_grid'])} | " + " | ".join(f"{x:.1e}" for x in r["grid_change"])
              + " |" for r in rows]
    target = {6: 5.0, 8: 3.0}
    verdicts = []
    for r in rows:
        if r["q"] in target:
            worst = max(r[f, sc, "exact"] / r[f, sc, "expanded"] for f in ("shear", "rest") for sc in SCHEMES)
            ok = "met" if worst <= target[r["q"]] else "not met"
            verdicts.append(f"q_max {r['q']}: at most {target[r['q']]:g}x, worst ratio {worst:.2f} ({ok})")
    if verdicts:
        lines += ["", "Target: " + "; ".join(verdicts) + "."]
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--q", type=int, nargs="+", default=[4, 6, 8])
    ap.add_argument("--ensemble", type=int, default=4)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--want", nargs="+", default=["0", "1", "2", "3", "hessian", "project"],
                    help="calls timed: exact_evaluate modes 0-3, hessian, project")
    ap.add_argument("--out", default="benchmarks/results/exact_step_cost.md")
    a = ap.parse_args()
    numba.set_num_threads(1)
    from harmonicvesicle.model.exact_compiled import single_thread_blas

    with single_thread_blas():
        rows = [measure(q, a.ensemble, a.steps, a.repeat, a.want) for q in a.q]
    text = report(rows, a, os.getloadavg())
    print(text)
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        with open(a.out, "w") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
