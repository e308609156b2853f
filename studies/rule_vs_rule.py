"""Rule against rule: the experiments' regime rule applied alike to the reduced models and the spectral model.

Stage: a study on top of the reduced models, the run and the observers (run on demand, not a test).

Why: the README's finding "the spectral model trembles over a much wider band than LTV" compared the
experiments' rule on the spectral model's inclination theta(t) with LTV's *dynamical* classes (fixed
point with psi > 0, fixed point with psi < 0, trembling and tumbling cycles). The rule
(:func:`harmonicvesicle.observe.section.regime_from_inclination`: rms > pi/5 TU, else mean > rms TT, else TR,
rms the standard deviation about the mean) has no class for a steady state with negative inclination:
it calls it TR. This study applies the one rule to every model and states, next to it, the dynamical
class, at Delta = 0.64, lambda = 1 (Lambda1 = 0.2143, Lambda2 = -0.0463 from docs/physics.md section 1).

What is computed
----------------
* Reduced models LTV, KFM, DBPVM (:func:`harmonicvesicle.reduced.solve`, noise free, from the standard
  initial state of :class:`~harmonicvesicle.reduced.ClassifyOptions`, Theta = 0.1, psi = pi/4) at S = 10
  and 30 on a Lambda grid 0.8..2.6 (step 0.02; 0.1 in --quick). psi(t) is sampled at the interval a run
  uses by default (``scene.default_sample_interval``: min(1/s, 2 pi/omega)/20, here in units of tau,
  s tau = S Lambda/(2 omega/s), omega tau = S Lambda/2) and the rule is applied to it over two windows:
  "run" -- the window of the spectral scans (4 tau discarded, 20 tau of statistics, as the regime scan of
  studies/accuracy_cost.py and the noise-free spectral runs below), and "late" -- 200 tau discarded,
  40 tau of statistics (the attractor). Every change of the late-window rule along the grid is bisected
  to ``tol`` in Lambda. The dynamical class is that of :func:`harmonicvesicle.reduced.classify` (fixed
  point with psi > 0: TT, with psi < 0: TT_negative_psi, cycles TR / TU), its changes bisected too; the
  exact TT boundary (1 + sqrt(Delta) Lambda2/2) 2/sqrt(3) and the Hopf points of
  :func:`harmonicvesicle.reduced.bifurcation.fixed_point_bifurcations` are listed for reference.
* The spectral model noise free (scene ``model.noise = false``, ``model.energy = "exact"``, q_max 8 and 4
  at S = 30, q_max 4 at S = 10 too; --quick: q_max 4, S = 30, Lambda = 1.3 only) through
  :func:`harmonicvesicle.runtime.run.run_scene`, i.e. exactly what a run does: its stepper, its default sample
  interval, its analysis (the rule after ``run.analysis_skip_fraction`` = 4/24 of a 24 tau segment). Its
  dynamical class is read off theta(t): steady (a fixed point) if the standard deviation over the last
  4 tau is below 1e-3 rad or below half that of the 4 tau before (a decaying oscillation: a focus),
  with the sign of the mean (TT or "TT_negative_psi", the spectral model's steady negative inclination);
  otherwise a cycle, TU if the axis turns at least once (by pi) in the last 8 tau, else TR.
* The spectral model with noise: the stored regime scan of studies/accuracy_cost.py
  (``studies/results/accuracy_cost_scan.csv``: q_max 4, 4 realisations, 4 + 20 tau, kappa = 25 kT; its
  energy is the expanded cubic one, ``problem_from_kernel``'s default when it ran) is reused, not
  recomputed. In the full mode a modest recomputation with what a run does now (``run_scene``, noise,
  q_max 4, 2 realisations, ``model.energy = "auto"``, i.e. exact geometry at Delta = 0.64) adds the Lambda
  values near the stored scan's edges, with the turns of the axis (a rule-TR stretch whose axis winds
  many turns is tumbling flips, not trembling).

Usage::

    python studies/rule_vs_rule.py --quick     # coarse grid, one noise-free spectral run: about a minute
    nice -n 19 python studies/rule_vs_rule.py  # the committed results (about 30 min on a shared 2-core machine)

Writes ``rule_vs_rule.md``, ``rule_vs_rule.csv`` and ``rule_vs_rule.png`` to ``--out`` (default
studies/results/rule_vs_rule).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import shutil
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from harmonicvesicle.analysis.periods import winding_period  # noqa: E402
from harmonicvesicle.observe.section import regime_from_inclination  # noqa: E402
from harmonicvesicle.config.parameters import Lambda1, Lambda2, lambda_prefactor  # noqa: E402
from harmonicvesicle.reduced import ClassifyOptions, classify, model_parameters, solve  # noqa: E402
from harmonicvesicle.reduced.bifurcation import HOPF, fixed_point_bifurcations  # noqa: E402
from harmonicvesicle.reduced.models import polar_to_sphere  # noqa: E402
from harmonicvesicle.observe.regimes import REGIME_NAMES, TR, TT, TT_NEGATIVE_PSI, TU, UNDETERMINED  # noqa: E402

EXCESS_AREA = 0.64
VISCOSITY_CONTRAST = 1.0
L1 = Lambda1(VISCOSITY_CONTRAST)
L2 = Lambda2(VISCOSITY_CONTRAST)
PRE = lambda_prefactor(VISCOSITY_CONTRAST) * math.sqrt(EXCESS_AREA)   # Lambda = PRE omega/s
S_VALUES = (10.0, 30.0)
MODELS = ("ltv", "kfm", "dbpvm")
MODEL_LABEL = {"ltv": "LTV", "kfm": "KFM", "dbpvm": "DBPVM"}
# windows in tau: (discarded, statistics)
RUN_WINDOW = (4.0, 20.0)       # the spectral scans' (studies/accuracy_cost.py regime scan, the runs below)
LATE_WINDOW = (200.0, 40.0)    # the attractor
SAMPLES_PER_FLOW_TIME = 20     # as scene.default_sample_interval
SPECTRAL_GRID = (0.8, 1.0, 1.05, 1.1, 1.13, 1.3, 1.42, 1.5, 1.6, 1.7, 1.8, 2.0, 2.27, 2.6)
NOISY_GRID = (0.85, 1.0, 1.07, 1.133, 1.70, 1.8, 1.9, 2.0, 2.1, 2.266)
STORED_SCAN = os.path.join(HERE, "results", "accuracy_cost_scan.csv")
STEADY_RMS = 1e-3              # rad: below this over the last 4 tau a noise-free spectral run is steady


def name(code) -> str:
    return REGIME_NAMES.get(int(code), "undetermined")


# ------------------------------------------------------------------ reduced models
def sample_dt_tau(S: float, Lam: float) -> float:
    """The run's default sample interval min(1/s, 2 pi/omega)/20, in units of tau = S Lambda/(2 omega)."""
    s_tau = S * PRE / 2.0
    w_tau = S * Lam / 2.0
    return min(1.0 / s_tau, 2.0 * math.pi / w_tau) / SAMPLES_PER_FLOW_TIME


