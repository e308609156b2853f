"""Where the O(sqrt Delta) corrections move LTV's edges: the spectral model at q_max = 2, noise free.

Stage: a study on top of the spectral sweeps (run on demand, not a test).

The spectral model at q_max = 2 (flow-plane symmetric modes, leading-order hydrodynamics) is LTV at
leading order in sqrt(Delta) (README, codegen finding 3); at finite excess area it carries corrections of
relative order sqrt(Delta). This study locates, by bisection of the noise-free attractor search of
:mod:`harmonicvesicle.sweeps.spectral` (the classification of a ``model = "spectral"`` sweep), the two edges
of the steady states along Lambda at S = 3 and 30: the TT edge (psi of the fixed point changes sign;
LTV: Lambda = 2/sqrt 3 at every S) and the edge where the steady state gives way to a cycle (TR or TU; LTV:
the Hopf line or, at small S, the saddle-node line), for excess areas 0.01 to 0.64 (energy "auto": the
cubic expansion up to 0.2, exact geometry above), and prints them beside LTV's.

Usage::

    python studies/spectral_q2_edges.py [--deltas 0.01 0.04 0.16 0.64] [--S 3 30] [--iterations 9]
"""

from __future__ import annotations

import argparse
import math
import time

from harmonicvesicle.reduced import classify, model_parameters
from harmonicvesicle.observe.regimes import TR, TT, TT_NEGATIVE_PSI, TU, UNDETERMINED
from harmonicvesicle.sweeps import compute_point, ensure_kernels, spectral_sweep_from_dict
from harmonicvesicle.sweeps import options_dict


def spectral_regime(delta, S, lam):
    sw = spectral_sweep_from_dict({"model": "spectral", "scene": {"vesicle": {"excess_area": delta},
                                                                  "model": {"q_max": 2, "noise": False}},
                                   "fixed": {"S": S, "Lambda": lam}, "axes": {"model.q_max": [2]}})
    ensure_kernels(sw)
    return int(compute_point({"point": sw.points[0], "k": 0, "search": options_dict(sw.search)})["regime"])


def ltv_regime(delta, S, lam):
    return classify(model_parameters("ltv", S, lam)).regime


def bisect(f, lo, hi, left, iterations):
    """The change of f(x) from the class set ``left`` (at lo) to outside it (at hi)."""
    if f(lo) not in left or f(hi) in left:
        return math.nan
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if f(mid) in left:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--deltas", type=float, nargs="+", default=[0.01, 0.04, 0.16, 0.64])
    ap.add_argument("--S", type=float, nargs="+", default=[3.0, 30.0])
    ap.add_argument("--iterations", type=int, default=9)
    args = ap.parse_args()
    t0 = time.perf_counter()
    print("| model | excess area | S | TT edge (TT -> TT_negative_psi) | steady -> cycle edge |")
    print("|---|---:|---:|---:|---:|")
    for S in args.S:
        rows = [("LTV", 0.0, ltv_regime)] + [("spectral q_max 2", d, spectral_regime) for d in args.deltas]
        for name, d, fn in rows:
            f = (lambda x, d=d, fn=fn: fn(d, S, x))
            tt = bisect(f, 0.9, 1.5, {TT}, args.iterations)
            cyc = bisect(f, 1.0, 2.2, {TT, TT_NEGATIVE_PSI}, args.iterations)
            print(f"| {name} | {d:g} | {S:g} | {tt:.4f} | {cyc:.4f} |", flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s; bisection of {args.iterations} steps: edges to "
          f"{0.6 / 2 ** (args.iterations + 1):.4f} and {1.2 / 2 ** (args.iterations + 1):.4f} in Lambda; "
          f"codes TT {TT}, TR {TR}, TU {TU}, undetermined {UNDETERMINED})")


if __name__ == "__main__":
    main()
