"""Equal-accuracy benchmark against jitcsde: CPU time to reach 5 % and 1 % error in the stationary
per-degree variances sum_m <u_lm^2> (l = 2 and l = q_max), zero flow, excess area 0.64,
kT/kappa = 1/25, lambda = 1 (run on demand, not a test; needs ``pip install jitcsde``).

Codes and laws
--------------
* ours: ``simulate_ensemble(scheme="exp_heun")`` (the run's default stepper), hard constraint
  A = A0, which samples the fixed-area law delta(A - A0) exp(-F/kT); steps h_max, h_max/2, h_max/4
  (h_max = max_stable_step at zero flow); 16 realisations advanced together, one numba thread.
* jitcsde (SRA scheme for additive noise): it has no hard constraint, so it integrates the
  soft-constraint SDE du = -Gamma grad(F + K (A - A0)^2/2) dt + sqrt(2 kT Gamma) dW (energies in kappa,
  A the model's cubic area), whose exact law is exp(-[F + K (A - A0)^2/2]/kT); written symbolically
  from the same SpectralProblem tables (benchmarks/equal_accuracy_soft.py; K a control parameter, one
  compilation for all K). Settings: a scan of K, fixed steps (first_step = min_step = max_step,
  atol = 1e30) and its adaptive mode with a few atol = rtol.

References
----------
* hard law: studies/fixed_area_reference.py's ``ray_mcmc`` (pilot run, then ``pilot_scales``); standard
  error from the spread of independent chain means.
* soft law for each K: exact reweighting of the hard chain's (thinned) states, one radial integral
  per state (equal_accuracy_soft.py's docstring): it gives the penalty bias m_K - m_hard directly,
  with the standard error from the spread of the per-chain differences over the independent chains.

Error and cost model (as in studies/accuracy_cost.py)
-----------------------------------------------------
For each setting, N realisations are run for T each (after a burn-in from states of the reference
chain); per realisation the time mean x_i of sum_m u_lm^2. bias_hat = mean(x)/m_hard - 1 against the
HARD reference (so jitcsde's includes the penalty bias); its noise se_b^2 = var(x)/N / m^2 + se_ref^2;
bias^2 = max(0, bias_hat^2 - se_b^2); per unit simulated time the variance s^2 = T var(x) / m^2. A
run of total simulated time T_tot (over any number of realisations, burn-in not counted) has
expected squared relative error err^2 = bias^2 + s^2 / T_tot; it reaches a target e at
T_tot = s^2 / (e^2 - bias^2) if bias < e, and the setting is admitted only if its resolution floor
2 se_b is below e (otherwise its bias is not known well enough to claim the target). CPU time to the
target = T_tot times the measured CPU seconds (time.process_time, integration only, compilation
excluded) per unit simulated time. The cheapest admitted setting per code, degree and target is
reported.

Usage: nice -n 5 python benchmarks/equal_accuracy.py [--q 6 8] [--quick]
Writes benchmarks/results/equal_accuracy.md (raw per-q results cached as JSON in --cache).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# the fixed-area law's reference sampler is a study helper (studies/fixed_area_reference.py, shared with
# studies/fixed_area_law.py); equal_accuracy_soft is this script's sibling, found from its own folder
sys.path.insert(0, str(ROOT / "studies"))

from codegen.emit import emit  # noqa: E402
from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.kernels.loader import load_kernel  # noqa: E402
from harmonicvesicle.solvers import max_stable_step, realization_streams, simulate_ensemble  # noqa: E402
from harmonicvesicle.model.spectral import functional, gradients, problem_from_kernel  # noqa: E402

import fixed_area_reference as fal  # noqa: E402
import equal_accuracy_soft as soft  # noqa: E402

EXCESS_AREA = 0.64
THERMAL = 1.0 / 25.0
LAMBDA = 1.0
TARGETS = (0.05, 0.01)
RECORD_DT = 0.05

FULL = {
    6: dict(chains=32, chain_steps=200_000, thin=40, our_real=16, our_T=150.0, burn=5.0,
            jit_real=8, jit_T=250.0,
            K=(100.0, 300.0, 1000.0, 3000.0),
            jit_fixed={100.0: (0.02, 0.01), 300.0: (0.01, 0.005, 0.0025), 1000.0: (0.004, 0.002),
                       3000.0: (0.0013, 0.00065)},
            jit_adaptive={300.0: ((1e-2, 1e-2), (1e-3, 1e-3)), 1000.0: ((1e-2, 1e-2),), 3000.0: ((1e-2, 1e-2),)}),
    8: dict(chains=32, chain_steps=150_000, thin=40, our_real=16, our_T=100.0, burn=5.0,
            jit_real=4, jit_T=200.0,
            K=(300.0, 1000.0),
            jit_fixed={300.0: (0.005,), 1000.0: (0.0025,)},
            jit_adaptive={}),
}
QUICK = {
    q: dict(c, chains=16, chain_steps=20_000, thin=20, our_real=8, our_T=20.0, jit_real=2, jit_T=20.0,
            K=c["K"][:2], jit_fixed={k: v[:1] for k, v in list(c["jit_fixed"].items())[:2]},
            jit_adaptive={k: v[:1] for k, v in list(c["jit_adaptive"].items())[:1]})
    for q, c in FULL.items()
}


def make_problem(q):
    k = load_kernel(emit(TruncationKey(q)))
    return problem_from_kernel(k, viscosity_contrast=LAMBDA, thermal=THERMAL, excess_area=EXCESS_AREA)


# ------------------------------------------------------------------ references
def references(P, cfg, seed):
    t0 = time.process_time()
    pilot = fal.ray_mcmc(P, n_chains=16, n_steps=8000, n_burn=20_000, seed=seed)
    ref = fal.ray_mcmc(P, n_chains=cfg["chains"], n_steps=cfg["chain_steps"], n_burn=20_000, seed=seed + 1,
                       scales=fal.pilot_scales(P, pilot), thin=cfg["thin"])
    cpu_ref = time.process_time() - t0
    out = dict(degrees=ref.degrees.tolist(), mean=ref.mean.tolist(), se=ref.se.tolist(), tau=ref.tau.tolist(),
               drift_z=ref.drift_z.tolist(), acceptance=ref.acceptance, chains=ref.n_chains, steps=ref.n_steps,
               root_ratio_min=ref.root_ratio_min, slope_min=ref.slope_min, cpu=cpu_ref, soft={})
    t0 = time.process_time()
    for K in cfg["K"]:
        d, se, tail = soft.penalty_bias(P, ref.samples, K)
        out["soft"][str(K)] = dict(diff=d.tolist(), se=se.tolist(), tail=tail,
                                   mean=(ref.mean + d).tolist(), mean_se=np.hypot(ref.se, se).tolist())
    out["cpu_soft"] = time.process_time() - t0
    # stationary starting states: the last kept state of each chain
    starts = np.ascontiguousarray(ref.samples[:, -1, :])
    return out, starts


# ------------------------------------------------------------------ ours
def run_ours(P, h, n_real, T, burn, starts, seed, segment=25.0):
    numba.set_num_threads(1)
    rec = max(1, int(round(RECORD_DT / h)))
    U = np.ascontiguousarray(starts[np.arange(n_real) % starts.shape[0]])
    streams = realization_streams(seed, n_real)
    simulate_ensemble(P, U[:, :], t_end=rec * h * 2, step=h, record_every=rec, seed=0, scheme="exp_heun")  # compile
    seg_steps = rec * max(1, int(round(segment / (rec * h))))
    n_burn = rec * int(math.ceil(burn / (rec * h)))
    n_run = seg_steps * int(math.ceil(T / (seg_steps * h)))
    r = simulate_ensemble(P, U, t_end=n_burn * h, step=h, record_every=rec, streams=streams, scheme="exp_heun")
    if not r.ok:
        raise RuntimeError(r.message)
    U = np.ascontiguousarray(r.u[:, -1])
    sums = 0.0
    nrec = 0
    cpu = 0.0
    done = 0
    while done < n_run:
        c0 = time.process_time()
        r = simulate_ensemble(P, U, t_end=seg_steps * h, step=h, record_every=rec, streams=streams,
                              scheme="exp_heun")
        cpu += time.process_time() - c0
        if not r.ok:
            raise RuntimeError(r.message)
        U = np.ascontiguousarray(r.u[:, -1])
        sums = sums + fal.degree_sums(P, r.u).sum(1)
        nrec += r.u.shape[1]
        done += seg_steps
    x = sums / nrec
    return dict(code="ours", setting=f"exp_heun h={h:.5g}", h=h, n_real=n_real, T=n_run * h, x=x.tolist(),
                cpu=cpu, cpu_per_t=cpu / (n_real * n_run * h), steps=n_real * n_run)


# ------------------------------------------------------------------ jitcsde
def run_jitcsde(sde, P, K, n_real, T, burn, starts, seed, fixed=None, tol=None):
    times = burn + RECORD_DT * (np.arange(int(round(T / RECORD_DT))) + 1)
    degs = np.unique(P.degrees)
    x = np.zeros((n_real, degs.size))
    cpu = 0.0
    steps = [0, 0]
    count = {"n": 0, "rej": 0}
    orig = sde._adjust_step_size

    def counting(dt):
        ok = orig(dt)
        count["n"] += 1
        count["rej"] += 0 if ok else 1
        return ok
    if tol is not None:
        sde._adjust_step_size = counting
    max_area_dev = 0.0
    try:
        for e in range(n_real):
            sde.set_seed(seed * 1000 + e)
            sde.set_initial_value(starts[e % starts.shape[0]], 0.0)
            if fixed is not None:
                sde.set_integration_parameters(atol=1e30, rtol=0.0, first_step=fixed, min_step=fixed, max_step=fixed)
                margin = 1e-6 * fixed
            else:
                sde.set_integration_parameters(atol=tol[0], rtol=tol[1], first_step=1e-3, min_step=1e-9,
                                               max_step=0.05)
                margin = 0.0
            sde.set_parameters(K)
            sde.integrate(burn - margin)
            acc = np.zeros(degs.size)
            c0 = time.process_time()
            for t in times:
                y = sde.integrate(t - margin)
                acc += fal.degree_sums(P, y)
            cpu += time.process_time() - c0
            if not np.all(np.isfinite(y)):
                raise RuntimeError("jitcsde state not finite")
            max_area_dev = max(max_area_dev, abs(functional(np.ascontiguousarray(y), *P.tables, 1,
                                                            P.area_constant) - P.area0))
            x[e] = acc / times.size
    finally:
        if tol is not None:
            del sde._adjust_step_size
    setting = f"K={K:g}, " + (f"fixed h={fixed:g}" if fixed is not None else f"adaptive atol=rtol={tol[0]:g}")
    out = dict(code="jitcsde", setting=setting, K=K, h=fixed, tol=tol, n_real=n_real, T=T, x=x.tolist(), cpu=cpu,
               cpu_per_t=cpu / (n_real * T), area_dev_end=max_area_dev)
    if tol is not None:
        out["attempts_per_t"] = count["n"] / (n_real * (burn + T))
        out["rejected_fraction"] = count["rej"] / max(1, count["n"])
    else:
        out["steps"] = int(round(n_real * T / fixed))
    return out


# ------------------------------------------------------------------ analysis
def analyse(run, ref, degrees_of_interest):
    degs = ref["degrees"]
    m_ref = np.array(ref["mean"])
    se_ref = np.array(ref["se"]) / m_ref
    x = np.array(run["x"])
    N = x.shape[0]
    m = x.mean(0)
    var = x.var(0, ddof=1)
    rel = m / m_ref - 1
    se_run = np.sqrt(var / N) / m_ref
    se_b = np.hypot(se_run, se_ref)
    bias2 = np.maximum(0.0, rel ** 2 - se_b ** 2)
    s2 = run["T"] * var / m_ref ** 2
    res = {}
    for L in degrees_of_interest:
        k = degs.index(L)
        row = dict(rel=float(rel[k]), se=float(se_b[k]), bias=math.sqrt(bias2[k]), s2=float(s2[k]), cpu={})
        if run["code"] == "jitcsde" and str(run["K"]) in ref["soft"]:
            sm = ref["soft"][str(run["K"])]
            row["rel_soft"] = float(m[k] / sm["mean"][k] - 1)
            row["se_soft"] = float(math.hypot(se_run[k] * m_ref[k], sm["mean_se"][k]) / sm["mean"][k])
        for e in TARGETS:
            ok = bias2[k] < e * e and 2 * se_b[k] < e
            if ok:
                T_tot = s2[k] / (e * e - bias2[k])
                row["cpu"][str(e)] = dict(T=float(T_tot), cpu=float(T_tot * run["cpu_per_t"]))
            else:
                row["cpu"][str(e)] = None
        res[L] = row
    return res


def one_q(q, cfg, seed, cache):
    P = make_problem(q)
    hmax = max_stable_step(P)
    t0 = time.time()
    ref, starts = references(P, cfg, seed)
    print(f"q={q}: references {time.time() - t0:.0f} s", ref["mean"], ref["se"], flush=True)
    runs = []
    for lev in (1, 2, 4):
        r = run_ours(P, hmax / lev, cfg["our_real"], cfg["our_T"], cfg["burn"], starts, seed + 10 + lev)
        r["level"] = lev
        runs.append(r)
        print(r["setting"], r["cpu"], flush=True)
    info = dict(q=q, n_modes=P.n_modes, couplings=int(P.cubic_index.shape[0]), h_max=hmax)
    try:
        sde, t_sym, t_comp, cpu_comp = soft.jitcsde_soft_build(P)
        info.update(jit_symbolic_s=t_sym, jit_compile_s=t_comp, jit_compile_cpu_s=cpu_comp)
        print(f"jitcsde build: symbolic {t_sym:.1f} s, compile {t_comp:.1f} s wall, {cpu_comp:.1f} s CPU", flush=True)
        info["jit_expression_check"] = soft.check_soft_expressions(P, starts[0], cfg["K"][0])
        for K in cfg["K"]:
            for h in cfg["jit_fixed"].get(K, ()):
                try:
                    r = run_jitcsde(sde, P, K, cfg["jit_real"], cfg["jit_T"], cfg["burn"], starts, seed + 100,
                                    fixed=h)
                except Exception as exc:  # an unstable step: recorded, not fatal
                    r = dict(code="jitcsde", setting=f"K={K:g}, fixed h={h:g}", K=K, h=h, failed=str(exc))
                runs.append(r)
                print(r["setting"], r.get("cpu"), r.get("failed", ""), flush=True)
            for tol in cfg["jit_adaptive"].get(K, ()):
                try:
                    r = run_jitcsde(sde, P, K, cfg["jit_real"], cfg["jit_T"], cfg["burn"], starts, seed + 200,
                                    tol=tol)
                except Exception as exc:
                    r = dict(code="jitcsde", setting=f"K={K:g}, adaptive atol=rtol={tol[0]:g}", K=K, tol=tol,
                             failed=str(exc))
                runs.append(r)
                print(r["setting"], r.get("cpu"), r.get("failed", ""), flush=True)
    except Exception as exc:
        info["jit_failed"] = repr(exc)
        print("jitcsde failed", exc, flush=True)
    out = dict(info=info, ref=ref, runs=runs)
    cache.mkdir(parents=True, exist_ok=True)
    (cache / f"q{q}.json").write_text(json.dumps(out))
    return out


# ------------------------------------------------------------------ report
def fmt_cpu(c):
    return "-" if c is None else (f"{c['cpu']:.3g}")


def report(results, wall, cpu_total, quick):
    L = ["# Equal accuracy against jitcsde: CPU time to 5 % and 1 % error in sum_m <u_lm^2>", "",
         f"Generated by `python benchmarks/equal_accuracy.py`{' --quick (coarse, NOT the committed numbers)' if quick else ''}"
         f"; {wall:.0f} s wall, {cpu_total:.0f} s CPU (process, all threads, compilation included). "
         "Zero flow, excess area 0.64, kT/kappa = 1/25, lambda = 1, energy order 3 (cubic energy and area).", ""]
    L += ["## Result", "",
          "CPU seconds (time.process_time of the integration only, one thread) to reach the target error, "
          "bias^2 + s^2/T_tot < target^2, error of the per-degree sum_m <u_lm^2> against the exact hard-constraint "
          "law; cheapest admitted setting of each code. ratio = jitcsde / ours. '-': no measured setting reaches "
          "the target with its bias resolved (see the raw table).", "",
          "| q_max | l | target | ours: setting | ours CPU s | jitcsde: setting | jitcsde CPU s | ratio |",
          "|---:|---:|---:|---|---:|---|---:|---:|"]
    verdict = None
    for q, res in sorted(results.items()):
        ref = res["ref"]
        for Ldeg in (2, q):
            for e in TARGETS:
                best = {}
                for r in res["runs"]:
                    if "failed" in r:
                        continue
                    c = r["an"][Ldeg]["cpu"][str(e)]
                    if c is not None and (r["code"] not in best or c["cpu"] < best[r["code"]][1]["cpu"]):
                        best[r["code"]] = (r, c)
                o = best.get("ours")
                j = best.get("jitcsde")
                if o and j:
                    ratio = f"{j[1]['cpu'] / o[1]['cpu']:.1f}"
                elif o:
                    ratio = "jitcsde: not reached"
                else:
                    ratio = "-"
                L.append(f"| {q} | {Ldeg} | {e:.0%} | {o[0]['setting'] if o else '-'} | {fmt_cpu(o[1]) if o else '-'} | "
                         f"{j[0]['setting'] if j else '-'} | {fmt_cpu(j[1]) if j else '-'} | {ratio} |")
                if q == 6 and e == 0.01:
                    verdict = verdict or []
                    verdict.append((Ldeg, o, j))
    L += [""]
    if verdict:
        L += ["## Verdict (target: at least 10 x less CPU time to 1 % at q_max = 6)", ""]
        for Ldeg, o, j in verdict:
            if o and j:
                ratio = j[1]["cpu"] / o[1]["cpu"]
                L.append(f"* l = {Ldeg}: jitcsde / ours = {ratio:.1f}: {'met' if ratio >= 10 else 'NOT met'}.")
            elif o:
                L.append(f"* l = {Ldeg}: ours reaches 1 % ({o[1]['cpu']:.3g} s); no measured jitcsde setting did "
                         "(ratio unbounded within the measured settings).")
            else:
                L.append(f"* l = {Ldeg}: ours did not reach 1 % with a resolved bias in the measured settings.")
        L.append("")
    for q, res in sorted(results.items()):
        info, ref = res["info"], res["ref"]
        L += [f"## q_max = {q}: raw measurements", "",
              f"{info['n_modes']} modes, {info['couplings']} cubic couplings, h_max = max_stable_step = "
              f"{info['h_max']:.5g} t_kappa."]
        if "jit_compile_s" in info:
            L.append(f"jitcsde build (not in the CPU times): symbolic {info['jit_symbolic_s']:.1f} s, compile_C "
                     f"{info['jit_compile_s']:.1f} s wall ({info['jit_compile_cpu_s']:.1f} s CPU incl. gcc); the K of the "
                     "penalty is a control parameter, one compilation serves every K.")
        if "jit_failed" in info:
            L.append(f"jitcsde failed: {info['jit_failed']}")
        if "jit_expression_check" in info:
            L.append(f"Check of jitcsde's symbolic drift (its helpers lambdified at a state, K = {info['jit_expression_check']['K']:g}) "
                     f"against spectral.gradients / functional: largest relative difference "
                     f"{info['jit_expression_check']['max_rel']:.1e}.")
        L += ["", f"Hard reference (ray_mcmc): {ref['chains']} chains x {ref['steps']} steps, acceptance "
              f"{ref['acceptance']:.2f}, smallest second/first root {ref['root_ratio_min']:.1f}, slope_min "
              f"{ref['slope_min']:.2f}, {ref['cpu']:.0f} s CPU; soft laws by reweighting its states "
              f"({ref['cpu_soft']:.0f} s CPU).", "",
              "| l | hard sum_m <u_lm^2> | se (rel.) | tau (steps) | drift z | " +
              " | ".join(f"penalty bias K={float(K):g} (rel., +- se)" for K in ref["soft"]) + " |",
              "|---:|---:|---:|---:|---:|" + "---:|" * len(ref["soft"])]
        for k, Ldeg in enumerate(ref["degrees"]):
            cells = []
            for K, s in ref["soft"].items():
                cells.append(f"{100 * s['diff'][k] / ref['mean'][k]:+.3f} % +- {100 * s['se'][k] / ref['mean'][k]:.3f}")
            L.append(f"| {Ldeg} | {ref['mean'][k]:.6e} | {100 * ref['se'][k] / ref['mean'][k]:.3f} % | "
                     f"{ref['tau'][k]:.0f} | {ref['drift_z'][k]:+.2f} | " + " | ".join(cells) + " |")
        tails = max(s["tail"] for s in ref["soft"].values()) if ref["soft"] else 0
        L += ["", f"Largest integrand at the ends of the radial windows over its peak: {tails:.1e}.", "",
              "Runs: bias = mean/m_hard - 1 (+- its se, the run's and the reference's combined); s^2 = relative "
              "variance per unit simulated time (T var of the per-realisation means / m^2); CPU/t = CPU seconds "
              "per t_kappa of one realisation; T_tot and CPU to each target (blank: not admitted).", "",
              f"| code | setting | N x T | CPU/t (s) | l | bias vs hard (%) | vs own law (%) | s^2 | T_tot 5 % | CPU 5 % | T_tot 1 % | CPU 1 % | notes |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for r in res["runs"]:
            if "failed" in r:
                L.append(f"| {r['code']} | {r['setting']} | | | | | | | | | | | failed: {r['failed'][:80]} |")
                continue
            notes = []
            if r["code"] == "jitcsde":
                notes.append(f"|A-A0| at end {r['area_dev_end']:.1e}")
                if r.get("attempts_per_t"):
                    notes.append(f"{r['attempts_per_t']:.0f} attempts/t_kappa, {100 * r['rejected_fraction']:.0f} % rejected")
            for Ldeg in (2, q):
                a = r["an"][Ldeg]
                cells = []
                for e in TARGETS:
                    c = a["cpu"][str(e)]
                    cells += [f"{c['T']:.4g}", f"{c['cpu']:.3g}"] if c else ["", ""]
                L.append(f"| {r['code']} | {r['setting']} | {r['n_real']} x {r['T']:.0f} | {r['cpu_per_t']:.3g} | {Ldeg} | "
                         f"{100 * a['rel']:+.2f} +- {100 * a['se']:.2f} | " +
                         (f"{100 * a['rel_soft']:+.2f} +- {100 * a['se_soft']:.2f}" if "rel_soft" in a else
                          (f"{100 * a['rel']:+.2f}" if r["code"] == "ours" else "")) +
                         f" | {a['s2']:.3g} | " + " | ".join(cells) +
                         f" | {'; '.join(notes)} |")
        L.append("")
    L += ["## Method", "", __doc__.split("Codes and laws", 1)[1].split("Usage:")[0].strip(), "",
          "## Machine", "", f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical cores (shared "
          f"with another job; measurements under nice -n 5), Python {platform.python_version()}, numpy "
          f"{np.__version__}, numba {numba.__version__}.", ""]
    return "\n".join(L)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q", type=int, nargs="+", default=[6])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=2025)
    ap.add_argument("--cache", default="/tmp/equal_accuracy_cache")
    ap.add_argument("--report-only", action="store_true", help="rebuild the report from the cached JSON")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "equal_accuracy.md"))
    a = ap.parse_args(argv)
    cache = Path(a.cache)
    w0, c0 = time.time(), soft._cpu_with_children()
    results = {}
    if not a.report_only:
        for q in a.q:
            one_q(q, (QUICK if a.quick else FULL)[q], a.seed, cache)
    for f in sorted(cache.glob("q*.json")):
        res = json.loads(f.read_text())
        results[res["info"]["q"]] = res
    for q, res in results.items():
        for r in res["runs"]:
            if "failed" not in r:
                r["an"] = analyse(r, res["ref"], (2, q))
    text = report(results, time.time() - w0, soft._cpu_with_children() - c0, a.quick)
    Path(a.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