def reduced_params(model: str, S: float, Lam: float) -> np.ndarray:
    return model_parameters(model, S, Lam, EXCESS_AREA, L1, L2)


_RULE_CACHE: dict = {}


def reduced_rule(model: str, S: float, Lam: float, window=LATE_WINDOW):
    """(rule code, mean psi, std psi) of psi(t) sampled like a run over the window (discarded, statistics)."""
    key = (model, float(S), float(Lam), tuple(window))
    if key not in _RULE_CACHE:
        _RULE_CACHE[key] = _reduced_rule(model, S, Lam, window)
    return _RULE_CACHE[key]


def _reduced_rule(model, S, Lam, window):
    skip, stat = window
    dt = sample_dt_tau(S, Lam)
    n = int(math.ceil((skip + stat) / dt))
    t = dt * np.arange(n + 1)
    o = ClassifyOptions()
    r = solve(reduced_params(model, S, Lam), polar_to_sphere(o.Theta0, o.psi0), t)
    if not r.success:
        return UNDETERMINED, math.nan, math.nan
    psi = r.psi[t > skip + 1e-12]
    return int(regime_from_inclination(psi)), float(psi.mean()), float(psi.std())


LONG_SEARCH = ClassifyOptions(t_max_factor=20000.0, max_steps=30_000_000)


def reduced_dynamical(model: str, S: float, Lam: float) -> int:
    """classify's dynamical class; where its default search ends undecided (slow spirals next to the Hopf
    line), once more with a 40 times longer time limit."""
    p = reduced_params(model, S, Lam)
    c = classify(p).regime
    return classify(p, LONG_SEARCH).regime if c == UNDETERMINED else c


