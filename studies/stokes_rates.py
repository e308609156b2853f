"""The spectral model's hydrodynamics against the boundary integrals, on the rates of the modes.

For a shape of the model (all modes of the flow-plane symmetric truncation at q_max, random amplitudes
falling as 1/l^2, put on the exact area of the excess area Delta) in the flow u_inf = s (y, x, 0) + omega
(y, -x, 0), the rates du/dt of the modes:

* of the spectral model at leading and at second order (``model_drift``, exact geometry, the same shape);
* of the boundary-integral solution (``harmonicvesicle.stokes.stepper.mode_rates``: one semi-implicit step of
  dt = 1e-6 t_kappa, the modes read back along the rays; the step's implicit term changes a rate by about dt
  times the rate, 1e-4 relative or less here), on a grid of degree p.

The error of an order is max |du/dt - du/dt_exact| / max |du/dt_exact|. The expansion is in the deformation
|u| ~ sqrt(Delta), so the leading order's error should fall as Delta^(1/2) and the second order's as Delta
(the slopes are least-squares fits of log error on log Delta over the smallest three Delta).

    python studies/stokes_rates.py [--q-max 4] [--p 10] [--lam 1 5 0.2] [--delta 0.0025 0.01 0.04 0.16 0.64]

writes studies/results/stokes_rates/stokes_rates.md and .csv (the csv's first line is the command).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from study_sweeps import write_commented_csv  # noqa: E402

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "stokes_rates")


def rate_errors(q_max: int, p: int, lam: float, delta: float, s: float, w: float, seed: int = 3, dt: float = 1e-6):
    """(leading error, second error, p + 2 difference of the exact rates, wall s) at one Delta."""
    from codegen.keys import TruncationKey
    from harmonicvesicle.kernels.cache import kernel_for
    from harmonicvesicle.model import model_drift
    from harmonicvesicle.model.spectral import onto_area, problem_from_kernel
    from harmonicvesicle.stokes import stepper as bi
    from harmonicvesicle.stokes.harmonics import SphereGrid

    t0 = time.perf_counter()
    rates, u, P = {}, None, None
    for h in ("leading", "second"):
        k = kernel_for(TruncationKey(q_max, odd=False, symmetric_only=True, hydrodynamics=h))
        P = problem_from_kernel(k, viscosity_contrast=lam, thermal=0.0, excess_area=delta, energy="exact")
        if u is None:
            u0 = np.random.default_rng(seed).normal(size=P.n_modes) / P.degrees.astype(float) ** 2
            u = onto_area(P, u0)
        r = np.empty(P.n_modes)
        model_drift(u, float(s), float(w), P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables,
                    P.hydro, r)
        rates[h] = r
    B = bi.BoundaryIntegralProblem(P, p, lam)
    read = SphereGrid(2 * p + 8)
    ex = bi.mode_rates(P, bi.surface_of(B, SphereGrid(p), u), s, w, lam, read, dt=dt)
    ex2 = bi.mode_rates(P, bi.surface_of(B, SphereGrid(p + 2), u), s, w, lam, read, dt=dt)
    n = np.max(np.abs(ex))
    return (float(np.max(np.abs(rates["leading"] - ex)) / n), float(np.max(np.abs(rates["second"] - ex)) / n),
            float(np.max(np.abs(ex2 - ex)) / n), time.perf_counter() - t0)


def slope(d, e):
    return float(np.polyfit(np.log(d), np.log(e), 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q-max", type=int, default=4)
    ap.add_argument("--p", type=int, default=10)
    ap.add_argument("--lam", type=float, nargs="+", default=[1.0, 5.0, 0.2])
    ap.add_argument("--delta", type=float, nargs="+", default=[0.0025, 0.01, 0.04, 0.16, 0.64])
    ap.add_argument("--chi", type=float, default=1.0, help="simple shear: s = omega = chi/2")
    ap.add_argument("--name", default="stokes_rates")
    a = ap.parse_args(argv)
    command = "python studies/stokes_rates.py " + " ".join(sys.argv[1:] if argv is None else argv)
    rows = []
    for lam in a.lam:
        for d in a.delta:
            lead, sec, res, wall = rate_errors(a.q_max, a.p, lam, d, a.chi / 2, a.chi / 2)
            rows.append(dict(q_max=a.q_max, p=a.p, lam=lam, delta=d, chi=a.chi, leading_error=lead,
                             second_error=sec, exact_p_plus_2_difference=res, wall_s=wall))
            print(rows[-1], flush=True)
    os.makedirs(OUT, exist_ok=True)
    write_commented_csv(os.path.join(OUT, a.name + ".csv"), rows, command)
    lines = ["# Rates of the modes: the spectral model's hydrodynamics against the boundary integrals", "",
             f"Written by `{command}` (protocol in the script's docstring); simple shear chi = {a.chi:g}, q_max = "
             f"{a.q_max}, grid degree p = {a.p}. Errors relative to max |du/dt| of the boundary integrals; "
             "`p + 2` is the boundary integrals' own change from p to p + 2.", "",
             "| lambda | Delta | leading error | second error | exact, p to p + 2 |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['lam']:g} | {r['delta']:g} | {r['leading_error']:.3g} | {r['second_error']:.3g} | "
                     f"{r['exact_p_plus_2_difference']:.2g} |")
    lines += ["", "Slopes of log error on log Delta over the smallest three Delta:", ""]
    for lam in a.lam:
        sub = sorted((r for r in rows if r["lam"] == lam), key=lambda r: r["delta"])[:3]
        d = [r["delta"] for r in sub]
        lines.append(f"- lambda {lam:g}: leading {slope(d, [r['leading_error'] for r in sub]):.2f}, second "
                     f"{slope(d, [r['second_error'] for r in sub]):.2f}")
    with open(os.path.join(OUT, a.name + ".md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
