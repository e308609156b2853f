"""The trembling window at chi = 10 with the second order's spin (Jeffery's term), against the reduced models.

Stage: a study on the kernels and the reduced equations (run on demand; ``--quick`` is a test).

Shear at chi = 10, Delta 0.2, 0.43 and 1.0 (the source's Table I setting), noise free, Lambda moved through the
viscosity contrast, Lambda = (23 lambda + 32) sqrt(Delta) / (8 sqrt(30 pi)). The models:

* the spectral model in the flow-plane symmetric subspace with the cubic energy and area, second-order
  hydrodynamics, at q_max 2 (3 modes) and l = 2, 4 (q_max 4, even modes, 8 modes), each with the spin and with
  the spin tables zeroed (the hydro tuple's entries 4-8: the model as it was before the spin);
* DBPVM, and DBPVM plus the reduction's spin column (``codegen.reduction.spin_column``):
  tau psi' += (S/2) sqrt(Delta) Lambda J(lambda) cos Theta cos 2psi, J = sqrt(15/(8 pi)) 23 lambda/(23 lambda + 32)
  (s/omega = 1 in shear), integrated on the unit sphere, where the column adds
  dn_x += -S a3 n_x n_y, dn_y += S a3 n_x^2 with a3 = sqrt(Delta) Lambda J.

Every model goes through the two rules of ``studies/second_order_window.py`` (and so of its window table):

* lower edge: the Hopf point of the psi < 0 fixed point from the linearisation (the fixed point continued in
  Lambda from a tank-treading Lambda, the eigenvalues of the drift's Jacobian; for the reduced models the 2 x 2
  Jacobian of the polar equations by central differences, step 1e-7);
* upper edge: the first tumbling Lambda, psi turning by more than pi over the last 60 tau of 300 tau from the
  same start (Theta = 0.3, psi = 0.3), bracketed by steps of 0.1 (spectral) or 0.02 (reduced) above the Hopf
  point and bisected to 2e-3 (spectral) or 1e-4 (reduced).

The reduced models are integrated by classical RK4 at the fixed step 0.02/S tau (halving it moves no edge by
more than the bisection tolerance: the quick mode checks DBPVM's window against the project's own sweep and
bifurcation values, 1.4520-1.607 at Delta 0.43).

Usage::

    python studies/spin_window.py --quick      # Delta 0.43: the Hopf points only (about 15 s)
    python studies/spin_window.py              # the full table (about 40 min on 2 shared cores)

Writes spin_window.csv and spin_window.md to --out (default studies/results/spin_window; --quick: its quick/).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time

import numpy as np
from numba import njit
from scipy.optimize import brentq, fsolve

HERE = os.path.dirname(os.path.abspath(__file__))

import second_order_window as sow  # noqa: E402
from study_sweeps import default_out_dir  # noqa: E402
from harmonicvesicle.config.parameters import Lambda1, Lambda2  # noqa: E402
from harmonicvesicle.reduced.models import dbpvm_polar, polar_to_sphere, sphere_rhs  # noqa: E402

CHI = sow.CHI
DELTAS = (0.2, 0.43, 1.0)
J_INF = math.sqrt(15 / (8 * math.pi))
THETA0, PSI0 = 0.3, 0.3           # the start of every trajectory (the spectral study's u0)
FIELDS = ("model", "excess_area", "hopf_Lambda", "lam_hopf", "tumbling_Lambda", "lam_tumbling", "width",
          "edge_tol", "seconds", "lower_edge")
# the source's Table I (as issue 23 and docs/physics.md quote it): windows read off finite integrations
TABLE_I = (("14-ODE model, Farutin et al.", "1.83-2.6"), ("14-ODE model, Vlahovska et al.", "2.0-2.2"))


def spin_factor(lam):
    """J(lambda) = sqrt(15/(8 pi)) 23 lambda/(23 lambda + 32), the spin column's finite-lambda factor."""
    return J_INF * 23 * lam / (23 * lam + 32)


# ------------------------------------------------------------ DBPVM with and without the spin column
@njit(cache=True)
def _rhs(n, p, a3, out):
    """dn/dt (time in tau) of DBPVM on the unit sphere (sphere_rhs, p = (S, Lambda, a1, a2)) plus the spin column."""
    sphere_rhs(n, p, out)
    out[0] -= p[0] * a3 * n[0] * n[1]
    out[1] += p[0] * a3 * n[0] * n[0]