def labels_and_edges(fn, grid, tol):
    """Labels of fn on the grid and every change located by bisection: [(Lambda, left, right)]."""
    labels = [fn(x) for x in grid]
    edges = []
    for i in range(len(grid) - 1):
        la, lb = labels[i], labels[i + 1]
        if la == lb:
            continue
        a, b = float(grid[i]), float(grid[i + 1])
        while b - a > tol:
            m = 0.5 * (a + b)
            lm = fn(m)
            if lm == la:
                a = m
            elif lm == lb:
                b = m
            else:                    # a third label in between: keep the left change, search no further
                b = m
                lb = lm
        edges.append((0.5 * (a + b), la, lb))
    return labels, edges


def ranges_from_edges(grid, labels, edges):
    """{label: [(from, to), ...]} with the bisected edges as the interval ends."""
    out: dict = {}
    start, cur = float(grid[0]), labels[0]
    for x, la, lb in edges:
        out.setdefault(la, []).append((start, x))
        start, cur = x, lb
    out.setdefault(cur, []).append((start, float(grid[-1])))
    # merge touching intervals of one label (a third label found inside a bracket)
    for k, iv in out.items():
        iv.sort()
        merged = [list(iv[0])]
        for a, b in iv[1:]:
            if abs(a - merged[-1][1]) < 1e-12:
                merged[-1][1] = b
            else:
                merged.append([a, b])
        out[k] = [tuple(m) for m in merged]
    return out


def hopf_points(model: str, S: float):
    p = reduced_params(model, S, 1.0)
    rows = fixed_point_bifurcations(S, p[2], p[3], 4001)
    return sorted({round(float(r[0]), 6) for r in rows if int(r[1]) == HOPF and 0.8 <= r[0] <= 2.6})


def reduced_study(grid, tol, log):
    rows, ranges = [], {}
    for model in MODELS:
        for S in S_VALUES:
            t0 = time.perf_counter()
            lab_late, e_late = labels_and_edges(lambda L: reduced_rule(model, S, L)[0], grid, tol)
            lab_dyn, e_dyn = labels_and_edges(lambda L: reduced_dynamical(model, S, L), grid, tol)
            for L, a, b in zip(grid, lab_late, lab_dyn):
                reg_run, m_run, s_run = reduced_rule(model, S, L, RUN_WINDOW)
                _, m_late, s_late = reduced_rule(model, S, L, LATE_WINDOW)
                rows.append(dict(source="reduced", model=MODEL_LABEL[model], S=S, q_max="", energy="", noise=0,
                                 Lambda=float(L), rule=name(a), rule_run_window=name(reg_run),
                                 theta_mean=m_late, theta_rms=s_late, theta_mean_run=m_run, theta_rms_run=s_run,
                                 dynamical=name(b), axis_turns="", n_real=1, note=""))
            tt_edge = (1.0 + math.sqrt(EXCESS_AREA) * (L2 if model == "dbpvm" else 0.0) / 2.0) * 2.0 / math.sqrt(3.0)
            ranges[MODEL_LABEL[model], S] = dict(
                rule=ranges_from_edges(grid, lab_late, e_late), dyn=ranges_from_edges(grid, lab_dyn, e_dyn),
                rule_edges=e_late, dyn_edges=e_dyn, tt_edge=tt_edge, hopf=hopf_points(model, S),
                run_labels=[r["rule_run_window"] for r in rows[-len(grid):]],
                late_labels=[name(x) for x in lab_late])
            agree = all(r["rule_run_window"] == r["rule"] for r in rows[-len(grid):])
            ranges[MODEL_LABEL[model], S]["run_agrees"] = agree
            log(f"{MODEL_LABEL[model]} S={S:g}: rule edges {[(round(x, 4), name(a), name(b)) for x, a, b in e_late]}; "
                f"dynamical {[(round(x, 4), name(a), name(b)) for x, a, b in e_dyn]}; run window agrees: {agree} "
                f"({time.perf_counter() - t0:.1f} s)")
    return rows, ranges


