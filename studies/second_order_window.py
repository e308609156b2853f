"""Trembling window of the spectral model at q_max = 2, leading and second-order hydrodynamics, against the reduced models.

Shear at chi = 10 and excess area 0.43 (the source's Table I setting); Lambda moves through the viscosity
contrast, Lambda = (23 lambda + 32) sqrt(Delta) / (8 sqrt(30 pi)). Noise free, flow-plane symmetric
subspace (3 modes), energy order 3 expanded (as the reduced models), the deterministic integrator.

Per model, the same two rules:

* lower edge: the Hopf point of the psi < 0 fixed point, from the linearisation (the fixed point by Newton on
  the drift, continued in Lambda; the drift conserves the area, so one eigenvalue is zero and the other two
  decide), as docs/physics.md asks (near the Hopf line the decay is slow, and finite integrations would move
  the edge);
* upper edge: trembling -> tumbling, where the limit cycle starts to wind (psi turns by more than pi over the
  last 60 tau of 300 tau), located by bisection in Lambda to 1e-4.

The reduced models (LTV, KFM, DBPVM) go through the same two rules on their (Theta, psi) equations.

The second order includes the spin (the membrane's O(f) rigid rotation, Jeffery's term), which moves its
Hopf point to 1.78, 2.03, 2.88 at Delta 0.2, 0.43, 1.0; the committed result files predate it.

Run: ``python studies/second_order_window.py`` (about a minute on 2 cores); writes
``studies/results/second_order_window/window.md`` and ``window.csv``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time
from dataclasses import replace

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root

from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.solvers import FlowProtocol, drift_jacobian, integrate_deterministic  # noqa: E402
from harmonicvesicle.reduced.models import model_parameters  # noqa: E402
from harmonicvesicle.kernels.cache import kernel_for  # noqa: E402
from harmonicvesicle.model.spectral import EMPTY_HYDRO, model_drift, model_values, problem_from_kernel  # noqa: E402

CHI, DELTA = 10.0, 0.43
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "second_order_window")


def contrast_of(Lam, Delta=None):
    Delta = DELTA if Delta is None else Delta
    return (Lam * 8 * math.sqrt(30 * math.pi) / math.sqrt(Delta) - 32) / 23


def S_of(chi=CHI, Delta=None):
    Delta = DELTA if Delta is None else Delta
    return 7 * math.pi * chi / (3 * math.sqrt(3) * Delta)


class Spectral:
    """The symmetric spectral model in shear (units t_kappa): q_max 2 (3 modes) or l = 2, 4 (q_max 4, even).

    ``spin=False`` zeroes the spin tables of the second order (the hydro tuple's entries 4-8), the model as it
    was before the spin; ``delta`` defaults to the module's DELTA."""

    def __init__(self, hydrodynamics, q_max=2, spin=True, delta=None):
        self.delta = DELTA if delta is None else delta
        self.name = self.label(q_max, hydrodynamics, spin)
        self.spin = spin
        self.kernel = kernel_for(TruncationKey(q_max, odd=False, symmetric_only=True, hydrodynamics=hydrodynamics))

    @staticmethod
    def label(q_max, hydrodynamics, spin=True):
        shells = "q_max 2" if q_max == 2 else "l = " + ", ".join(str(l) for l in range(2, q_max + 1, 2))
        return f"spectral {shells}, {hydrodynamics} order" + ("" if spin or hydrodynamics == "leading" else ", no spin")

    def setup(self, Lam):
        lam = contrast_of(Lam, self.delta)
        P = problem_from_kernel(self.kernel, viscosity_contrast=lam, thermal=0.0, excess_area=self.delta)
        if not self.spin:
            P = replace(P, hydro=tuple(P.hydro[:4]) + tuple(EMPTY_HYDRO[4:]))
        s = w = CHI / 2
        tau = S_of(Delta=self.delta) * Lam / (2 * w)
        args = (s, w, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, P.hydro)
        return P, args, tau

    @staticmethod
    def psi(u):
        return 0.5 * np.arctan2(u[..., 0], u[..., 2])

    def trajectory(self, Lam, t_end_tau, u0=None):
        P, args, tau = self.setup(Lam)
        if u0 is None:
            e = math.sqrt(self.delta / 2)
            u0 = np.zeros(P.n_modes)     # the l = 2 entries first (kernel order), higher shells start at zero
            u0[:3] = e * np.array([math.cos(0.3) * math.sin(0.6), -math.sin(0.3), math.cos(0.3) * math.cos(0.6)])
        t = np.linspace(0, t_end_tau * tau, 3001)
        r = integrate_deterministic(P, u0, t, flow=FlowProtocol.constant(args[0], args[1]), rtol=1e-9, atol=1e-12)
        return t / tau, r.u[0]

    def fixed_point(self, Lam, guess):
        P, args, tau = self.setup(Lam)
        n = P.n_modes
        out = np.empty(n)

        def f(u):
            model_drift(np.ascontiguousarray(u), *args, out)
            # the drift is tangent to the area constraint: replace its last component by the constraint
            return out.copy()

        def g(u):
            v = f(u)
            return np.concatenate([v[:n - 1], [model_values(np.ascontiguousarray(u), *P.tables, P.geometry,
                                                             P.area_constant, P.energy_constant)[0] - P.area0]])
        sol = root(g, guess, tol=1e-14)
        J = np.empty((n, n))
        drift_jacobian(np.ascontiguousarray(sol.x), *args, J)
        ev = np.linalg.eigvals(J * tau)
        ev = ev[np.argsort(np.abs(ev))][1:]           # drop the zero eigenvalue (area conservation)
        return sol.x, ev, np.max(np.abs(f(sol.x))) * tau


def reduced_window(model, num=801):
    """(Hopf Lambda, first tumbling Lambda) of a reduced model from the project's sweep (same chi, Delta)."""
    from harmonicvesicle.sweeps.reduced import run_sweep, sweep_from_dict
    sw = sweep_from_dict({"model": model, "flow": "shear", "fixed": {"chi": CHI, "excess_area": DELTA},
                          "axes": {"Lambda": {"start": 1.20, "stop": 2.00, "num": num}}})
    ds = run_sweep(sw, workers=2)
    names = [str(x) for x in ds["regime"].attrs.get("flag_meanings", "").split()]
    reg = ds["regime"].values
    L = ds["Lambda"].values
    codes = dict(zip(names, ds["regime"].attrs.get("flag_values", [])))
    tr, tu = codes.get("TR", 1), codes.get("TU", 2)
    first_tr = int(np.argmax(reg == tr))
    first_tu = first_tr + int(np.argmax(reg[first_tr:] == tu))
    hopf_line = ds["boundary_negative_psi_Lambda"].values
    return float(hopf_line[0]) if hopf_line.size else float(L[first_tr]), float(L[first_tu]), float(L[1] - L[0])


def winding(psi_t):
    """Net turn of psi over the window (rad)."""
    p = np.unwrap(2 * psi_t) / 2
    return abs(p[-1] - p[0])


def tumbles(model, Lam, t_end_tau=300.0, window_tau=60.0):
    t, y = model.trajectory(Lam, t_end_tau)
    sel = t >= t_end_tau - window_tau
    return winding(model.psi(y[sel])) > math.pi


def upper_edge(model, lo, hi, tol=1e-4):
    """Bisection of the TR -> TU edge between a trembling lo and a tumbling hi."""
    assert not tumbles(model, lo) and tumbles(model, hi), (lo, hi)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if tumbles(model, mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def hopf(model, lo, hi, n_grid=46, guess=None):
    """Lambda where the leading complex pair of the psi < 0 fixed point crosses Re = 0 (continuation from lo on
    n_grid points; the first guess of the fixed point from 400 tau at lo, or ``guess``)."""
    if guess is None:
        guess = model.trajectory(lo, 400.0)[1][-1]
    cache = {}

    def re(L):
        nonlocal guess
        x, ev, res = model.fixed_point(L, guess)
        guess = x
        cache[L] = (x, ev, res)
        return float(np.max(ev.real))
    grid = np.linspace(lo, hi, n_grid)
    vals = [re(L) for L in grid]
    for a, b, va, vb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if va < 0 < vb:
            guess = cache[a][0]
            return brentq(re, a, b, xtol=1e-7), cache
    raise RuntimeError(f"no Hopf point in [{lo}, {hi}]: {vals}")


def write_report(rows, out, elapsed, stem="window"):
    """window.md: the table and how it was obtained."""
    lines = [f"# Trembling window at chi = 10, excess area {DELTA:g} (shear): spectral q_max = 2 against the reduced models",
             "", f"Generated by `python studies/second_order_window.py --excess-area {DELTA:g}` ({elapsed:.0f} s on 2 "
             "shared cores). "
             "Noise free; the spectral model in the flow-plane symmetric subspace (3 modes) with the cubic energy "
             "and area (as the reduced models); Lambda moved through the viscosity contrast lambda. Lower edge: "
             "the Hopf point of the psi < 0 fixed point, from the linearisation (all models). Upper edge: the "
             "first tumbling Lambda (psi winds by more than pi over the last 60 tau of 300 tau; bisection to "
             "1e-4 for the spectral model, the sweep grid, spacing 0.001, for the reduced models).", "",
             "| model | Hopf Lambda (lambda) | tumbling from Lambda (lambda) | width in Lambda |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['model']} | {float(r['hopf_Lambda']):.4f} ({float(r['lam_hopf']):.3f}) | "
                     f"{float(r['tumbling_Lambda']):.4f} ({float(r['lam_tumbling']):.3f}) | {float(r['width']):.4f} |")
    with open(os.path.join(out, stem + ".md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=OUT)
    ap.add_argument("--report-only", action="store_true", help="rewrite the markdown from the csv")
    ap.add_argument("--excess-area", type=float, default=0.43,
                    help="Delta (default 0.43; files window.csv/md, other values window_delta<D>.csv/md)")
    args = ap.parse_args(argv)
    global DELTA
    DELTA = args.excess_area
    os.makedirs(args.out, exist_ok=True)
    stem = "window" if DELTA == 0.43 else f"window_delta{DELTA:g}"
    if args.report_only:
        with open(os.path.join(args.out, stem + ".csv")) as fh:
            rows = list(csv.DictReader(fh))
        write_report(rows, args.out, float("nan"), stem)
        return rows
    t0 = time.time()
    rows = []
    for hyd in ("leading", "second"):
        m = Spectral(hyd)
        # the second order's spin (Jeffery's term) moves the edges up by 0.4-1.5 (docs/codegen.md)
        h, cache = hopf(m, 1.15, 1.60) if hyd == "leading" else hopf(m, 1.30, 3.50)
        x = cache[min(cache, key=lambda L: abs(L - h))][0]
        up = upper_edge(m, h + 0.02, 2.10 if hyd == "leading" else 4.0)
        rows.append(dict(model=m.name, hopf_Lambda=h, tumbling_Lambda=up, width=up - h,
                         psi_at_hopf=float(m.psi(x)), lam_hopf=contrast_of(h), lam_tumbling=contrast_of(up)))
        print(rows[-1], flush=True)
    for model in ("ltv", "kfm", "dbpvm"):
        h, up, dL = reduced_window(model)
        rows.append(dict(model=model.upper(), hopf_Lambda=h, tumbling_Lambda=up, width=up - h, psi_at_hopf=math.nan,
                         lam_hopf=contrast_of(h), lam_tumbling=contrast_of(up)))
        print(rows[-1], f"(tumbling edge to the grid, {dL:g})", flush=True)
    with open(os.path.join(args.out, stem + ".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    write_report(rows, args.out, time.time() - t0, stem)
    print(f"{time.time() - t0:.0f} s")
    return rows


if __name__ == "__main__":
    main()
