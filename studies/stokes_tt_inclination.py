"""Tank-treading inclination of the boundary-integral vesicle against the spectral model's leading and second orders.

A vesicle r proportional to 1 + a (cos 2 alpha Y_22 + sin 2 alpha Y_2,-2) (excess area Delta = A/r0^2 - 4 pi
exactly, r0 = 1; its section inclined at alpha, --start: the leading formula's angle by default, 0 for the Y_22
start of stokes.quasi_spherical) in simple shear u = gammadot y e_x (s = omega = gammadot/2; chi = eta r0^3
gammadot/kappa, the same number as the package's 2 eta r0^3 s/kappa), viscosity contrast lambda, relaxed by the
semi-implicit boundary-integral step (harmonicvesicle.stokes.relax_in_flow, kappa = eta = r0 = 1, the time in
t_kappa). The inclination is the observers' (harmonicvesicle.observe): the inertia ellipse of the equatorial
section z = 0, sampled every half t_kappa.

Stopping rule: the inclination changes by less than --settle per t_kappa at every sample of three consecutive
t_kappa, after t >= 5 (a turning point of the oscillating approach passes no such window), or t = --t-max
(column `settled` False). The settled value is the limit of a fit to the samples after the first third of the
run, c + exp(-k t) (a cos w t + b sin w t) or c + a exp(-k t), whichever fits better; its uncertainty is the
larger of |c - last sample| + the fit's standard error of c and the samples' spread over the last three t_kappa.

Symmetry: after every half t_kappa the surface is averaged over the shear's symmetry group (C2 about z and
z -> -z; --no-symmetrize to keep it free) and Delta restored. The spectral side has that symmetry (its flow-plane
symmetric even modes); the modes that break it grow from round-off in the boundary-integral run at large Delta
(Delta 0.64, p 8: the X coefficients of degrees p and p - 2, at 5 to 6 per t_kappa at dt 0.1 and 0.05 alike,
until GMRES fails at t 4-6).

A run that fails (GMRES, max |u . n| above 1 or Delta lost, a section that does not converge, a non-star shape:
min (X - c) . n/|X - c| <= 0, column `star`) is written as its failure, not as a number.

Beside it, at the same Delta, lambda and chi:
* the leading order's TT fixed point cos 2 psi = Lambda, Lambda = (23 lambda + 32) sqrt(Delta)/(8 sqrt(30 pi))
  (docs/physics.md);
* the noise-free spectral model (flow-plane symmetric modes, exact geometry) integrated to its steady state with
  leading and second-order hydrodynamics at q_max 2 and 4, its section's inclination by the same observer, and
  at second order the smallest eigenvalue of the relative mobility K(u) over its trajectory (not positive
  definite where <= 0; harmonicvesicle.model.mobility); its failures are written in the table. The spectral
  side is kept in studies/results/stokes_tt/spectral.json (--fresh-spectral recomputes it).

The errors are reported as angles and relative to pi/4 - psi (the deviation from the extensional axis, which
the expansion in sqrt(Delta) orders: pi/4 - psi ~ Lambda/2 at leading order); their slopes against Delta are
least-squares fits of log|error| on log Delta.

    python studies/stokes_tt_inclination.py [--delta 0.02 0.05 0.1 0.2] [--p 6] [--chi 1] [--lam 1] [--dt DT]

(the step dt defaults to min(0.1, Delta/2) t_kappa: at Delta 0.02, p 6 the step is unstable at dt 0.05 and
stable at 0.02; the steady shape depends on dt only through the discretisation's residual normal velocity)

writes studies/results/stokes_tt/NAME.md, NAME.csv and NAME_history.csv (the samples; --name, default
stokes_tt; each csv's first line is the command).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
import warnings

import numpy as np
from study_sweeps import write_commented_csv  # noqa: E402

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "stokes_tt")


def leading_formula(delta, lam):
    Lam = (23 * lam + 32) * math.sqrt(delta) / (8 * math.sqrt(30 * math.pi))
    return 0.5 * math.acos(Lam)


def start_surface(grid, delta, angle):
    """r proportional to 1 + a (cos 2 angle Y_22 + sin 2 angle Y_2,-2) (the Y_22 start of stokes.quasi_spherical turned
    by ``angle`` about z: its section's inclination is ``angle``), excess area ``delta`` to 1e-12, r0 = 1."""
    from scipy.optimize import brentq

    from harmonicvesicle.stokes import Surface
    from harmonicvesicle.stokes.tank_treading import excess_area

    def make(x):
        return Surface.from_modes(grid, [[2, 2], [2, -2]], [x * math.cos(2 * angle), x * math.sin(2 * angle)])

    s = make(brentq(lambda x: excess_area(make(x)) - delta, 1e-8, 1.4, xtol=1e-15))       # Delta 2.2 at x = 1.4
    return type(s)(grid, s.coeffs / (3.0 * s.volume / (4.0 * math.pi)) ** (1.0 / 3.0))


def symmetrize(surface):
    """The surface averaged over the shear's symmetry group {1, C2 about z, z -> -z, both}: X(theta, phi + pi) =
    (-x, -y, z) and X(pi - theta, phi) = (x, y, -z) (the grid's nodes are symmetric under both). The steady shape
    and the spectral side's flow-plane symmetric even modes have this symmetry; without it the modes that break
    it grow from round-off (module docstring)."""
    X = surface.X
    half = X.shape[1] // 2
    C2 = np.roll(X, -half, axis=1) * np.array([-1.0, -1.0, 1.0])
    Y = 0.5 * (X + C2)
    Y = 0.5 * (Y + Y[::-1] * np.array([1.0, 1.0, -1.0]))
    return type(surface).from_values(surface.grid, Y)


def star_margin(surface):
    """min over the nodes of (X - c) . n/|X - c|, c the area centroid: > 0 on a star shape about c."""
    R = surface.X - surface.integrate(surface.X) / surface.area
    return float(np.min(np.einsum("...i,...i->...", R, surface.normal) / np.linalg.norm(R, axis=-1)))


def _fit_limit(ts, ys):
    """The better (by residual) of the fits c + exp(-k t) (a cos w t + b sin w t) and c + a exp(-k t) to the
    samples: (c, its standard error, name), or None."""
    from scipy.optimize import curve_fit

    best = None
    y0, span = ys[-1], max(float(np.ptp(ys)), 1e-12)
    fits = [("oscillation", lambda x, c, a, b, k, w: c + np.exp(-k * (x - ts[0])) * (a * np.cos(w * x) + b * np.sin(w * x)),
             [y0, span, 0.0, 0.5, 1.0], -2),
            ("exponential", lambda x, c, a, k: c + a * np.exp(-k * (x - ts[0])), [y0, ys[0] - y0, 0.5], -1)]
    for name, f, p0, rate in fits:
        if ts.size <= len(p0):
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                par, cov = curve_fit(f, ts, ys, p0=p0, maxfev=20000)
        except (RuntimeError, ValueError):
            continue
        if not np.all(np.isfinite(cov)) or par[rate] <= 0:
            continue
        rss = float(np.sum((f(ts, *par) - ys) ** 2))
        if best is None or rss < best[0]:
            best = (rss, float(par[0]), float(np.sqrt(cov[0, 0])), name)
    return None if best is None else best[1:]


def settled_limit(t, theta, window):
    """The limit of a settling sequence theta(t) and its uncertainty. Estimates: the fit of _fit_limit to the
    samples after the first half and after the first third of the run, and the geometric extrapolation of the
    last three whole-t_kappa increments (where they shrink with one sign). The limit is the first of these
    that exists (else the last sample); the uncertainty is the largest distance of any estimate from it (plus
    the fit's standard error), at least its distance from the last sample and the samples' spread over the
    last ``window`` t_kappa. Returns (limit, uncertainty, what gave the limit)."""
    t, theta = np.asarray(t, float), np.asarray(theta, float)
    spread = float(np.ptp(theta[t >= t[-1] - window - 1e-9]))
    estimates = []
    for frac in (0.5, 1.0 / 3.0):
        sel = t >= t[-1] * frac
        if np.count_nonzero(sel) >= 6:
            fit = _fit_limit(t[sel], theta[sel])
            if fit is not None and abs(fit[0] - theta[-1]) < max(10 * spread, 1e-3):
                estimates.append((fit[0], fit[1], f"{fit[2]} after t {t[-1] * frac:.1f}"))
    whole = [np.interp(t[-1] - j, t, theta) for j in range(4)]
    d = np.diff(whole[::-1])
    if np.all(d * d[-1] > 0) and abs(d[-1]) < abs(d[-2]) < abs(d[-3]):
        r = d[-1] / d[-2]
        estimates.append((float(theta[-1] + d[-1] * r / (1 - r)), 0.0, "geometric"))
    if not estimates:
        return float(theta[-1]), spread, "none (the last samples' spread)"
    lim, se, name = estimates[0]
    err = max([abs(e - lim) + s_ for e, s_, _ in estimates] + [abs(lim - float(theta[-1])) + se, spread])
    return lim, err, name


def exact_tt(delta, p, chi, lam, dt, settle, t_max, angle, sym, sample=0.5, consecutive=3):
    """The boundary-integral vesicle in shear from ``start_surface`` at ``angle``, the section's inclination
    sampled every ``sample`` t_kappa, until it changes by less than ``settle`` per t_kappa at every sample of the
    last ``consecutive`` t_kappa (and t >= 5), or t_max, or a failure. Returns a dict (module docstring) and
    the history [(t, theta, max |u . n|, star margin, mean GMRES iterations)]."""
    from harmonicvesicle.observe.section import contour_observables
    from harmonicvesicle.stokes import SphereGrid
    from harmonicvesicle.stokes.tank_treading import equatorial_radius, excess_area, relax_in_flow, restore_excess_area

    surf = start_surface(SphereGrid(p), delta, angle)
    t0, t, steps, its = time.perf_counter(), 0.0, 0, []
    per = max(1, round(sample / dt))
    hist = [(0.0, float(contour_observables(equatorial_radius(surf), 2).theta), math.nan, star_margin(surf), math.nan)]
    failure, settled, res = "", False, math.inf
    try:
        while t < t_max - 1e-9:
            r = relax_in_flow(surf, chi / 2, chi / 2, dt, lam=lam, max_steps=per, tol=0.0)
            surf, t, steps, res = r.surface, t + r.time, steps + r.steps, r.residual
            if sym:
                surf = restore_excess_area(symmetrize(surf), delta)
            its += r.iterations
            star = star_margin(surf)
            theta = float(contour_observables(equatorial_radius(surf), 2).theta)
            hist.append((t, theta, res, star, float(np.mean(r.iterations))))
            if not (np.isfinite(theta) and res < 1.0 and abs(excess_area(surf) - delta) < 1e-8):
                failure = f"unstable at t {t:.1f}: max |u.n| {res:.1e}, Delta {excess_area(surf):.6g}"
                break
            if star <= 0.0:
                failure = f"not a star shape at t {t:.1f} (star margin {star:.2g})"
                break
            ts = np.array([h[0] for h in hist])
            th = np.array([h[1] for h in hist])
            first = int(np.argmax(ts >= t - consecutive - 1e-9))
            if t >= 5.0 and first > 0 and np.all(np.abs(np.diff(th[first:])) < settle * np.diff(ts[first:])):
                settled = True
                break
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as e:
        failure = f"{type(e).__name__} at t {t:.1f}: {e}"
    ts = [h[0] for h in hist[1:]]
    th = [h[1] for h in hist[1:]]
    ok = not failure and len(th) > 1
    lim, err, fit = settled_limit(ts, th, consecutive) if ok else (math.nan, math.nan, "")
    change = abs(th[-1] - th[-2]) / (ts[-1] - ts[-2]) if len(th) > 1 else math.nan
    out = dict(theta_exact=lim, theta_uncertainty=err, theta_last=th[-1] if ok else math.nan, limit_fit=fit,
               settled=settled, t_end=t, steps=steps, theta_change_per_time=change, residual_un=res,
               star_margin=min(h[3] for h in hist), gmres_its=float(np.mean(its)) if its else math.nan,
               wall_s=time.perf_counter() - t0, failure=failure)
    return out, hist


def spectral_tt(delta, chi, lam, hydrodynamics, q_max):
    """The spectral model's steady section inclination (noise free, exact geometry), its spread over the last
    tenth of the integration (zero at a fixed point), the smallest eigenvalue of the relative mobility K(u) over
    the trajectory (second order; 1 at leading order; K not positive definite where it is <= 0) and the
    failure ('' when none)."""
    from codegen.keys import TruncationKey
    from harmonicvesicle.kernels.cache import kernel_for
    from harmonicvesicle.model.mobility import smallest_relative_mobility
    from harmonicvesicle.model.spectral import onto_area, problem_from_kernel
    from harmonicvesicle.observe.section import section_observables
    from harmonicvesicle.solvers import FlowProtocol, integrate_deterministic

    try:
        k = kernel_for(TruncationKey(q_max, odd=False, symmetric_only=True, hydrodynamics=hydrodynamics))
        P = problem_from_kernel(k, viscosity_contrast=lam, thermal=0.0, excess_area=delta, energy="exact")
        u0 = np.zeros(P.n_modes)
        u0[[j for j, (l, m) in enumerate(P.modes) if (l, m) == (2, 2)][0]] = math.sqrt(delta / 2)
        t = np.linspace(0.0, 200.0 / chi, 401)
        r = integrate_deterministic(P, onto_area(P, u0), t, flow=FlowProtocol.constant(chi / 2, chi / 2),
                                    rtol=1e-10, atol=1e-13)
        U = np.asarray(r.u[0])
        if not np.all(np.isfinite(U[-1])):
            return math.nan, math.nan, math.nan, "the integration left finite states"
        th = section_observables(P.modes, U[-40:], 1.0, 2).theta
        kmin = float(np.nanmin(smallest_relative_mobility(P, U)))
        return float(th[-1]), float(np.ptp(th)), kmin, "" if kmin > 0 else f"K(u) not positive definite (min eig {kmin:.3g})"
    except Exception as e:                   # a failure of the expansion is a result: written in the table
        return math.nan, math.nan, math.nan, f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"


SPECTRAL_CACHE = os.path.join(OUT, "spectral.json")


def spectral_cached(delta, chi, lam, hydrodynamics, q_max, fresh=False):
    """spectral_tt through the file SPECTRAL_CACHE (the spectral side depends on Delta, chi, lambda, the order
    and q_max only; a run that does not finish is not stored)."""
    import json

    key = f"{delta:g} {chi:g} {lam:g} {hydrodynamics} {q_max}"
    cache = json.load(open(SPECTRAL_CACHE)) if os.path.exists(SPECTRAL_CACHE) else {}
    if fresh or key not in cache:
        cache[key] = list(spectral_tt(delta, chi, lam, hydrodynamics, q_max))
        with open(SPECTRAL_CACHE, "w") as fh:
            json.dump(cache, fh, indent=1, sort_keys=True)
    return tuple(cache[key])


SPECTRAL = [("leading", 2), ("leading", 4), ("second", 2), ("second", 4)]


def slope(d, e):
    d, e = np.asarray(d, float), np.abs(np.asarray(e, float))
    ok = np.isfinite(e) & (e > 0)
    return float(np.polyfit(np.log(d[ok]), np.log(e[ok]), 1)[0]) if np.count_nonzero(ok) > 1 else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--delta", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.2])
    ap.add_argument("--p", type=int, nargs="+", default=[6])
    ap.add_argument("--chi", type=float, default=1.0)
    ap.add_argument("--lam", type=float, default=1.0)
    ap.add_argument("--dt", type=float, default=None, help="the step in t_kappa (default min(0.1, Delta/2))")
    ap.add_argument("--settle", type=float, default=2e-6,
                    help="stop when theta changes less per t_kappa at every sample of three consecutive t_kappa")
    ap.add_argument("--t-max", type=float, default=40.0)
    ap.add_argument("--start", default="leading",
                    help="the start's inclination: 'leading' (the leading formula's angle) or an angle in rad")
    ap.add_argument("--fresh-spectral", action="store_true", help="recompute the spectral side (else read from "
                    "studies/results/stokes_tt/spectral.json where it is there)")
    ap.add_argument("--no-symmetrize", action="store_true", help="do not average over the shear's symmetry group")
    ap.add_argument("--name", default="stokes_tt", help="the result files' stem in studies/results/stokes_tt/")
    ap.add_argument("--refit", action="store_true", help="recompute the settled limits of NAME's rows from "
                    "NAME_history.csv by the present rule and rewrite NAME's files (no runs)")
    a = ap.parse_args(argv)
    os.makedirs(OUT, exist_ok=True)
    command = "python studies/stokes_tt_inclination.py " + " ".join(sys.argv[1:] if argv is None else argv)
    if a.refit:
        return refit(a, command)
    rows, history = [], []
    for d in a.delta:
        spec = {f"{h}_q{q}": spectral_cached(d, a.chi, a.lam, h, q, a.fresh_spectral) for h, q in SPECTRAL}
        lo = leading_formula(d, a.lam)
        dt = a.dt or min(0.1, d / 2)
        angle = lo if a.start == "leading" else float(a.start)
        for p in a.p:
            res, hist = exact_tt(d, p, a.chi, a.lam, dt, a.settle, a.t_max, angle, not a.no_symmetrize)
            row = dict(delta=d, p=p, chi=a.chi, lam=a.lam, dt=dt, start=angle, **res, theta_leading_formula=lo)
            for key, (v, spread, kmin, fail) in spec.items():
                row[f"theta_{key}"], row[f"spread_{key}"] = v, spread
                row[f"kmin_{key}"], row[f"failure_{key}"] = kmin, fail
            rows.append(row)
            history += [dict(delta=d, p=p, dt=dt, t=h[0], theta=h[1], residual_un=h[2], star_margin=h[3],
                             gmres_its=h[4]) for h in hist]
            print({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
            write(rows, history, a, command)


def _read(path):
    with open(path) as fh:
        first = fh.readline()[2:].strip()
        return first, list(csv.DictReader(fh))


def refit(a, command):
    """NAME's rows with theta_exact, theta_uncertainty and limit_fit recomputed from the histories."""
    first, rows = _read(os.path.join(OUT, a.name + ".csv"))
    _, hist = _read(os.path.join(OUT, a.name + "_history.csv"))
    out = []
    for r in rows:
        r = {k: (v if k in ("limit_fit", "failure") or k.startswith("failure_") else
                 (v == "True") if k == "settled" else float(v)) for k, v in r.items()}
        h = [(float(x["t"]), float(x["theta"])) for x in hist
             if float(x["delta"]) == r["delta"] and int(x["p"]) == int(r["p"]) and float(x["dt"]) == r["dt"]][1:]
        r["p"] = int(r["p"])
        if not r["failure"] and len(h) > 1:
            r["theta_exact"], r["theta_uncertainty"], r["limit_fit"] = settled_limit(*zip(*h), 3)
        out.append(r)
    history = [dict(x) for x in hist]
    write(out, history, a, f"{first}; limits refitted by {command}")


def write(rows, history, a, command):
    write_commented_csv(os.path.join(OUT, a.name + ".csv"), rows, command)
    write_commented_csv(os.path.join(OUT, a.name + "_history.csv"), history, command)
    refs = [("leading formula", "theta_leading_formula")] + [(f"{h} q_max {q}", f"theta_{h}_q{q}") for h, q in SPECTRAL]
    lines = ["# Tank-treading inclination: boundary integrals against the spectral model", "",
             f"Written by `{command}` (protocol in the script's docstring): simple shear, chi = {a.chi:g}, "
             f"lambda = {a.lam:g}, the step dt in t_kappa (the column). Angles in rad; theta exact is the settled "
             "limit (the fit named in `fit`) and `+-` its uncertainty; `rel` is the error over pi/4 - theta_exact. "
             "The histories are in the `_history.csv`.",
             "", "| Delta | p | dt | start | theta exact | +- | fit | settled | t end | change/t | max u.n | star | "
             + " | ".join(f"{n}: theta, error, rel" for n, _ in refs) + " | failures |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|" + "---|" * len(refs) + "---|"]
    for r in rows:
        dev = math.pi / 4 - r["theta_exact"]
        cells = [f"{r[k]:.6f}, {r[k] - r['theta_exact']:+.2e}, {(r[k] - r['theta_exact']) / dev:+.2e}" for _, k in refs]
        fails = "; ".join([r["failure"]] * bool(r["failure"]) +
                          [f"{h} q_max {q}: {r[f'failure_{h}_q{q}']}" for h, q in SPECTRAL if r[f"failure_{h}_q{q}"]])
        lines.append(f"| {r['delta']:g} | {r['p']} | {r['dt']:g} | {r['start']:.4f} | {r['theta_exact']:.6f} | "
                     f"{r['theta_uncertainty']:.1e} | {r['limit_fit']} | {r['settled']} | {r['t_end']:.1f} | "
                     f"{r['theta_change_per_time']:.1e} | {r['residual_un']:.1e} | {r['star_margin']:.3f} | "
                     + " | ".join(cells) + f" | {fails or '-'} |")
    lines += ["", "Smallest eigenvalue of the second order's relative mobility K(u) over the spectral trajectory "
              "(positive definite where > 0):", "", "| Delta | second q_max 2 | second q_max 4 |", "|---|---|---|"]
    for d in sorted({r["delta"] for r in rows}):
        r = next(r for r in rows if r["delta"] == d)
        lines.append(f"| {d:g} | {r['kmin_second_q2']:.3f} | {r['kmin_second_q4']:.3f} |")
    lines += ["", "Slopes of log|error| against log Delta (per p):", "", "| p | " + " | ".join(n for n, _ in refs) + " |",
              "|---|" + "---|" * len(refs)]
    for p in sorted({r["p"] for r in rows}):
        sel = [r for r in rows if r["p"] == p and np.isfinite(r["theta_exact"])]
        d = [r["delta"] for r in sel]
        lines.append(f"| {p} | " + " | ".join(
            f"{slope(d, [r[k] - r['theta_exact'] for r in sel]):.2f}" for _, k in refs) + " |")
    with open(os.path.join(OUT, a.name + ".md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