# ------------------------------------------------------------------ spectral model through run_scene
def spectral_scene(S, Lam, q_max, noise, energy, ensemble, seed, path, tau_total=24.0, skip_tau=4.0):
    """A one-segment scene at (S, Lambda): tau_total tau long, the first skip_tau tau left out of the analysis,
    sampled at the run's default interval."""
    from harmonicvesicle.config.scene import scene_from_dict

    d = {"vesicle": {"radius_um": 10.0, "excess_area": EXCESS_AREA, "viscosity_contrast": VISCOSITY_CONTRAST,
                     "bending_rigidity_kT": 25.0},
         "medium": {"viscosity_mPa_s": 10.0, "temperature_K": 295.0},
         "flow": [{"duration_s": 1.0, "S": S, "Lambda": Lam}],
         "model": {"q_max": q_max, "noise": noise, "energy": energy},
         "output": {"path": path, "q_obs": 6}}
    if not noise:
        d["model"]["out_of_plane"] = False
    sc = scene_from_dict(d)
    tau = sc.tau_s
    d["flow"][0]["duration_s"] = tau_total * tau
    dt = scene_from_dict(d).run.sample_interval_s         # the default for this duration and flow
    d["flow"][0]["duration_s"] = round(tau_total * tau / dt) * dt
    d["run"] = {"sample_interval_s": dt, "analysis_skip_fraction": skip_tau / tau_total,
                "ensemble": ensemble, "seed": seed}
    return scene_from_dict(d), tau


def spectral_dynamical(theta, dt_tau):
    """Attractor class of a noise-free theta(t) (see the module docstring)."""
    n4 = int(round(4.0 / dt_tau))
    late, before = theta[-n4:], theta[-2 * n4:-n4]
    s2, s1 = float(late.std()), float(before.std())
    if s2 < STEADY_RMS or s2 < 0.5 * s1:
        return TT if late.mean() > 0 else TT_NEGATIVE_PSI
    turns = winding_period(theta[-2 * n4:], dt_tau).turns
    return TU if turns >= 1.0 else TR


