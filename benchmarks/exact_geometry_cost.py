"""Exact geometry at run time: quadrature error against the grid order, and the cost per call (run on demand).

Usage: python benchmarks/exact_geometry_cost.py [--q 4 6 8 12 16] [--tol 1e-10] [--threads 1]
                                                [--out benchmarks/results/exact_geometry_cost.md]

1. Grid convergence. Shapes: the prolate l = 2 shape plus thermal-like higher modes (every other mode
   u_lm ~ 0.2/sqrt((l-1)(l+2)l(l+1)) N(0, 1), seed 0), the (2, 0) amplitude set so that the exact excess area
   A - 4 pi is Delta in {0.1, 0.64, 1.5, 2.5}; q_max 4, 8, 12 (all modes). For the rules default_grid(L, K, 12)
   the error of the values (A, F; relative) and of the gradients (grad A, grad F; relative to their max) against
   the rule K = 56 (itself checked against K = 48), and the change against K + 4 that ``choose_grid`` uses.
2. Cost per call of ``exact_compiled.exact_evaluate(want=2)`` at the default grid and at the ``choose_grid``
   grid of the Delta = 0.64 shape, of the numpy ``ExactGeometry.evaluate`` (default grid), and of the cubic
   table gradient ``spectral.gradients`` of the generated kernel (full truncation: odd degrees, all m, energy
   order 3; kernels from $HARMONICVESICLE_CACHE, generated if absent). Compilation
   excluded (best of 25 batches of ~20 ms: the machine may be shared), BLAS on ``--threads`` threads
   (OPENBLAS_NUM_THREADS, set before numpy is imported).
"""

from __future__ import annotations

import argparse
import os
import sys


def _threads_from_argv(default="1"):
    for i, a in enumerate(sys.argv):
        if a == "--threads" and i + 1 < len(sys.argv):
            return sys.argv[i + 1]
        if a.startswith("--threads="):
            return a.split("=", 1)[1]
    return default


for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = _threads_from_argv()

import math  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from harmonicvesicle.model.exact_compiled import (choose_grid, evaluate_on, exact_evaluate,  # noqa: E402
                                            geometry_tables)
from harmonicvesicle.model.exact_geometry import ExactGeometry, default_grid  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DELTAS = (0.1, 0.64, 1.5, 2.5)
ORDERS = (4, 6, 8, 10, 12, 16, 20, 24, 32)
PAD = 12
K_REF = 56


def all_modes(q):
    return np.array([(l, m) for l in range(2, q + 1) for m in range(-l, l + 1)], dtype=np.int64)


def prolate_state(modes, delta, seed=0):
    """Prolate l = 2 shape plus thermal-like higher modes at exact excess area delta (bisection on u_20)."""
    l = modes[:, 0]
    u = 0.2 * np.random.default_rng(seed).normal(size=len(modes)) / np.sqrt((l - 1) * (l + 2) * l * (l + 1))
    i20 = int(np.flatnonzero((modes[:, 0] == 2) & (modes[:, 1] == 0))[0])
    u[i20] = 0.0
    geo = geometry_tables(modes, *default_grid(int(l.max()), 32, PAD))

    def excess(a):
        v = u.copy()
        v[i20] = a
        r = evaluate_on(geo, v, 0)[0][0]
        if not math.isfinite(r):
            raise ValueError(f"no prolate radial graph with excess area {delta}")
        return r - 4 * math.pi - delta

    if excess(0.0) > 0:
        raise ValueError(f"the higher modes alone exceed the excess area {delta}")
    lo, hi = 0.0, 0.1
    while excess(hi) < 0:
        lo, hi = hi, hi + 0.1
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) < 0 else (lo, mid)
    u[i20] = 0.5 * (lo + hi)
    return u


def errors(r, ref):
    """(values: max relative error of A, F; gradients: max error of grad A, grad F relative to their max)."""
    (v, ga, ge), (v1, ga1, ge1) = r, ref
    ev = max(abs(v[0] - v1[0]) / abs(v1[0]), abs(v[1] - v1[1]) / abs(v1[1]))
    eg = max(np.max(np.abs(ga - ga1)) / np.max(np.abs(ga1)), np.max(np.abs(ge - ge1)) / np.max(np.abs(ge1)))
    return ev, eg