@njit(cache=True)
def _rk4_psi(n0, S, Lam, a1, a2, a3, t_end, n_out, h_max):
    """(psi at n_out + 1 equally spaced times over [0, t_end] (tau), the final n): classical RK4, renormalised
    every step."""
    dt_out = t_end / n_out
    m = int(math.ceil(dt_out / h_max))
    h = dt_out / m
    n = n0.copy()
    k1, k2, k3, k4, y = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    psi = np.empty(n_out + 1)
    psi[0] = 0.5 * math.atan2(n[1], n[0])
    p = np.array([S, Lam, a1, a2])
    for i in range(n_out):
        for _ in range(m):
            _rhs(n, p, a3, k1)
            for j in range(3):
                y[j] = n[j] + 0.5 * h * k1[j]
            _rhs(y, p, a3, k2)
            for j in range(3):
                y[j] = n[j] + 0.5 * h * k2[j]
            _rhs(y, p, a3, k3)
            for j in range(3):
                y[j] = n[j] + h * k3[j]
            _rhs(y, p, a3, k4)
            nn = 0.0
            for j in range(3):
                n[j] += h * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]) / 6.0
                nn += n[j] * n[j]
            nn = math.sqrt(nn)
            for j in range(3):
                n[j] /= nn
        psi[i + 1] = 0.5 * math.atan2(n[1], n[0])
    return psi, n


class Reduced:
    """DBPVM at chi = 10 in shear, with (``spin=True``) or without the spin column."""

    def __init__(self, spin, delta, step=0.02):
        self.spin, self.delta, self.step = spin, delta, step
        self.name = "DBPVM + spin column" if spin else "DBPVM"

    def params(self, Lam):
        lam = sow.contrast_of(Lam, self.delta)
        e = math.sqrt(self.delta)
        a3 = e * Lam * spin_factor(lam) if self.spin else 0.0
        return sow.S_of(CHI, self.delta), Lam, e * Lambda1(lam), e * Lambda2(lam), a3

    def polar(self, x, Lam):
        S, L, a1, a2, a3 = self.params(Lam)
        T, p = x
        dT, dp = dbpvm_polar(T, p, S, L, a1, a2)
        return np.array([dT, dp + 0.5 * S * a3 * math.cos(T) * math.cos(2 * p)])

    def max_re(self, Lam, guess):
        """(largest real part of the fixed point's eigenvalues, the fixed point (Theta, psi), its residual)."""
        x = fsolve(lambda v: self.polar(v, Lam), guess, xtol=1e-13)
        h = 1e-7
        J = np.column_stack([(self.polar(x + h * e, Lam) - self.polar(x - h * e, Lam)) / (2 * h) for e in np.eye(2)])
        return float(np.max(np.linalg.eigvals(J).real)), x, float(np.max(np.abs(self.polar(x, Lam))))

    def hopf(self, lo, hi, n_grid):
        """(the lower edge on [lo, hi], its kind): the Hopf Lambda (continuation from lo on n_grid points, brentq
        to 1e-8), or where the continued fixed point ends at a fold (no Hopf before it: bisection to 1e-6 of
        the Lambda where the continuation from the last converged point stops converging), or (nan, "none")."""
        guess = self.attractor(lo)
        prev = None
        for L in np.linspace(lo, hi, n_grid):
            v, x, res = self.max_re(L, guess)
            if res > 1e-8:                      # the continued fixed point is lost: a fold (saddle-node)
                return self.fold(prev[2], L, prev[1]), "fold"
            if prev is not None and prev[0] < 0 < v:
                g0 = prev[1]
                return brentq(lambda LL: self.max_re(LL, g0)[0], prev[2], L, xtol=1e-8), "Hopf"
            prev, guess = (v, x, L), x
        return math.nan, "none"

    def fold(self, good, bad, x, tol=1e-6):
        """Bisection of the end of the fixed-point branch between a converged ``good`` (at x) and ``bad``."""
        while bad - good > tol:
            mid = 0.5 * (good + bad)
            v, y, res = self.max_re(mid, x)
            if res > 1e-8:
                bad = mid
            else:
                good, x = mid, y
        return 0.5 * (good + bad)

    def run(self, Lam, t_end_tau):
        """(psi on 3001 times, the final n) from the common start."""
        S = self.params(Lam)[0]
        return _rk4_psi(polar_to_sphere(THETA0, PSI0), *self.params(Lam), t_end_tau, 3000, self.step / S)

    def attractor(self, Lam):
        """(Theta, psi) after 400 tau from the common start: the first guess of the fixed point."""
        n = self.run(Lam, 400.0)[1]
        return np.array([math.asin(n[2]), 0.5 * math.atan2(n[1], n[0])])

    def tumbles(self, Lam, t_end_tau=300.0, window_tau=60.0):
        psi = self.run(Lam, t_end_tau)[0]
        return sow.winding(psi[int(round(3000 * (1 - window_tau / t_end_tau))):]) > math.pi


class SpectralTU(sow.Spectral):
    """The spectral model with the tumbling test of the window study (300 tau, the last 60)."""

    def tumbles(self, Lam):
        return sow.tumbles(self, Lam)


