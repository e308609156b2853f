"""What batching realisations could gain in the exact-geometry evaluation: a bound from its BLAS products.

Usage: NUMBA_NUM_THREADS=1 python benchmarks/exact_batching_bound.py [--q 4 6 8] [--blocks 8 32]

The one part of ``exact_compiled.exact_evaluate`` (energy, area and both gradients, ``want = 2``) whose cost per
realisation falls when realisations are stacked is its four BLAS products over the azimuthal Fourier tables
(the synthesis of the jet, 6 blocks of nt theta rows, and the analysis of the 9 blocks, each against the even
and the odd table): stacked for a block of R realisations they are one taller product each. The Legendre sums
and the pointwise formulas do the same work per realisation either way (they are loops over the nodes
already). This times one evaluation at a noisy state on the run-time grid of a noisy run (``spectral.
exact_grid`` at its noisy tolerance; q_max 4, 6, 8, Delta 0.64) and the four products at their shapes, alone
(R = 1) and stacked (per realisation), and prints the bound on the speed-up of a batched evaluation: the
evaluation's time over itself less what stacking saves in the products. One thread (BLAS and numba), best of
5. Writes benchmarks/results/exact_batching_bound.md.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.kernels.cache import kernel_for  # noqa: E402
from harmonicvesicle.model import problem_from_kernel, sphere_state  # noqa: E402
from harmonicvesicle.model.exact_compiled import _split_tables, exact_evaluate, geometry_tables  # noqa: E402
from harmonicvesicle.model.spectral import EXACT_GRID_TOL_NOISY, exact_grid  # noqa: E402

RESULT = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "exact_batching_bound.md"


def best_us(call, reps=1000, repeat=5) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(reps):
            call()
        best = min(best, (time.perf_counter() - t0) / reps)
    return best * 1e6


def products_us(shapes, R, rng) -> float:
    """us per realisation of the four products stacked for R realisations."""
    total = 0.0
    for rows, inner, cols in shapes:
        a = rng.standard_normal((rows * R, inner))
        b = rng.standard_normal((inner, cols))
        out = np.empty((rows * R, cols))
        total += best_us(lambda: np.dot(a, b, out), reps=max(50, 2000 // R)) / R
    return total


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q", type=int, nargs="+", default=[4, 6, 8])
    ap.add_argument("--blocks", type=int, nargs="+", default=[8, 32])
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    rows = []
    for q in args.q:
        P = problem_from_kernel(kernel_for(TruncationKey(q), notify=None), viscosity_contrast=1.0, thermal=0.04,
                                excess_area=0.64)
        n_theta, n_phi = exact_grid(P, EXACT_GRID_TOL_NOISY)
        geo = geometry_tables(P.modes, n_theta, n_phi)
        Pl, T, _, _ = geo
        nt = Pl.shape[1]
        ns = 2 if T.shape[2] % 2 == 0 else 1
        _, _, T0s, T1s = _split_tables(T[0], ns)
        u = sphere_state(P, rng)
        ge, ga = np.empty(P.n_modes), np.empty(P.n_modes)
        exact_evaluate(u, geo, 2, ge, ga)
        evaluation = best_us(lambda: exact_evaluate(u, geo, 2, ge, ga))
        tables = [T0s] + ([T1s] if ns == 2 else [])
        shapes = [(6 * nt, t.shape[0], t.shape[1]) for t in tables] + [(9 * nt, t.shape[1], t.shape[0]) for t in tables]
        alone = products_us(shapes, 1, rng)
        stacked = {R: products_us(shapes, R, rng) for R in args.blocks}
        rows.append((q, f"{n_theta} x {n_phi}", evaluation, alone, stacked))
        print(rows[-1], flush=True)
    head = " | ".join(f"products stacked R {R} (us) | bound R {R}" for R in args.blocks)
    lines = ["# Exact geometry: what batching realisations could gain\n",
             "`NUMBA_NUM_THREADS=1 python benchmarks/exact_batching_bound.py` (module docstring): one exact "
             "evaluation (energy, area, both gradients) at a noisy state on the noisy run grid, its four BLAS "
             "products alone and stacked per realisation, and the bound on a batched evaluation's speed-up "
             "(evaluation / (evaluation - saved)). One thread, best of 5.\n",
             f"| q_max | grid | evaluation (us) | products alone (us) | {head} |",
             "|---|---|---|---|" + "---|---|" * len(args.blocks)]
    for q, grid, ev, alone, stacked in rows:
        cells = " | ".join(f"{stacked[R]:.2f} | {ev / (ev - (alone - stacked[R])):.2f}" for R in args.blocks)
        lines.append(f"| {q} | {grid} | {ev:.1f} | {alone:.2f} | {cells} |")
    load = os.getloadavg()[0]
    RESULT.write_text("\n".join([*lines, "", f"Load average {load:.2f} (1 min) at the end, {os.cpu_count()} cores.", ""]))
    print(f"wrote {RESULT}")


if __name__ == "__main__":
    main()