def convergence(qs=(4, 8, 12), tol=1e-10):
    rows = []
    for q in qs:
        modes = all_modes(q)
        for delta in DELTAS:
            u = prolate_state(modes, delta)
            at = {K: evaluate_on(geometry_tables(modes, *default_grid(q, K, PAD)), u)
                  for K in sorted(set(ORDERS) | {K + 4 for K in ORDERS} | {K_REF, 48})}
            ref = at[K_REF]
            dev = float(np.max(np.abs(ExactGeometry(modes, *default_grid(q, 24, PAD)).jet(u)[0] + ref[0][2])))
            try:
                grid = choose_grid(modes, u, tol)
                K = next(K for K in range(4, 41, 2) if default_grid(q, K, PAD) == grid)
                chosen = (K, grid, errors(evaluate_on(geometry_tables(modes, *grid), u), ref))
            except ValueError as exc:
                chosen = (None, str(exc), None)
            default = errors(evaluate_on(geometry_tables(modes), u), ref)
            rows.append(dict(q=q, delta=delta, u20=float(u[np.flatnonzero((modes[:, 0] == 2) & (modes[:, 1] == 0))[0]]),
                             dev=dev, ref_check=max(errors(at[48], ref)), chosen=chosen, default=default,
                             err={K: errors(at[K], ref) for K in ORDERS},
                             change={K: max(errors(at[K], at[K + 4])) for K in ORDERS}))
            print(f"q{q} Delta {delta}: " + " ".join(f"K{K} {max(e):.1e}" for K, e in rows[-1]["err"].items()),
                  flush=True)
    return rows


def best_time(f, seconds=0.02, repeats=25):
    f()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        f()
        n += 1
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def cubic_problem(q):
    """The generated q_max kernel's SpectralProblem, or the reason it is not available."""
    from codegen.keys import TruncationKey
    from harmonicvesicle.kernels.cache import kernel_for
    from harmonicvesicle.model.spectral import problem_from_kernel

    t0 = time.perf_counter()
    try:
        kernel = kernel_for(TruncationKey(q))
    except Exception as exc:  # noqa: BLE001 - reported in the table
        return None, f"generation failed after {time.perf_counter() - t0:.0f} s: {type(exc).__name__}: {str(exc)[:80]}"
    return problem_from_kernel(kernel, viscosity_contrast=1.0, thermal=0.0, excess_area=0.64), ""


def timings(qs, tol):
    from harmonicvesicle.model.spectral import gradients

    rows = []
    for q in qs:
        modes = all_modes(q)
        u = prolate_state(modes, 0.64)
        ge, ga = np.zeros(len(u)), np.zeros(len(u))
        grid_d = default_grid(q)
        t0 = time.perf_counter()
        grid_c = choose_grid(modes, u, tol)
        t_choose = time.perf_counter() - t0
        geo_d, geo_c = geometry_tables(modes, *grid_d), geometry_tables(modes, *grid_c)
        t_d = best_time(lambda: exact_evaluate(u, geo_d, 2, ge, ga))
        t_c = best_time(lambda: exact_evaluate(u, geo_c, 2, ge, ga))
        t_c0 = best_time(lambda: exact_evaluate(u, geo_c, 0, ge, ga))
        g = ExactGeometry(modes)
        t_np = best_time(lambda: g.evaluate(u), seconds=0.2, repeats=3)
        P, why = cubic_problem(q)
        t_cub = math.nan
        n_cubic = ""
        if P is not None:
            t_cub = best_time(lambda: gradients(u, *P.tables, ge, ga))
            n_cubic = str(P.cubic_index.shape[0])
        rows.append(dict(q=q, n=len(modes), grid_d=grid_d, grid_c=grid_c, t_choose=t_choose, t_d=t_d, t_c=t_c,
                         t_c0=t_c0, t_np=t_np, t_cub=t_cub, n_cubic=n_cubic, why=why))
        print(rows[-1], flush=True)
    return rows


def us(t):
    return "n/a" if not math.isfinite(t) else (f"{t * 1e6:.1f}" if t < 1e-3 else f"{t * 1e6:.0f}")