def run_spectral(S, Lam, q_max, noise, energy, ensemble, seed, workdir, tau_total=24.0, skip_tau=4.0):
    from harmonicvesicle.plots.report import load_run
    from harmonicvesicle.runtime import RunFailedError, run_scene

    path = os.path.join(workdir, f"S{S:g}_L{Lam:g}_q{q_max}_{'noise' if noise else 'free'}.nc")
    sc, tau = spectral_scene(S, Lam, q_max, noise, energy, ensemble, seed, path, tau_total, skip_tau)
    t0 = time.perf_counter()
    try:
        out = run_scene(sc, overwrite=True)
    except RunFailedError as e:
        return dict(failed=str(e), wall=time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    ds = load_run(out)
    res = dict(wall=wall, regime=[int(x) for x in ds["regime"].values[:, 0]],
               theta_mean=[float(x) for x in ds["theta_mean"].values[:, 0]],
               theta_rms=[float(x) for x in ds["theta_rms"].values[:, 0]],
               turns=[float(x) for x in ds["axis_turns"].values[:, 0]],
               steady_negative=[bool(x) for x in ds["steady_negative_inclination"].values[:, 0]],
               energy=str(ds.attrs.get("energy_model", "")), integrator=str(ds.attrs.get("integrator", "")),
               stat_tau=tau_total - skip_tau)
    if not noise:
        th = np.asarray(ds["theta"].values[0], dtype=float)
        dt_tau = sc.run.sample_interval_s / tau
        res["dynamical"] = spectral_dynamical(th, dt_tau)
        n4 = int(round(4.0 / dt_tau))
        res["late_rms"] = float(th[-n4:].std())
    ds.close()
    os.remove(out)
    return res


def spectral_noise_free(cases, grid, workdir, log, tau_total=24.0, skip_tau=4.0):
    rows = []
    for S, q in cases:
        for L in grid:
            r = run_spectral(S, L, q, False, "exact", 1, 0, workdir, tau_total, skip_tau)
            if "failed" in r:
                rows.append(dict(source="spectral_noise_free", model=f"spectral q{q}", S=S, q_max=q, energy="exact",
                                 noise=0, Lambda=L, rule="failed", rule_run_window="failed", theta_mean=math.nan,
                                 theta_rms=math.nan, theta_mean_run="", theta_rms_run="", dynamical="failed",
                                 axis_turns="", n_real=1, note=r["failed"][:120]))
                log(f"spectral q{q} S={S:g} Lambda={L:g}: failed ({r['failed'][:100]})")
                continue
            note = ""
            if r["dynamical"] == TT_NEGATIVE_PSI:
                note = ("the run flags it steady_negative_inclination" if r["steady_negative"][0] else
                        "not flagged steady_negative_inclination by the run (the decaying oscillation has a "
                        "significant spectral peak)")
            rows.append(dict(source="spectral_noise_free", model=f"spectral q{q}", S=S, q_max=q, energy="exact",
                             noise=0, Lambda=L, rule=name(r["regime"][0]), rule_run_window=name(r["regime"][0]),
                             theta_mean=r["theta_mean"][0], theta_rms=r["theta_rms"][0], theta_mean_run="",
                             theta_rms_run="", dynamical=name(r["dynamical"]), axis_turns=r["turns"][0], n_real=1,
                             note=note, wall_s=r["wall"], late_rms=r["late_rms"], integrator=r["integrator"]))
            log(f"spectral q{q} S={S:g} Lambda={L:g}: rule {name(r['regime'][0])} mean {r['theta_mean'][0]:.4f} "
                f"rms {r['theta_rms'][0]:.4f} turns {r['turns'][0]:.1f} late rms {r['late_rms']:.2e} "
                f"dynamical {name(r['dynamical'])} [{r['integrator']}, {r['wall']:.0f} s]")
    return rows


def majority(labels):
    """The label of the realisations if they all agree, else "mixed"."""
    return labels[0] if len(set(labels)) == 1 else "mixed"


def noisy_recomputed(grid, workdir, log):
    rows = []
    for S in S_VALUES:
        for k, L in enumerate(grid):
            r = run_spectral(S, L, 4, True, "auto", 2, 100 + k, workdir)
            if "failed" in r:
                log(f"noisy S={S:g} Lambda={L:g}: failed ({r['failed'][:100]})")
                rows.append(dict(source="spectral_noisy_recomputed", model="spectral q4 noise", S=S, q_max=4,
                                 energy="exact (auto)", noise=1, Lambda=L, rule="failed", rule_run_window="failed",
                                 theta_mean=math.nan, theta_rms=math.nan, theta_mean_run="", theta_rms_run="",
                                 dynamical="", axis_turns="", n_real=2, note=r["failed"][:120]))
                continue
            regs = [name(x) for x in r["regime"]]
            rows.append(dict(source="spectral_noisy_recomputed", model="spectral q4 noise", S=S, q_max=4,
                             energy="exact (auto)", noise=1, Lambda=L, rule=majority(regs),
                             rule_run_window="/".join(regs), theta_mean=float(np.mean(r["theta_mean"])),
                             theta_rms=float(np.mean(r["theta_rms"])), theta_mean_run="", theta_rms_run="",
                             dynamical="", axis_turns="/".join(f"{x:.1f}" for x in r["turns"]), n_real=2,
                             note=f"axis turns per tau {np.mean(r['turns']) / r['stat_tau']:.2f}", wall_s=r["wall"]))
            log(f"noisy q4 S={S:g} Lambda={L:g}: {'/'.join(regs)} rms {np.mean(r['theta_rms']):.3f} turns "
                f"{'/'.join(f'{x:.1f}' for x in r['turns'])} [{r['wall']:.0f} s]")
    return rows


def noisy_stored(path=STORED_SCAN):
    rows = []
    with open(path) as f:
        for r in csv.DictReader(f):
            S = float(r["S"])
            if S not in S_VALUES:
                continue
            rows.append(dict(source="spectral_noisy_stored", model="spectral q4 noise (stored scan)", S=S, q_max=4,
                             energy="expanded (cubic)", noise=1, Lambda=float(r["Lambda"]), rule=r["regime"],
                             rule_run_window=r["regimes"], theta_mean=float(r["mean_theta"]),
                             theta_rms=float(r["rms_theta"]), theta_mean_run="", theta_rms_run="", dynamical="",
                             axis_turns="", n_real=4, note="studies/results/accuracy_cost_scan.csv"))
    return rows


# ------------------------------------------------------------------ summaries
def coarse_ranges(Ls, labels):
    """{label: [(first, last, lower bracket, upper bracket)]}: runs of grid points with one label and the
    grid intervals where their edges lie (None at the ends of the grid)."""
    order = np.argsort(Ls)
    Ls = [Ls[i] for i in order]
    labels = [labels[i] for i in order]
    out: dict = {}
    i = 0
    while i < len(Ls):
        j = i
        while j + 1 < len(Ls) and labels[j + 1] == labels[i]:
            j += 1
        lo = (Ls[i - 1], Ls[i]) if i > 0 else None
        hi = (Ls[j], Ls[j + 1]) if j + 1 < len(Ls) else None
        out.setdefault(labels[i], []).append((Ls[i], Ls[j], lo, hi))
        i = j + 1
    return out


def fmt_coarse_points(iv):
    return ", ".join(f"{a:.2f}" if a == b else f"{a:.2f}-{b:.2f}" for a, b, _, _ in iv) if iv else "-"


def fmt_turns(x):
    if x == "" or x is None:
        return "-"
    return f"{x:.1f}" if isinstance(x, float) else str(x)


def fmt_exact(iv):
    return ", ".join(f"{a:.3f}-{b:.3f}" for a, b in iv) if iv else "-"


def fmt_coarse(iv):
    if not iv:
        return "-"
    parts = []
    for a, b, lo, hi in iv:
        s = f"{a:.2f}" if a == b else f"{a:.2f}-{b:.2f}"
        br = []
        if lo:
            br.append(f"lower edge in ({lo[0]:.2f}, {lo[1]:.2f})")
        if hi:
            br.append(f"upper edge in ({hi[0]:.2f}, {hi[1]:.2f})")
        parts.append(s + (f" [{'; '.join(br)}]" if br else ""))
    return ", ".join(parts)


def conclusion(ranges, spectral_rows):
    """The numbers the corrected finding rests on (a dict; the test checks them)."""
    out = {}
    for (m, S), d in ranges.items():
        tr = d["rule"].get(TR, [])
        out[f"{m}_S{S:g}_rule_TR"] = tr
        out[f"{m}_S{S:g}_tt_edge"] = d["tt_edge"]
    stored = [r for r in spectral_rows if r["source"] == "spectral_noisy_stored"]
    for S in S_VALUES:
        pts = sorted(r["Lambda"] for r in stored if r["S"] == S and r["rule"] == "TR")
        out[f"stored_noisy_S{S:g}_TR_points"] = pts
    return out


def write_outputs(out, mode, grid, tol, red_rows, ranges, spec_rows, wall, cpu, log_lines):
    os.makedirs(out, exist_ok=True)
    rows = red_rows + spec_rows
    keys = ["source", "model", "S", "q_max", "energy", "noise", "Lambda", "rule", "rule_run_window", "theta_mean",
            "theta_rms", "theta_mean_run", "theta_rms_run", "dynamical", "axis_turns", "n_real", "note"]
    with open(os.path.join(out, "rule_vs_rule.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r.get(k, "")) for k in keys})
    L = []
    w = L.append
    w("# Rule against rule: the experiments' regime rule on every model\n")
    w(f"Generated by `{'python studies/rule_vs_rule.py' + (' --quick' if mode == 'quick' else '')}` ({mode} mode; "
      f"wall {wall / 60:.1f} min, CPU {cpu / 60:.1f} min of this process on a shared 2-core machine). "
      f"Delta = {EXCESS_AREA}, lambda = {VISCOSITY_CONTRAST:g} (Lambda1 = {L1:.4f}, Lambda2 = {L2:.4f}). "
      "Method: the docstring of the script.\n")
    w("The rule (`observe.regime_from_inclination`, docs/physics.md section 4): rms(theta) > pi/5 TU, else "
      "mean > rms TT, else TR, rms the standard deviation about the mean. It has no class for a steady state "
      "with negative inclination: it calls it TR. The reduced models' theta is psi(t), sampled at the run's "
      "default interval min(1/s, 2 pi/omega)/20 from Theta = 0.1, psi = pi/4.\n")
    w("## Summary (generated from the tables below)\n")
    for (m, S), d in ranges.items():
        neg = d["dyn"].get(TT_NEGATIVE_PSI, [])
        cyc = d["dyn"].get(TR, [])
        w(f"* {m}, S = {S:g}: rule TR {fmt_exact(d['rule'].get(TR))}; of it, a steady state with psi < 0 "
          f"{fmt_exact(neg)}, a trembling cycle {fmt_exact(cyc)}, tumbling cycles with rms < pi/5 the rest.")
    for S in S_VALUES:
        pts = sorted(r["Lambda"] for r in spec_rows if r["source"] == "spectral_noisy_stored" and r["S"] == S
                     and r["rule"] == "TR")
        lo = min(ranges[MODEL_LABEL[m], S]["rule"][TR][0][0] for m in MODELS)
        hi = max(ranges[MODEL_LABEL[m], S]["rule"][TR][-1][1] for m in MODELS)
        inside = all(lo - 0.01 <= x <= hi for x in pts)
        w(f"* Stored noisy scan, S = {S:g}: rule-TR points {', '.join(f'{x:.3f}' for x in pts)}; "
          f"{'all' if inside else 'not all'} inside the reduced models' rule-TR band {lo:.3f}-{hi:.3f} (to 0.01).")
    w("")
    w(f"## Reduced models: Lambda ranges (grid {grid[0]:g}..{grid[-1]:g} step {grid[1] - grid[0]:.3g}, every "
      f"change bisected to {tol:g})\n")
    w("Rule on the late window (200 tau discarded, 40 tau of statistics); dynamical class from "
      "`reduced.classify` (TT_negative_psi: stable fixed point with psi < 0). 'run window agrees': the rule on "
      "the spectral scans' window (4 tau discarded, 20 tau) gives the same label at every grid point.\n")
    w("| model | S | rule TT | rule TR | rule TU | dyn. TT | dyn. TT_negative_psi | dyn. TR (cycle) | dyn. TU (cycle) "
      "| TT edge (exact) | Hopf | run window agrees |")
    w("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (m, S), d in ranges.items():
        ru, dy = d["rule"], d["dyn"]
        w(f"| {m} | {S:g} | {fmt_exact(ru.get(TT))} | {fmt_exact(ru.get(TR))} | {fmt_exact(ru.get(TU))} | "
          f"{fmt_exact(dy.get(TT))} | {fmt_exact(dy.get(TT_NEGATIVE_PSI))} | {fmt_exact(dy.get(TR))} | "
          f"{fmt_exact(dy.get(TU))} | {d['tt_edge']:.4f} | {', '.join(f'{h:.4f}' for h in d['hopf']) or '-'} | "
          f"{'yes' if d['run_agrees'] else 'no'} |")
    w("")
    w("## Spectral model: the same rule (coarse grids: the edges lie in the brackets)\n")
    w("| model | S | energy | rule TT | rule TR | rule TU | realisations disagree | dynamical class (noise free) |")
    w("|---|---|---|---|---|---|---|---|")
    groups = {}
    for r in spec_rows:
        groups.setdefault((r["source"], r["model"], r["S"], r["energy"]), []).append(r)
    for (src, model, S, energy), rs in groups.items():
        ok = [r for r in rs if r["rule"] in ("TT", "TR", "TU", "mixed")]
        cr = coarse_ranges([r["Lambda"] for r in ok], [r["rule"] for r in ok])
        dyn = ""
        if src == "spectral_noise_free":
            dr = coarse_ranges([r["Lambda"] for r in ok], [r["dynamical"] for r in ok])
            dyn = "; ".join(f"{k}: {fmt_coarse(v)}" for k, v in dr.items())
        w(f"| {model} | {S:g} | {energy} | {fmt_coarse(cr.get('TT'))} | {fmt_coarse(cr.get('TR'))} | "
          f"{fmt_coarse(cr.get('TU'))} | {fmt_coarse_points(cr.get('mixed'))} | {dyn} |")
    w("")
    w("### Every spectral point\n")
    w("| source | model | S | Lambda | rule (realisations) | <theta> | rms theta | axis turns | dynamical | note |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    for r in sorted(spec_rows, key=lambda r: (r["source"], r["model"], r["S"], r["Lambda"])):
        w(f"| {r['source']} | {r['model']} | {r['S']:g} | {r['Lambda']:.3f} | {r['rule_run_window']} | "
          f"{r['theta_mean']:.4f} | {r['theta_rms']:.4f} | {fmt_turns(r['axis_turns'])} | "
          f"{r['dynamical'] or '-'} | {r['note']} |")
    w("")
    w("## Log\n")
    w("```")
    L.extend(log_lines)
    w("```")
    with open(os.path.join(out, "rule_vs_rule.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    plot(ranges, spec_rows, grid, os.path.join(out, "rule_vs_rule.png"))


COLOURS = {"TT": "tab:blue", "TT_negative_psi": "tab:purple", "TR": "tab:orange", "TU": "tab:green",
           "undetermined": "lightgrey", "failed": "black"}


def plot(ranges, spec_rows, grid, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    lines = []
    for (m, S), d in ranges.items():
        lines.append((f"{m} S={S:g}", "exact", d["rule"], d["dyn"]))
    groups = {}
    for r in spec_rows:
        groups.setdefault((r["source"], r["model"], r["S"]), []).append(r)
    for (src, model, S), rs in groups.items():
        lab = {"spectral_noise_free": f"{model} noise-free S={S:g}",
               "spectral_noisy_stored": f"q4 noise, stored scan (cubic) S={S:g}",
               "spectral_noisy_recomputed": f"q4 noise (exact) S={S:g}"}[src]
        lines.append((lab, "points", rs, src == "spectral_noise_free"))
    fig, ax = plt.subplots(figsize=(9, 0.42 * len(lines) + 1.4))
    for i, (lab, kind, a, b) in enumerate(lines):
        y = len(lines) - 1 - i
        if kind == "exact":
            for code, ivs in a.items():
                for lo, hi in ivs:
                    ax.fill_between([lo, hi], y - 0.05, y + 0.35, color=COLOURS[name(code)], lw=0)
            for code, ivs in b.items():
                for lo, hi in ivs:
                    ax.fill_between([lo, hi], y - 0.35, y - 0.1, color=COLOURS[name(code)], lw=0)
        else:
            for r in a:
                regs = r["rule_run_window"].split("/") if r["noise"] else [r["rule"]]
                for k, g in enumerate(regs):      # one marker per realisation, stacked
                    yy = y + 0.15 + (k - (len(regs) - 1) / 2) * (0.5 / max(len(regs), 2))
                    ax.plot(r["Lambda"], yy, "s", ms=9 if len(regs) == 1 else 5, color=COLOURS.get(g, "black"))
                if b and r["dynamical"] in COLOURS:
                    ax.plot(r["Lambda"], y - 0.22, "o", ms=5, color=COLOURS[r["dynamical"]])
    ax.set_yticks(range(len(lines)))
    ax.set_yticklabels([l[0] for l in reversed(lines)], fontsize=8)
    xs = [r["Lambda"] for r in spec_rows] + [grid[0], grid[-1]]
    ax.set_xlim(min(xs) - 0.03, max(xs) + 0.03)
    ax.set_xlabel("Lambda")
    ax.set_title("Experiments' rule on theta (upper band / squares, one per realisation with noise) and dynamical "
                 "class (lower band / dots)\n"
                 f"Delta = {EXCESS_AREA}, lambda = {VISCOSITY_CONTRAST:g}", fontsize=9)
    ax.legend(handles=[Patch(color=c, label=k) for k, c in COLOURS.items() if k not in ("undetermined", "failed")],
              fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------ main
def run(quick: bool, out: str, spectral: bool = True, log=print):
    w0, c0 = time.perf_counter(), time.process_time()
    lines = []

    def say(msg):
        lines.append(msg)
        log(msg)

    if quick:
        grid, tol = np.round(np.arange(0.8, 2.6 + 1e-9, 0.1), 10), 2e-3
    else:
        grid, tol = np.round(np.arange(0.8, 2.6 + 1e-9, 0.02), 10), 2e-4
    red_rows, ranges = reduced_study(grid, tol, say)
    spec_rows = noisy_stored()
    if spectral:
        work = tempfile.mkdtemp(prefix="rule_vs_rule_")
        try:
            if quick:
                spec_rows += spectral_noise_free([(30.0, 4)], (1.3,), work, say, tau_total=12.0, skip_tau=2.0)
            else:
                spec_rows += spectral_noise_free([(30.0, 8), (30.0, 4), (10.0, 4)], SPECTRAL_GRID, work, say)
                spec_rows += noisy_recomputed(NOISY_GRID, work, say)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if out:
        write_outputs(out, "quick" if quick else "full", grid, tol, red_rows, ranges, spec_rows, wall, cpu, lines)
    return dict(reduced=red_rows, ranges=ranges, spectral=spec_rows, conclusion=conclusion(ranges, spec_rows),
                wall=wall)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse grid, one noise-free spectral run")
    ap.add_argument("--out", default=None, help="output folder (default studies/results/rule_vs_rule; with --quick its "
                    "quick/, so that a quick run never replaces the committed results)")
    ap.add_argument("--no-spectral", action="store_true", help="reduced models and the stored scan only")
    a = ap.parse_args(argv)
    a.out = a.out or os.path.join(HERE, "results", "rule_vs_rule", *(("quick",) if a.quick else ()))
    res = run(a.quick, a.out, spectral=not a.no_spectral, log=lambda m: print(m, flush=True))
    print(f"wall {res['wall']:.0f} s; wrote {a.out}")


if __name__ == "__main__":
    main()
