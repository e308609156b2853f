"""Does exp_euler sample the fixed-area law? Per-degree bias of sum_m <u_lm^2> against an exact reference.

Stage: a study on top of the integrator (run on demand, not a test).

At zero flow the noisy model must sample p(u) ~ delta(A(u) - A0) exp(-F(u)/kT) of the model it
integrates (cubic energy and cubic area, odd modes; physics.md section 3). For q_max = 6,
excess area Delta = 0.64, kappa = 25 kT (thermal = kT/kappa = 0.04), lambda = 1, this script

* computes the reference sum_m <u_lm^2> per degree l = 2..q_max by the dynamics-free Markov chain of
  ``studies/fixed_area_reference.py`` (rays from the sphere, the area polynomial's first root, the exact
  delta-function Jacobian t^{n-1}/|dA/dt|, random-walk Metropolis on the sphere; standard errors from
  independent chains), preconditioned by a pilot run;
* runs ``simulate_ensemble`` at the steps h_max, h_max/2, h_max/4, h_max/8 (h_max = max_stable_step at
  zero flow) for ``ito_tension="full"`` (the fixed scheme) and ``"quadratic"`` (the scheme before the
  fix), all eight on common Brownian paths (one normal per step h_max/8 and mode; a coarser step uses
  the normalised sums of its fine normals), from the same initial states, discarding a burn-in, and takes
  per-realisation time averages;
* reports the relative bias per degree with its standard error (simulation and reference combined;
  the reference's error is common to all rows), the paired differences between consecutive steps (their
  ratio is 2 for weak order 1), the Richardson extrapolation 2 m(h_max/8) - m(h_max/4) and the
  zero-step intercept of a per-realisation straight-line fit in h.

Usage::

    python studies/fixed_area_law.py --quick     # a few minutes on 2 cores, coarse errors
    nice python studies/fixed_area_law.py        # the committed results (~15 min CPU on 2 cores)

Writes ``fixed_area_law.md`` and ``fixed_area_law.csv`` to ``--out`` (default studies/results).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from codegen.emit import emit  # noqa: E402
from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.kernels.loader import load_kernel  # noqa: E402
from harmonicvesicle.solvers import max_stable_step  # noqa: E402
from harmonicvesicle.model.spectral import problem_from_kernel  # noqa: E402

import fixed_area_reference as fal  # noqa: E402

EXCESS_AREA = 0.64
VISCOSITY_CONTRAST = 1.0
THERMAL = 1.0 / 25.0
SETTINGS = ("full", "quadratic")
LEVELS = (1, 2, 4, 8)          # h = h_max / level

FULL = dict(n_real=16, t_burn=20.0, t_run=1000.0, pilot_steps=20_000, chains=64, chain_steps=300_000)
QUICK = dict(n_real=8, t_burn=20.0, t_run=150.0, pilot_steps=10_000, chains=32, chain_steps=40_000)


def problem(q_max, energy_order, kernels):
    cache = kernels or os.environ.get("HARMONICVESICLE_CACHE")
    kernel = load_kernel(emit(TruncationKey(q_max, energy_order=energy_order), cache))
    return problem_from_kernel(kernel, viscosity_contrast=VISCOSITY_CONTRAST, thermal=THERMAL,
                               excess_area=EXCESS_AREA)


def analyse(degs, means, ref, h_max):
    """Rows of the table: per (setting, level) the relative bias and its standard errors, plus the
    extrapolations; and the paired step differences."""
    rows, diffs = [], []
    n_real = next(iter(means.values())).shape[0]
    rel_ref_se = ref.se / ref.mean
    for s in SETTINGS:
        for lev in LEVELS:
            x = means[(s, 8 // lev)]                     # multiples of the fine step h_max/8
            m = x.mean(0)
            se = x.std(0, ddof=1) / math.sqrt(n_real)
            rows.append(dict(setting=s, label=f"h_max/{lev}" if lev > 1 else "h_max", h=h_max / lev,
                             h_over_hmax=1.0 / lev, value=m, se_sim=se, bias=m / ref.mean - 1.0,
                             se_sim_rel=se / ref.mean, se_rel=np.hypot(se / ref.mean, rel_ref_se * m / ref.mean)))
        # Richardson (weak order 1) from h_max/8 and h_max/4, per realisation
        r = 2.0 * means[(s, 1)] - means[(s, 2)]
        m, se = r.mean(0), r.std(0, ddof=1) / math.sqrt(n_real)
        rows.append(dict(setting=s, label="Richardson 2 m(h/8) - m(h/4)", h=0.0, h_over_hmax=0.0, value=m,
                         se_sim=se, bias=m / ref.mean - 1.0, se_sim_rel=se / ref.mean,
                         se_rel=np.hypot(se / ref.mean, rel_ref_se)))
        # straight line in h through the four steps, per realisation; its intercept
        hs = np.array([1.0 / lev for lev in LEVELS])
        X = np.stack([np.ones_like(hs), hs], 1)
        Y = np.stack([means[(s, 8 // lev)] for lev in LEVELS], 1)          # (n_real, 4, nd)
        coef = np.einsum("pk,rkd->rpd", np.linalg.pinv(X), Y)
        c0 = coef[:, 0]
        m, se = c0.mean(0), c0.std(0, ddof=1) / math.sqrt(n_real)
        rows.append(dict(setting=s, label="intercept of a line in h (4 steps)", h=0.0, h_over_hmax=0.0, value=m,
                         se_sim=se, bias=m / ref.mean - 1.0, se_sim_rel=se / ref.mean,
                         se_rel=np.hypot(se / ref.mean, rel_ref_se)))
        # paired differences between consecutive steps, relative to the reference
        for a, b in zip(LEVELS[:-1], LEVELS[1:]):
            d = (means[(s, 8 // a)] - means[(s, 8 // b)]) / ref.mean
            diffs.append(dict(setting=s, pair=f"m(h_max/{a}) - m(h_max/{b})".replace("h_max/1)", "h_max)"),
                              value=d.mean(0), se=d.std(0, ddof=1) / math.sqrt(n_real)))
    return rows, diffs


def pct(x, se=None, digits=2):
    if se is None:
        return f"{100 * x:+.{digits}f}"
    return f"{100 * x:+.{digits}f} ± {100 * se:.{digits}f}"


def write_results(out, args, cfg, P, degs, ref, pilot, h_max, rows, diffs, info, timing):
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "fixed_area_law.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["setting", "step", "h", "h_over_hmax", "degree", "value", "se_sim", "reference", "reference_se",
                    "bias_rel", "bias_se_rel"])
        for r in rows:
            for k, L in enumerate(degs):
                w.writerow([r["setting"], r["label"], f"{r['h']:.6g}", f"{r['h_over_hmax']:.6g}", int(L),
                            f"{r['value'][k]:.8g}", f"{r['se_sim'][k]:.3g}", f"{ref.mean[k]:.8g}", f"{ref.se[k]:.3g}",
                            f"{r['bias'][k]:.5g}", f"{r['se_rel'][k]:.3g}"])
    head = " | ".join(f"l = {int(L)}" for L in degs)
    lines = [
        "# exp_euler against the exact fixed-area law",
        "",
        f"Generated by `python studies/fixed_area_law.py{' --quick' if args.quick else ''}` "
        f"(seed {args.seed}); {timing}.",
        "",
        f"Model: q_max = {args.q_max}, energy order {args.energy_order} (cubic energy and cubic area, odd modes, "
        f"{P.n_modes} modes), excess area {EXCESS_AREA}, kT/kappa = {THERMAL:g}, lambda = {VISCOSITY_CONTRAST:g}, "
        "zero flow. Statistic: sum_m <u_lm^2> per degree.",
        "",
        "## Reference (dynamics-free Markov chain, studies/fixed_area_reference.py)",
        "",
        f"{ref.n_chains} independent chains x {ref.n_steps} steps after a burn-in, random-walk Metropolis on the "
        f"sphere of rays, preconditioner from a pilot run ({pilot.n_chains} x {pilot.n_steps}); acceptance "
        f"{ref.acceptance:.3f}; largest number of positive area roots met on a ray {ref.max_roots} (smallest "
        f"second/first root ratio {ref.root_ratio_min:.1f}: the second sheet is far away). Standard errors: the "
        "spread of the independent chain means; tau = integrated autocorrelation time (batch means), in steps; "
        "drift z: the difference of the production's two halves over its standard error (stationarity).",
        "",
        "| l | sum_m <u_lm^2> | se (rel.) | tau (steps) | drift z (2nd - 1st half) |",
        "|---|---|---|---|---|",
    ]
    for k, L in enumerate(degs):
        lines.append(f"| {int(L)} | {ref.mean[k]:.6e} | {100 * ref.se[k] / ref.mean[k]:.3f} % | {ref.tau[k]:.0f} | "
                     f"{ref.drift_z[k]:+.2f} |")
    lines += [
        "",
        "## Integrator",
        "",
        f"`simulate_ensemble`, {cfg['n_real']} realisations per setting, {cfg['t_burn']:g} t_kappa burn-in discarded, "
        f"then {cfg['t_run']:g} t_kappa of time averages (records every ~0.05 t_kappa); h_max = max_stable_step at "
        f"zero flow = {h_max:.5g} t_kappa. All runs on common Brownian paths (fine step h_max/8) and the same "
        "initial states.",
        "",
        "### Relative bias m/m_ref - 1 in per cent (± one standard error: simulation and reference combined)",
        "",
        f"| ito_tension | step | {head} |",
        "|---|---|" + "---|" * len(degs),
    ]
    for r in rows:
        cells = " | ".join(pct(r["bias"][k], r["se_rel"][k]) for k in range(len(degs)))
        lines.append(f"| {r['setting']} | {r['label']} | {cells} |")
    lines += [
        "",
        "The reference's own standard error (table above) is common to every row: differences between rows are "
        "known better than the ± suggests, see the paired differences below.",
        "",
        "### Paired differences between consecutive steps (per cent of the reference, ± se; CRN)",
        "",
        "For weak order 1 each difference is half the one above it (ratio 2).",
        "",
        f"| ito_tension | difference | {head} |",
        "|---|---|" + "---|" * len(degs),
    ]
    for d in diffs:
        cells = " | ".join(pct(d["value"][k], d["se"][k]) for k in range(len(degs)))
        lines.append(f"| {d['setting']} | {d['pair']} | {cells} |")
    # ratios of consecutive differences
    lines += ["", "Ratios of consecutive differences (2 for weak order 1; only meaningful where the differences "
              "are resolved, |d| > 3 se):", "", f"| ito_tension | ratio | {head} |", "|---|---|" + "---|" * len(degs)]
    for s in SETTINGS:
        ds = [d for d in diffs if d["setting"] == s]
        for a, b in zip(ds[:-1], ds[1:]):
            cells = []
            for k in range(len(degs)):
                ok = abs(a["value"][k]) > 3 * a["se"][k] and abs(b["value"][k]) > 3 * b["se"][k]
                cells.append(f"{a['value'][k] / b['value'][k]:.2f}" if ok else "n.r.")
            lines.append(f"| {s} | [{a['pair']}] / [{b['pair']}] | " + " | ".join(cells) + " |")
    lines += ["", f"Records averaged per realisation: {next(iter(info['records'].values()))} (finest step).", ""]
    with open(os.path.join(out, "fixed_area_law.md"), "w") as fh:
        fh.write("\n".join(lines))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs (a few minutes on 2 cores)")
    ap.add_argument("--q-max", type=int, default=6)
    ap.add_argument("--energy-order", type=int, default=3)
    ap.add_argument("--realizations", type=int, default=None)
    ap.add_argument("--t-run", type=float, default=None, help="t_kappa of time averages per realisation")
    ap.add_argument("--chain-steps", type=int, default=None)
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    ap.add_argument("--kernels", default=None, help="kernel cache directory (default: codegen's)")
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args(argv)
    cfg = dict(QUICK if args.quick else FULL)
    if args.realizations:
        cfg["n_real"] = args.realizations
    if args.t_run:
        cfg["t_run"] = args.t_run
    if args.chain_steps:
        cfg["chain_steps"] = args.chain_steps
    t0, c0 = time.perf_counter(), time.process_time()

    def log(msg):
        print(f"[{time.perf_counter() - t0:7.1f}s] {msg}", flush=True)

    P = problem(args.q_max, args.energy_order, args.kernels)
    h_max = max_stable_step(P)
    log(f"q_max {args.q_max}, {P.n_modes} modes, h_max = {h_max:.5g}")
    pilot = fal.ray_mcmc(P, n_chains=32, n_steps=cfg["pilot_steps"], n_burn=20_000, seed=args.seed + 1)
    ref = fal.ray_mcmc(P, n_chains=cfg["chains"], n_steps=cfg["chain_steps"], n_burn=40_000, seed=args.seed + 2,
                       scales=fal.pilot_scales(P, pilot))
    log("reference: " + ", ".join(f"l={int(L)} {m:.5e} ± {100 * s / m:.3f}%" for L, m, s in
                                  zip(ref.degrees, ref.mean, ref.se)) + f"; acceptance {ref.acceptance:.3f}")
    degs, means, info = fal.paired_ensemble_means(P, h_fine=h_max / 8, multiples=(1, 2, 4, 8), settings=SETTINGS,
                                                  n_real=cfg["n_real"], t_burn=cfg["t_burn"], t_run=cfg["t_run"],
                                                  seed=args.seed + 3)
    log("simulations done")
    rows, diffs = analyse(degs, means, ref, h_max)
    timing = (f"{time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU "
              f"on {os.cpu_count()} cores")
    text = write_results(args.out, args, cfg, P, degs, ref, pilot, h_max, rows, diffs, info, timing)
    print(text)


if __name__ == "__main__":
    main()