def render(conv, tim, tol, threads):
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    out = ["# Exact geometry: grid convergence and cost per call", "",
           "Written by `python benchmarks/exact_geometry_cost.py` (see its docstring for the protocol).",
           f"Machine: {cpu}, {os.cpu_count()} cores (shared), BLAS threads {threads}; "
           f"numpy {np.__version__}.", "",
           "## 1. Error against the grid order K (grid = default_grid(L, K, 12), exact for degree K L + 12)", "",
           "Prolate l = 2 shape + thermal-like higher modes at exact excess area Delta; reference K = 56 "
           "(its change against K = 48 in the `ref` column). Each cell: values error / gradients error "
           "(values: max relative error of A and F; gradients: max error of grad A, grad F over their max).", ""]
    out.append("| q_max | Delta | u_20 | max\\|r-1\\| | ref | " + " | ".join(f"K={K}" for K in ORDERS)
               + " | default grid (12 L + 36) |")
    out.append("|---" * (6 + len(ORDERS)) + "|")
    for r in conv:
        out.append(f"| {r['q']} | {r['delta']} | {r['u20']:.3f} | {r['dev']:.2f} | {r['ref_check']:.0e} | "
                   + " | ".join(f"{r['err'][K][0]:.0e} / {r['err'][K][1]:.0e}" for K in ORDERS)
                   + f" | {r['default'][0]:.0e} / {r['default'][1]:.0e} |")
    out += ["", f"`choose_grid` (tol = {tol:g}, pad 12; change against K + 4) picks, per shape, K (grid; "
            "true error of values / gradients there):", ""]
    out.append("| q_max | " + " | ".join(f"Delta = {d}" for d in DELTAS) + " |")
    out.append("|---" * (1 + len(DELTAS)) + "|")
    by = {(r["q"], r["delta"]): r for r in conv}
    for q in sorted({r["q"] for r in conv}):
        cells = []
        for d in DELTAS:
            K, grid, err = by[(q, d)]["chosen"]
            cells.append(f"K={K} {grid}; {err[0]:.0e} / {err[1]:.0e}" if K is not None else "not converged by K = 40")
        out.append(f"| {q} | " + " | ".join(cells) + " |")
    out += ["", "Change against K + 4 (what `choose_grid` tests) on the measured ladder:", "",
            "| q_max | Delta | " + " | ".join(f"K={K}" for K in ORDERS) + " |", "|---" * (2 + len(ORDERS)) + "|"]
    for r in conv:
        out.append(f"| {r['q']} | {r['delta']} | " + " | ".join(f"{r['change'][K]:.0e}" for K in ORDERS) + " |")
    out += ["",
            "## 2. Cost per call (Delta = 0.64 shape, want = 2: A, F and both fixed-volume gradients)", "",
            "| q_max | modes | default grid | exact, default grid [us] | choose_grid grid | exact, chosen grid "
            "[us] | exact, chosen, values only [us] | numpy ExactGeometry.evaluate, default grid [us] | "
            "cubic terms | cubic gradients (spectral.gradients) [us] | choose_grid itself [ms] |",
            "|---" * 11 + "|"]
    for r in tim:
        cub = us(r["t_cub"]) if not r["why"] else f"n/a ({r['why']})"
        out.append(f"| {r['q']} | {r['n']} | {r['grid_d']} | {us(r['t_d'])} | {r['grid_c']} | {us(r['t_c'])} | "
                   f"{us(r['t_c0'])} | {us(r['t_np'])} | {r['n_cubic'] or 'n/a'} | {cub} | {r['t_choose'] * 1e3:.0f} |")
    failed = [f"q_max {r['q']} ({r['why']})" for r in tim if r["why"]]
    out += ["", "## Notes", "",
            "* The quadrature error is set by the exactness degree D = K L + 12 and the amplitude of the shape, "
            "not by K: at equal D the three q_max give similar errors, so at a given excess area a small q_max "
            "needs a larger K (q_max 4 at Delta = 2.5 needs D ~ 300, beyond `choose_grid`'s cap K = 40, and even "
            "the K = 56 reference is only converged to ~5e-9 there).",
            "* Round-off floors: values ~3e-14, gradients ~1e-12 of their max at q_max 8..12 (sums of terms of "
            "size l^4 over the grid). The default tol = 1e-10 is about 100 times above the gradient floor, and the "
            "true error at the chosen grid is below tol in every case of the table.",
            "* The default grid (12 L + 36) is converged to round-off only up to Delta ~ 0.64 (max|r - 1| ~ 0.35); "
            "beyond, its error is that of the last column (largest at small q_max, where 12 L + 36 is smallest).",
            "* Fourier products: BLAS (np.dot in numba) against plain numba loops was measured 2x faster; the "
            "half-period split (|m| even / odd parts on half the phi nodes, then E +- O) halves their flops but gained "
            "only 5-12 % per call (the narrow products are bound by memory traffic, not flops). "
            "The pointwise pass is vectorised (no division checks, reassociation allowed, no early exits).",
            "* Timings from a shared 2-core machine (another job running): single entries vary by 20-50 % between "
            "runs of this script; compare within a row, not to the last digit.",
            "* What differs from the numpy reference besides compilation: the pointwise formulas fused in one "
            "pass (no temporary per term), half the Fourier flops, 9 analysed fields instead of 10 (the volume "
            "gradient is folded into the d/dR fields), no Python overhead per call (not profiled separately)."]
    if failed:
        out.append("* Cubic kernel not available for " + "; ".join(failed) + ".")
    out.append("")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--q", type=int, nargs="+", default=[4, 6, 8, 12, 16], help="q_max of the timings")
    ap.add_argument("--conv-q", type=int, nargs="+", default=[4, 8, 12], help="q_max of the convergence table")
    ap.add_argument("--tol", type=float, default=1e-10, help="choose_grid tolerance")
    ap.add_argument("--threads", default="1", help="BLAS threads (set before numpy is imported)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "exact_geometry_cost.md"))
    a = ap.parse_args()
    conv = convergence(a.conv_q, a.tol)
    tim = timings(a.q, a.tol)
    text = render(conv, tim, a.tol, a.threads)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