def tumbling_edge(model, start, step, tol, stop):
    """The first tumbling Lambda above start: steps of ``step`` until the model tumbles, then bisection to tol."""
    lo = start
    hi = lo + step
    while not model.tumbles(hi):
        lo, hi = hi, hi + step
        if hi > stop:
            return math.nan
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if model.tumbles(mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def reduced_guess_u(model, Theta, psi):
    """The spectral state of the reduced (Theta, psi) on the reduction's mapping, rho = sqrt(Delta)."""
    u = np.zeros(model.kernel.modes.shape[0])
    e = math.sqrt(model.delta / 2)
    u[:3] = e * np.array([math.cos(Theta) * math.sin(2 * psi), -math.sin(Theta), math.cos(Theta) * math.cos(2 * psi)])
    return u


SPECTRAL_LO = 1.30            # tank treading for every spectral model here (the fixed point the continuation follows)


def spectral_row(q_max, spin, delta, tol, hopf_only=False, reduced_guess=False):
    """One spectral model's window: Hopf on [1.30, 2.0] (no spin) or [1.30, 4.5] (spin) at steps of about 0.05
    (the fixed point's first guess from 400 tau at 1.30, or with ``reduced_guess`` from DBPVM's fixed point on
    the reduction's mapping: q_max 2 only), then the first tumbling unless ``hopf_only``."""
    t0 = time.time()
    m = SpectralTU("second", q_max=q_max, spin=spin, delta=delta)
    hi = 4.5 if spin else 2.0
    guess = None
    if reduced_guess:
        r = Reduced(spin, delta)
        guess = reduced_guess_u(m, *r.max_re(SPECTRAL_LO, r.attractor(SPECTRAL_LO))[1])
    try:
        h, kind = sow.hopf(m, SPECTRAL_LO, hi, int(round((hi - SPECTRAL_LO) / 0.05)) + 1, guess=guess)[0], "Hopf"
    except RuntimeError:        # no Hopf point on the range: the first tumbling from the range's start
        h, kind = math.nan, "none"
    up = math.nan if hopf_only else tumbling_edge(m, (h if math.isfinite(h) else SPECTRAL_LO) + 0.02, 0.1, tol, 6.0)
    return _row(m.name, delta, h, up, math.nan if hopf_only else tol, time.time() - t0, kind)


def reduced_row(spin, delta, tol=1e-4, quick=False):
    """DBPVM's window, with or without the spin column: Hopf on [1.2, 5.0] (grid 0.01; quick: 0.04 on [1.2, 3.0]
    and the tumbling edge to 5e-4), tumbling by steps of 0.02."""
    t0 = time.time()
    m = Reduced(spin, delta)
    if quick:
        tol = 5e-4
    h, kind = m.hopf(1.2, 3.0, 46) if quick else m.hopf(1.2, 5.0, 381)
    start = (h if math.isfinite(h) else 1.2) + 0.02
    up = tumbling_edge(m, start, 0.02, tol, 6.0)
    return _row(m.name, delta, h, up, tol, time.time() - t0, kind)


def _row(name, delta, h, up, tol, seconds, kind):
    lam = (lambda L: sow.contrast_of(L, delta) if math.isfinite(L) else math.nan)
    return dict(model=name, excess_area=delta, hopf_Lambda=h, lam_hopf=lam(h), tumbling_Lambda=up,
                lam_tumbling=lam(up), width=up - h, edge_tol=tol, seconds=round(seconds, 1), lower_edge=kind)


def tasks(quick, deltas):
    """(key, thunk) per row, in the order they run: the reduced models first (seconds), then the spectral ones."""
    out = []
    for d in deltas:
        out += [((f"DBPVM{' + spin column' if s else ''}", d), (lambda s=s, d=d: reduced_row(s, d, quick=quick)))
                for s in (False, True)]
    for q in ((2,) if quick else (2, 4)):           # with the spin: both edges (the quick mode: the Hopf point)
        out += [((sow.Spectral.label(q, "second", True), d),
                 (lambda q=q, d=d: spectral_row(q, True, d, TOL, quick, quick))) for d in deltas]
    for q in ((2,) if quick else (2, 4)):           # without: the Hopf point; the TU edge with --no-spin-edges
        out += [((sow.Spectral.label(q, "second", False), d),
                 (lambda q=q, d=d: spectral_row(q, False, d, TOL, quick or not NO_SPIN_EDGES, quick)))
                for d in deltas]
    return out


TOL = 2e-3
NO_SPIN_EDGES = False     # the q_max 2 model without the spin is studies/second_order_window.py's second order


def _cell(r):
    """'Hopf-TU (width)'; a fold as the lower edge marked 'fold'; '(Hopf only)' where no TU edge was run."""
    f = (lambda x: f"{float(x):.3f}")
    h, u = float(r["hopf_Lambda"]), float(r["tumbling_Lambda"])
    kind = r.get("lower_edge") or "Hopf"
    lo = f(h) + (" (fold)" if kind == "fold" else "") if math.isfinite(h) else "no Hopf"
    if not math.isfinite(u):
        return f"{lo} (Hopf only)" if math.isfinite(h) else "-"
    return f"{lo}-{f(u)} ({u - h:.3f})" if math.isfinite(h) else f"no Hopf; TU from {f(u)}"


def window_study_rows():
    """LTV, KFM, DBPVM and the spectral q_max 2 rows of studies/second_order_window.py's result files (its second
    order computed before the spin existed: labelled so)."""
    base = os.path.join(HERE, "results", "second_order_window")
    rows = {}
    for d, stem in ((0.2, "window_delta0.2"), (0.43, "window"), (1.0, "window_delta1")):
        path = os.path.join(base, stem + ".csv")
        if os.path.exists(path):
            with open(path) as fh:
                for r in csv.DictReader(fh):
                    name = r["model"] + (", before the spin" if "second order" in r["model"] else "")
                    rows.setdefault(name, {})[d] = r
    return rows


def write_report(rows, out, argv_text, elapsed, deltas):
    """spin_window.md: one line per model, one column per Delta (Hopf - first tumbling (width))."""
    by = {}
    for r in rows:
        by.setdefault(r["model"], {})[float(r["excess_area"])] = r
    head = "| model | " + " | ".join(f"Delta {d:g}" for d in deltas) + " |"
    lines = ["# Trembling window at chi = 10 with the spin (shear, noise free)", "",
             f"Generated by `python studies/spin_window.py{argv_text}` ({elapsed:.0f} s on {os.cpu_count()} shared "
             "cores). Each cell: Hopf Lambda - first tumbling Lambda (width). Lower edge: the Hopf point of the "
             "psi < 0 fixed point from the linearisation; upper edge: psi turns by more than pi over the last 60 "
             "tau of 300 tau (bisection to 2e-3 for the spectral models, 1e-4 for the reduced ones). Spectral: "
             "flow-plane symmetric subspace, cubic energy and area, second-order hydrodynamics; 'no spin': the "
             "spin tables zeroed.", "", head, "|---|" + "---|" * len(deltas)]
    for name, per in by.items():
        lines.append(f"| {name} | " + " | ".join(_cell(per[d]) if d in per else "not run" for d in deltas) + " |")
    lines += ["", "For comparison, by the same rules (`studies/second_order_window.py`, its result files):", "",
              head, "|---|" + "---|" * len(deltas)]
    for name, per in window_study_rows().items():
        lines.append(f"| {name} | " + " | ".join(_cell(per[d]) if d in per else "-" for d in deltas) + " |")
    lines += ["", "The source's Table I (windows read off finite integrations, as quoted in docs/physics.md):", ""]
    lines += [f"* {name}: {w}" for name, w in TABLE_I]
    with open(os.path.join(out, "spin_window.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


def _write_csv(rows, out):
    with open(os.path.join(out, "spin_window.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)


def run(quick, out, deltas=None, resume=False, log=print, argv_text=""):
    """Run the rows (skipping those already in out's csv with ``resume``); returns {(model, Delta): row}."""
    deltas = tuple(deltas or ((0.43,) if quick else DELTAS))
    os.makedirs(out, exist_ok=True)
    rows = []
    path = os.path.join(out, "spin_window.csv")
    if resume and os.path.exists(path):
        with open(path) as fh:
            rows = [dict(r) for r in csv.DictReader(fh)]
    done = {(r["model"], float(r["excess_area"])) for r in rows}
    for key, thunk in tasks(quick, deltas):
        if key in done:
            continue
        rows.append(thunk())
        log(str(rows[-1]))
        _write_csv(rows, out)
        write_report(rows, out, argv_text, sum(float(r["seconds"]) for r in rows), deltas)
    return {(r["model"], float(r["excess_area"])): r for r in rows}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="Delta 0.43, the Hopf points only (spectral)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--deltas", type=float, nargs="*", default=None)
    ap.add_argument("--resume", action="store_true", help="keep the rows already in the csv")
    ap.add_argument("--no-spin-edges", action="store_true", help="also the TU edges of the models without the spin")
    args = ap.parse_args(argv)
    global NO_SPIN_EDGES
    NO_SPIN_EDGES = args.no_spin_edges
    out = default_out_dir(args.out, os.path.join(HERE, "results", "spin_window"), args.quick)
    run(args.quick, out, args.deltas, args.resume, argv_text=" --quick" if args.quick else "")


if __name__ == "__main__":
    main()
