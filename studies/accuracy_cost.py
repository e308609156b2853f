"""What accuracy costs in time: error of the observed statistics against CPU time (issue 4).

Stage: a study on top of the integrators and observers (run on demand, not a test).

For a tank-treading (TT), a trembling (TR) and a tumbling (TU) scene at excess area
Delta = 0.64, lambda = 1, kappa = 25 kT (thermal = kT/kappa = 0.04), with noise, it measures
for every setting (method, q_max, step, ensemble size) the CPU time of the integration
(``time.process_time``, all threads of the process, compilation excluded by a warm-up call)
and the relative error, against a reference, of four observed statistics of the equatorial
section over a stretch of constant flow:

* mean theta (the ensemble and time average of the inclination);
* rms theta (the standard deviation of theta(t) about its mean along one realisation,
  averaged over the ensemble: the number the regime rule uses);
* mean A_3 (time and ensemble average of the third contour amplitude);
* the low-q fluctuation spectrum a_q^2 = <(A_q - <A_q>)^2>, q = 2..5 (per realisation, then
  averaged), as one aggregate: the root mean square over q of the relative errors.

Relative errors are taken against |x_ref|, except mean theta, whose scale is
max(|<theta>_ref|, rms theta_ref): in TR and TU the mean inclination is close to zero and a
plain relative error would measure nothing (in TT |mean| > rms by the regime rule itself, so
there it is the plain relative error).

Errors include the sampling error. Each stochastic setting (q_max, step) is run once with
N = ``n_grid`` independent realisations (their own seeds, disjoint from the reference's).
From the per-realisation values x_i (time averages over the stretch) we take the ensemble mean
x_bar and sample variance s^2 and report, for an ensemble of n <= N realisations, the expected
root-mean-square error of one such run,

    err(n)^2 = bias^2 + s^2/n,   bias^2 = max(0, (x_bar - x_ref)^2 - s^2/N - sigma_ref^2),

(the subtraction makes the bias^2 estimate unbiased for the sampling noise of the setting and
of the reference; sigma_ref = s_ref / sqrt(N_ref) is the reference's statistical error). The
CPU time of an ensemble of n is n times the measured CPU time per realisation (realisations are
independent; measuring them together avoids timing idle threads). The deterministic
``lawson_dp5`` (no noise, one trajectory, rtol 1e-6) is the other method: its error is a pure
bias (no sampling error), what the noise-free model gets wrong.

Reference per scene: q_max = ``ref_q`` (10 in the full mode), step h_max/2^``ref_level``
(h_max = max_stable_step of the scene, here limited by the flow, 0.2/max(s, omega)), N_ref
realisations. Its own errors are stated in the output: the statistical error sigma_ref, the
step error (weak order 1: |x(2 h_ref) - x(h_ref)| at q_ref, from the grid) and the truncation
error (|x(q_ref - 2) - x(q_ref)| at the finest grid step).

Run length: the same for every setting, in units of the reduced models' time
tau = S Lambda / (2 omega) (3.74 t_kappa for all three scenes: at fixed Delta and S it does not
depend on omega/s): a transient of ``transient_tau`` tau is discarded and statistics are taken
over ``stretch_tau`` tau; the flow periods 2 pi/omega this spans are printed.

Usage::

    python studies/accuracy_cost.py --quick      # reduced grid, a few minutes on 2 cores
    python studies/accuracy_cost.py              # full grid (q_max 2..10, reference q_max = 10)

Writes ``accuracy_cost.md``, ``accuracy_cost.png`` and ``accuracy_cost.csv`` (raw settings)
plus ``accuracy_cost_scan.csv`` (the regime scan) to ``--out`` (default studies/results).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from codegen.emit import emit  # noqa: E402
from codegen.keys import TruncationKey  # noqa: E402
from codegen.runtime_loader import load_kernel  # noqa: E402
from harmonicvesicle.integrators import (FlowProtocol, integrate_deterministic, max_stable_step,  # noqa: E402
                                         simulate_ensemble)
from harmonicvesicle.observe import TR, TT, TU, regime_from_inclination, section_observables  # noqa: E402
from harmonicvesicle.spectral import problem_from_kernel, sphere_state  # noqa: E402

EXCESS_AREA = 0.64
VISCOSITY_CONTRAST = 1.0
THERMAL = 1.0 / 25.0          # kT / kappa
Q_OBS = 5
SPECTRUM_Q = (2, 3, 4, 5)
REGIME_NAMES = {-1: "undetermined", TT: "TT", TR: "TR", TU: "TU"}
QUANTITIES = ("mean_theta", "rms_theta", "mean_A3", "spectrum")
QUANTITY_LABELS = {"mean_theta": "mean theta", "rms_theta": "rms theta", "mean_A3": "mean A_3",
                   "spectrum": "fluctuation spectrum q=2..5"}
# scenes: (S, omega/s), chosen from the q_max = 4 scan (see the report)
SCENES = {"TT": (10.0, 1.0), "TR": (10.0, 2.5), "TU": (10.0, 4.0)}
SCAN_S = (3.0, 10.0, 30.0)
SCAN_RATIO = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0)


@dataclass(frozen=True)
class Config:
    name: str
    q_list: tuple
    levels: dict           # q_max -> step levels: step = h_max(q_max) / 2**level
    ensembles: tuple       # ensemble sizes reported (n <= n_grid)
    n_grid: int            # realisations run per stochastic setting
    ref_q: int
    ref_level: int
    n_ref: int
    transient_tau: float
    stretch_tau: float
    lawson_q: tuple
    rec_dt: float = 0.05   # recording interval (t_kappa), or the step if larger
    scan: bool = True
    scan_tau: float = 20.0


FULL = Config("full", (2, 3, 4, 6, 8, 10),
              {2: (0, 1, 2, 3, 4), 3: (0, 1, 2, 3, 4), 4: (0, 1, 2, 3, 4), 6: (0, 1, 2, 3), 8: (0, 1, 2), 10: (0, 1)},
              (1, 2, 4, 8), 8, 10, 1, 12, 3.0, 12.0, (2, 3, 4, 6, 8, 10))
# the grid run for the committed results: FULL did not fit in 30 min wall on the shared 2-core machine
REDUCED = Config("reduced", (2, 3, 4, 6, 8, 10),
                 {2: (0, 1, 2, 3, 4), 3: (0, 1, 2, 3, 4), 4: (0, 1, 2, 3, 4), 6: (0, 1, 2, 3), 8: (0, 1), 10: (0,)},
                 (1, 2, 4, 8), 8, 10, 1, 8, 3.0, 12.0, (2, 3, 4, 6, 8, 10))
QUICK = Config("quick", (2, 3, 4, 6), {2: (0, 1, 2, 3), 3: (0, 1, 2, 3), 4: (0, 1, 2, 3), 6: (0, 1, 2)},
               (1, 2, 4), 4, 6, 2, 8, 2.0, 8.0, (2, 4, 6), scan_tau=12.0)
# validity bound of the runs (max |r/r0 - 1 - u_00|); the library default 0.5 stops most TR and TU
# realisations at q_max >= 6 within the run at this excess area (see the report), so the study raises it
MAX_DEFORMATION = 0.75


# ------------------------------------------------------------------ scene and groups
def strain_from_S(S: float) -> float:
    """s (1/t_kappa) from S = 14 pi s / (3 sqrt3 Delta)."""
    return S * 3.0 * math.sqrt(3.0) * EXCESS_AREA / (14.0 * math.pi)


def Lambda_of(ratio: float) -> float:
    lam = VISCOSITY_CONTRAST
    return (23 * lam + 32) / (8 * math.sqrt(30 * math.pi)) * ratio * math.sqrt(EXCESS_AREA)


def tau_of(S: float, ratio: float) -> float:
    """tau = S Lambda / (2 omega) in t_kappa."""
    return S * Lambda_of(ratio) / (2.0 * ratio * strain_from_S(S))


_KERNELS: dict = {}


def problem(q: int, cache: str):
    if q not in _KERNELS:
        _KERNELS[q] = load_kernel(emit(TruncationKey(q), cache))
    return problem_from_kernel(_KERNELS[q], viscosity_contrast=VISCOSITY_CONTRAST, thermal=THERMAL,
                               excess_area=EXCESS_AREA)


# ------------------------------------------------------------------ one run -> per-realisation statistics
def statistics(P, U, t, t_transient):
    """Per-realisation statistics of the stretch t > t_transient; U (n_real, n_rec, n_modes)."""
    keep = t > t_transient + 1e-12
    ob = section_observables(P.modes, U[:, keep], 1.0, Q_OBS)
    th = ob.theta
    A = ob.amplitudes
    fl = np.mean((A - A.mean(axis=1, keepdims=True)) ** 2, axis=1)
    return {"mean_theta": th.mean(axis=1), "rms_theta": th.std(axis=1), "mean_A3": A[:, :, 3].mean(axis=1),
            "spectrum": fl[:, list(SPECTRUM_Q)], "mean_A2": A[:, :, 2].mean(axis=1),
            "regime": regime_from_inclination(th, axis=-1)}


def run_stochastic(P, S, ratio, h, n_real, seed, cfg, warm=True):
    s = strain_from_S(S)
    w = ratio * s
    tau = tau_of(S, ratio)
    T = (cfg.transient_tau + cfg.stretch_tau) * tau
    n_steps = max(1, int(round(T / h)))
    rec = max(1, int(round(cfg.rec_dt / h)))
    n_steps = max(rec, (n_steps // rec) * rec)
    u0 = np.tile(sphere_state(P), (n_real, 1))
    flow = FlowProtocol.constant(s, w)
    if warm:   # compilation / cache loading outside the timing
        simulate_ensemble(P, u0[:1], t_end=4 * h, step=h, flow=flow, seed=seed + 99991)
    c0 = time.process_time()
    w0 = time.perf_counter()
    r = simulate_ensemble(P, u0, t_end=n_steps * h, step=h, record_every=rec, flow=flow, seed=seed,
                          max_deformation=MAX_DEFORMATION)
    cpu = time.process_time() - c0
    wall = time.perf_counter() - w0
    ok = r.status[:, 0] == 0
    out = {"cpu": cpu, "wall": wall, "n_ok": int(ok.sum()), "n_real": n_real, "messages": r.messages,
           "steps": n_steps}
    if ok.sum() >= 2:
        out.update(statistics(P, r.u[ok], r.t, cfg.transient_tau * tau))
    return out


def run_lawson(P, S, ratio, cfg, rtol=1e-6):
    s = strain_from_S(S)
    w = ratio * s
    tau = tau_of(S, ratio)
    T = (cfg.transient_tau + cfg.stretch_tau) * tau
    n = int(round(T / cfg.rec_dt))
    t_out = cfg.rec_dt * (np.arange(n) + 1)
    u0 = sphere_state(P)
    flow = FlowProtocol.constant(s, w)
    integrate_deterministic(P, u0, t_out[:2], flow=flow, rtol=rtol, max_deformation=MAX_DEFORMATION)
    c0 = time.process_time()
    u, sig, status, counters = integrate_deterministic(P, u0, t_out, flow=flow, rtol=rtol,
                                                       max_deformation=MAX_DEFORMATION)
    cpu = time.process_time() - c0
    out = {"cpu": cpu, "n_ok": int(status[0] == 0), "n_real": 1, "steps": int(counters[0]),
           "messages": [] if status[0] == 0 else [f"lawson status {status}"]}
    if status[0] == 0:
        st = statistics(P, u[None], t_out, cfg.transient_tau * tau)
        out.update(st)
    return out


# ------------------------------------------------------------------ errors
def reference_values(ref):
    """(x_ref, sigma_ref) per quantity (spectrum: arrays over q)."""
    n = ref["n_ok"]
    vals = {}
    for q in QUANTITIES:
        x = ref[q]
        vals[q] = (x.mean(axis=0), x.std(axis=0, ddof=1) / math.sqrt(n))
    return vals


def scale_of(qty, refv):
    x, _ = refv[qty]
    if qty == "mean_theta":
        return max(abs(float(x)), float(refv["rms_theta"][0]))
    return np.abs(x)


def errors(run, refv, n, deterministic=False):
    """Expected relative rms error of one run with n realisations, its bias and statistical parts."""
    res = {}
    N = run["n_ok"]
    for qty in QUANTITIES:
        xr, sr = refv[qty]
        sc = scale_of(qty, refv)
        x = run[qty]
        xb = x.mean(axis=0)
        s2 = np.zeros_like(xb) if deterministic or N < 2 else x.var(axis=0, ddof=1)
        raw2 = (xb - xr) ** 2
        b2 = np.maximum(0.0, raw2 - s2 / max(N, 1) - sr ** 2)
        e2 = (b2 + s2 / n) / sc ** 2
        floor = 2.0 * np.sqrt(np.mean((s2 / max(N, 1) + sr ** 2) / sc ** 2))
        res[qty] = (float(np.sqrt(np.mean(e2))), float(np.sqrt(np.mean(b2 / sc ** 2))),
                    float(np.sqrt(np.mean(s2 / n / sc ** 2))), float(np.sqrt(np.mean(raw2 / sc ** 2))),
                    float(floor))
    return res


def pareto(points):
    """Indices of the lower-left envelope of (cpu, err) points."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    best = math.inf
    out = []
    for i in order:
        if points[i][1] < best:
            best = points[i][1]
            out.append(i)
    return out


# ------------------------------------------------------------------ the study
def regime_scan(cfg, cache, log):
    P = problem(4, cache)
    rows = []
    for S in SCAN_S:
        for ratio in SCAN_RATIO:
            s = strain_from_S(S)
            tau = tau_of(S, ratio)
            h = min(0.01, max_stable_step(P, s, ratio * s) / 4)
            c2 = Config("scan", (4,), (0,), (1,), 4, 4, 0, 4, 4.0, cfg.scan_tau, (), rec_dt=cfg.rec_dt)
            r = run_stochastic(P, S, ratio, h, 4, 1000 + len(rows), c2)
            if r["n_ok"] >= 2:
                regs = [REGIME_NAMES[int(g)] for g in r["regime"]]
                row = dict(S=S, omega_over_s=ratio, Lambda=Lambda_of(ratio), step=h,
                           mean_theta=float(r["mean_theta"].mean()), rms_theta=float(r["rms_theta"].mean()),
                           mean_A3=float(r["mean_A3"].mean()), regimes="/".join(regs),
                           regime=max(set(regs), key=regs.count))
            else:
                row = dict(S=S, omega_over_s=ratio, Lambda=Lambda_of(ratio), step=h, mean_theta=math.nan,
                           rms_theta=math.nan, mean_A3=math.nan, regimes="failed", regime="failed")
            rows.append(row)
            log(f"scan S={S:g} w/s={ratio:g} Lambda={row['Lambda']:.3f}: {row['regimes']} "
                f"<theta>={row['mean_theta']:.3f} rms={row['rms_theta']:.3f}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small grid (about a minute on 2 cores)")
    ap.add_argument("--reduced", action="store_true",
                    help="the full q_max range with fewer steps at q_max 8, 10 and N_ref = 8 (about 12 min)")
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    ap.add_argument("--kernels", default=None, help="kernel cache directory (default: codegen's)")
    ap.add_argument("--no-scan", action="store_true")
    ap.add_argument("--seed", type=int, default=20240)
    ap.add_argument("--replot", action="store_true", help="only redraw the figure from the CSV in --out")
    args = ap.parse_args(argv)
    if args.replot:
        replot(args.out)
        return
    cfg = QUICK if args.quick else (REDUCED if args.reduced else FULL)
    if args.no_scan:
        cfg = Config(**{**cfg.__dict__, "scan": False})
    os.makedirs(args.out, exist_ok=True)
    t_start = time.perf_counter()
    c_start = time.process_time()

    def log(msg):
        print(f"[{time.perf_counter() - t_start:7.1f}s] {msg}", flush=True)

    scan = regime_scan(cfg, args.kernels, log) if cfg.scan else []
    rows = []           # one per (scene, setting, ensemble size)
    summary = {}
    seed = args.seed
    for scene, (S, ratio) in SCENES.items():
        s = strain_from_S(S)
        w = ratio * s
        tau = tau_of(S, ratio)
        Pref = problem(cfg.ref_q, args.kernels)
        h_maxes = {q: max_stable_step(problem(q, args.kernels), s, w) for q in cfg.q_list}
        h_max = max_stable_step(Pref, s, w)
        log(f"  h_max per q_max: " + ", ".join(f"{q}: {h:.4g}" for q, h in h_maxes.items()))
        log(f"scene {scene}: S={S:g}, omega/s={ratio:g}, Lambda={Lambda_of(ratio):.3f}, s={s:.4f}, omega={w:.4f} "
            f"(1/t_kappa), tau={tau:.3f}, h_max={h_max:.4g}, stretch {cfg.stretch_tau:g} tau = "
            f"{cfg.stretch_tau * tau * w / (2 * math.pi):.1f} flow periods")
        seed += 1000
        ref = run_stochastic(Pref, S, ratio, h_max / 2 ** cfg.ref_level, cfg.n_ref, seed, cfg)
        if ref["n_ok"] < 2:
            raise RuntimeError(f"reference of {scene} failed: {ref['messages'][:3]}")
        refv = reference_values(ref)
        regs = [REGIME_NAMES[int(g)] for g in ref["regime"]]
        log(f"  reference q={cfg.ref_q} h={h_max / 2 ** cfg.ref_level:.4g} N={ref['n_ok']}/{cfg.n_ref}: "
            f"cpu {ref['cpu']:.1f}s; regimes {'/'.join(regs)}; <theta>={refv['mean_theta'][0]:.4f}"
            f"+-{refv['mean_theta'][1]:.4f}, rms={refv['rms_theta'][0]:.4f}+-{refv['rms_theta'][1]:.4f}, "
            f"A3={refv['mean_A3'][0]:.5f}+-{refv['mean_A3'][1]:.5f}")
        runs = {}
        for q in cfg.q_list:
            P = problem(q, args.kernels)
            for lev in cfg.levels[q]:
                h = h_maxes[q] / 2 ** lev
                seed += 1
                r = run_stochastic(P, S, ratio, h, cfg.n_grid, seed, cfg)
                runs[(q, lev)] = r
                line = f"  exp_euler q={q:2d} h={h:.4g}: cpu {r['cpu']:.2f}s ok {r['n_ok']}/{cfg.n_grid}"
                if r["n_ok"] == cfg.n_grid:
                    e = errors(r, refv, cfg.n_grid)
                    line += " err(N) " + " ".join(f"{k}={v[0]:.3g}" for k, v in e.items())
                else:
                    line += " " + "; ".join(r["messages"][:1])
                log(line)
                for n in cfg.ensembles:
                    row = dict(scene=scene, method="exp_euler", q_max=q, step=h, step_level=lev, ensemble=n,
                               cpu_s=r["cpu"] * n / cfg.n_grid, n_ok=r["n_ok"], n_run=cfg.n_grid,
                               steps=r["steps"])
                    if r["n_ok"] == cfg.n_grid:
                        for k, v in errors(r, refv, n).items():
                            row.update({f"err_{k}": v[0], f"bias_{k}": v[1], f"stat_{k}": v[2], f"raw_{k}": v[3],
                                        f"floor_{k}": v[4]})
                        for k in ("mean_theta", "rms_theta", "mean_A3"):
                            row[f"value_{k}"] = float(r[k].mean())
                    rows.append(row)
        lawson = {}
        for q in cfg.lawson_q:
            P = problem(q, args.kernels)
            r = run_lawson(P, S, ratio, cfg)
            lawson[q] = r
            row = dict(scene=scene, method="lawson_dp5", q_max=q, step=math.nan, step_level=-1, ensemble=1,
                       cpu_s=r["cpu"], n_ok=r["n_ok"], n_run=1, steps=r["steps"])
            line = f"  lawson_dp5 q={q:2d}: cpu {r['cpu']:.3f}s steps {r['steps']}"
            if r["n_ok"]:
                e = errors(r, refv, 1, deterministic=True)
                for k, v in e.items():
                    row.update({f"err_{k}": v[0], f"bias_{k}": v[1], f"stat_{k}": v[2], f"raw_{k}": v[3],
                                f"floor_{k}": v[4]})
                for k in ("mean_theta", "rms_theta", "mean_A3"):
                    row[f"value_{k}"] = float(r[k].mean())
                line += (f" regime {REGIME_NAMES[int(r['regime'][0])]} <theta>={r['mean_theta'][0]:.4f} "
                         f"rms={r['rms_theta'][0]:.4f} A3={r['mean_A3'][0]:.5f} err " +
                         " ".join(f"{k}={v[0]:.3g}" for k, v in e.items()))
            else:
                line += " " + "; ".join(r["messages"])
            log(line)
            rows.append(row)
        # the reference's own errors: step (x(2 h_ref) at q_ref vs ref) and truncation (q_ref-2 vs q_ref)
        own = {}
        q_lo = max(q for q in cfg.q_list if q < cfg.ref_q)
        for qty in QUANTITIES:
            sc = scale_of(qty, refv)
            xr, sr = refv[qty]
            d = {"stat": float(np.sqrt(np.mean((sr / sc) ** 2)))}
            r2 = runs.get((cfg.ref_q, cfg.ref_level - 1))
            if r2 is not None and r2["n_ok"] >= 2:
                d["step"] = float(np.sqrt(np.mean(((r2[qty].mean(axis=0) - xr) / sc) ** 2)))
                d["step_noise"] = float(np.sqrt(np.mean((r2[qty].var(axis=0, ddof=1) / r2["n_ok"] + sr ** 2)
                                                        / sc ** 2)))
            ra = runs.get((q_lo, max(cfg.levels[q_lo])))
            if ra is not None and ra["n_ok"] >= 2:
                d["trunc"] = float(np.sqrt(np.mean(((ra[qty].mean(axis=0) - xr) / sc) ** 2)))
                d["trunc_noise"] = float(np.sqrt(np.mean((ra[qty].var(axis=0, ddof=1) / ra["n_ok"] + sr ** 2)
                                                         / sc ** 2)))
            own[qty] = d
        summary[scene] = dict(S=S, ratio=ratio, Lambda=Lambda_of(ratio), s=s, w=w, tau=tau, h_max=h_max,
                              h_maxes=h_maxes,
                              ref=ref, refv=refv, regimes=regs, own=own, q_lo=q_lo, lawson=lawson,
                              h_ref=h_max / 2 ** cfg.ref_level)
    write_outputs(cfg, args, rows, summary, scan, time.perf_counter() - t_start, time.process_time() - c_start)
    log("done")


# ------------------------------------------------------------------ outputs
def _sha(rel):
    import hashlib
    try:
        with open(os.path.join(os.path.dirname(HERE), rel), "rb") as f:
            return hashlib.sha1(f.read()).hexdigest()[:10]
    except OSError:
        return "?"


def _fmt_setting(r):
    if r["method"] == "lawson_dp5":
        return f"lawson_dp5 (no noise), q_max={r['q_max']}"
    return f"exp_euler q_max={r['q_max']}, h={r['step']:.3g}, n={r['ensemble']}"


def cheapest(rows, scene, qty, target):
    ok = [r for r in rows if r["scene"] == scene and math.isfinite(r.get(f"err_{qty}", math.nan))
          and r[f"err_{qty}"] <= target and r[f"floor_{qty}"] <= target]
    return min(ok, key=lambda r: r["cpu_s"]) if ok else None


def write_outputs(cfg, args, rows, summary, scan, wall, cpu):
    keys = ["scene", "method", "q_max", "step", "step_level", "ensemble", "cpu_s", "n_ok", "n_run", "steps"]
    for q in QUANTITIES:
        keys += [f"err_{q}", f"bias_{q}", f"stat_{q}", f"raw_{q}", f"floor_{q}"]
    keys += ["value_mean_theta", "value_rms_theta", "value_mean_A3"]
    with open(os.path.join(args.out, "accuracy_cost.csv"), "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=keys, restval="")
        wr.writeheader()
        for r in rows:
            wr.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items() if k in keys})
    if scan:
        with open(os.path.join(args.out, "accuracy_cost_scan.csv"), "w", newline="") as f:
            wr = csv.DictWriter(f, fieldnames=list(scan[0].keys()))
            wr.writeheader()
            for r in scan:
                wr.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    plot(rows, list(summary), f"Accuracy vs cost, Delta = {EXCESS_AREA}, lambda = 1, kT/kappa = {THERMAL:g} ({cfg.name})",
         os.path.join(args.out, "accuracy_cost.png"))
    L = []
    w = L.append
    w(f"# What accuracy costs in time ({cfg.name} mode)\n")
    w(f"Generated by `python studies/accuracy_cost.py{'' if cfg.name == 'full' else ' --' + cfg.name}` "
      f"(wall {wall / 60:.1f} min, CPU {cpu / 60:.1f} min of this process on a shared 2-core machine). "
      f"Delta = {EXCESS_AREA}, lambda = {VISCOSITY_CONTRAST:g}, kT/kappa = {THERMAL:g}; times in "
      "t_kappa = eta r0^3/kappa. Method and error definitions: the docstring of the script.\n")
    w(f"Grid: exp_euler with q_max in {list(cfg.q_list)}, step h_max(q_max)/2^k with k per q_max "
      f"{ {q: list(v) for q, v in cfg.levels.items()} } (h_max = max_stable_step of the scene and truncation), "
      f"ensembles {list(cfg.ensembles)} (from {cfg.n_grid} realisations run per setting); lawson_dp5 (noise-free, "
      f"rtol 1e-6) at q_max in {list(cfg.lawson_q)}. Run length: {cfg.transient_tau:g} tau discarded + "
      f"{cfg.stretch_tau:g} tau of statistics, tau = S Lambda/(2 omega). CPU time = time.process_time of "
      "the integration only (compilation and observers excluded); an ensemble of n costs n times the "
      f"per-realisation CPU time. Validity bound max_deformation = {MAX_DEFORMATION} (library default 0.5). "
      f"Library state: harmonicvesicle/integrators.py sha1 {_sha('harmonicvesicle/integrators.py')}, "
      f"spectral.py {_sha('harmonicvesicle/spectral.py')}, observe.py {_sha('harmonicvesicle/observe.py')} "
      "(the working tree when this ran).\n")
    if scan:
        w("## Regime scan at q_max = 4 (4 realisations each, regime rule on theta of the section)\n")
        w("| S | omega/s | Lambda | regimes of the realisations | <theta> | rms theta | <A_3> |")
        w("|---|---|---|---|---|---|---|")
        for r in scan:
            w(f"| {r['S']:g} | {r['omega_over_s']:g} | {r['Lambda']:.3f} | {r['regimes']} | "
              f"{r['mean_theta']:.3f} | {r['rms_theta']:.3f} | {r['mean_A3']:.4f} |")
        w("")
    w("## Scenes and references\n")
    w(f"| scene | S | omega/s | Lambda | s, omega (1/t_kappa) | tau | h_max(q_max) | reference | regimes of the "
      f"reference realisations | <theta> | rms theta | <A_3> | a_q^2, q=2..5 |")
    w("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for sc, d in summary.items():
        rv = d["refv"]
        w(f"| {sc} | {d['S']:g} | {d['ratio']:g} | {d['Lambda']:.3f} | {d['s']:.4f}, {d['w']:.4f} | {d['tau']:.3f} "
          f"| " + ", ".join(f"{q}: {h:.3g}" for q, h in d['h_maxes'].items()) + f" | q_max={cfg.ref_q}, h={d['h_ref']:.4g}, N={d['ref']['n_ok']}, "
          f"cpu {d['ref']['cpu']:.0f} s | {'/'.join(d['regimes'])} | {rv['mean_theta'][0]:.4f} +- "
          f"{rv['mean_theta'][1]:.4f} | {rv['rms_theta'][0]:.4f} +- {rv['rms_theta'][1]:.4f} | "
          f"{rv['mean_A3'][0]:.3e} +- {rv['mean_A3'][1]:.1e} | "
          + ", ".join(f"{x:.2e}" for x in rv['spectrum'][0]) + " |")
    w("")
    w("The reference's own relative errors: statistical (sigma_ref/scale); step (|x(2 h_ref) - x(h_ref)| at "
      f"q_max = {cfg.ref_q}, +- its noise); truncation (|x(q_max-2) - x(q_max)| at the finest grid step, "
      "+- its noise).\n")
    w("| scene | quantity | statistical | step (2h vs h) | truncation |")
    w("|---|---|---|---|---|")
    for sc, d in summary.items():
        for qty in QUANTITIES:
            o = d["own"][qty]
            st = f"{o['step']:.2%} +- {o['step_noise']:.2%}" if "step" in o else "-"
            tr = f"{o['trunc']:.2%} +- {o['trunc_noise']:.2%} (q {d['q_lo']} vs {cfg.ref_q})" if "trunc" in o else "-"
            w(f"| {sc} | {QUANTITY_LABELS[qty]} | {o['stat']:.2%} | {st} | {tr} |")
    w("")
    w("## Cheapest settings reaching 5% and 1%\n")
    w("Expected relative rms error of one run (bias and sampling error of its ensemble). A setting counts "
      "only if also its resolution floor 2 sqrt(s^2/N + sigma_ref^2)/scale (the smallest bias this comparison "
      "can detect) is below the target; (*) marks targets below twice the reference's own statistical "
      "error.\n")
    w("| scene | quantity | <= 5%: setting | CPU s | error | <= 1%: setting | CPU s | error |")
    w("|---|---|---|---|---|---|---|---|")
    for sc, d in summary.items():
        for qty in QUANTITIES:
            cells = []
            for target in (0.05, 0.01):
                r = cheapest(rows, sc, qty, target)
                flag = " (*)" if d["own"][qty]["stat"] > target / 2 else ""
                if r is None:
                    cells.append(f"not reached{flag} | - | -")
                else:
                    cells.append(f"{_fmt_setting(r)}{flag} | {r['cpu_s']:.3g} | {r[f'err_{qty}']:.2%}")
            w(f"| {sc} | {QUANTITY_LABELS[qty]} | " + " | ".join(cells) + " |")
    w("")
    w("## What the noise-free method (lawson_dp5) gets\n")
    w("| scene | q_max | CPU s | regime | <theta> | rms theta | <A_3> | err mean theta | err rms theta | "
      "err A_3 | err spectrum |")
    w("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["method"] == "lawson_dp5":
            d = summary[r["scene"]]["lawson"][r["q_max"]]
            if not d["n_ok"]:
                w(f"| {r['scene']} | {r['q_max']} | {r['cpu_s']:.3g} | failed | | | | | | | |")
                continue
            w(f"| {r['scene']} | {r['q_max']} | {r['cpu_s']:.3g} | {REGIME_NAMES[int(d['regime'][0])]} | "
              f"{r['value_mean_theta']:.4f} | {r['value_rms_theta']:.4f} | {r['value_mean_A3']:.3e} | "
              f"{r['err_mean_theta']:.1%} | {r['err_rms_theta']:.1%} | {r['err_mean_A3']:.1%} | "
              f"{r['err_spectrum']:.1%} |")
    w("")
    w("## Error of every stochastic setting at the largest ensemble\n")
    nmax = max(cfg.ensembles)
    w(f"Ensemble n = {nmax}; errors as above (bias part in brackets); failed = a realisation stopped.\n")
    w("| scene | q_max | step | CPU s | mean theta | rms theta | mean A_3 | spectrum |")
    w("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["method"] != "exp_euler" or r["ensemble"] != nmax:
            continue
        if "err_mean_theta" not in r:
            w(f"| {r['scene']} | {r['q_max']} | {r['step']:.4g} | {r['cpu_s']:.3g} | failed ({r['n_ok']}/"
              f"{r['n_run']} ok) | | | |")
            continue
        w(f"| {r['scene']} | {r['q_max']} | {r['step']:.4g} | {r['cpu_s']:.3g} | " +
          " | ".join(f"{r[f'err_{q}']:.1%} ({r[f'bias_{q}']:.1%})" for q in QUANTITIES) + " |")
    w("")
    w("Figure: `accuracy_cost.png` (error against CPU time, one panel per quantity, colours per scene; "
      "dots all settings, lines the Pareto fronts, stars lawson_dp5; each error drawn as max(error, "
      "resolution floor)). Raw results: `accuracy_cost.csv`.\n")
    with open(os.path.join(args.out, "accuracy_cost.md"), "w") as f:
        f.write("\n".join(L))


def plot(rows, scenes, title, path):
    """Error against CPU time, one panel per quantity, colours per scene.

    Plotted error: max(error, resolution floor) -- a bias below the floor cannot be told from zero by
    this comparison, so no point is drawn below what it can resolve (the table uses the same rule)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colours = {"TT": "tab:blue", "TR": "tab:orange", "TU": "tab:green"}

    def eff(r, qty):
        return max(float(r[f"err_{qty}"]), float(r[f"floor_{qty}"]), 1e-5)

    def good(r, qty):
        return math.isfinite(float(r.get(f"err_{qty}", math.nan) if r.get(f"err_{qty}", "") != "" else math.nan))

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    for ax, qty in zip(axes.ravel(), QUANTITIES):
        for sc in scenes:
            pts = [r for r in rows if r["scene"] == sc and r["method"] == "exp_euler" and good(r, qty)]
            if pts:
                qs = np.array([float(r["q_max"]) for r in pts])
                ax.scatter([float(r["cpu_s"]) for r in pts], [eff(r, qty) for r in pts], s=6 + 3 * qs,
                           color=colours[sc], alpha=0.25, lw=0)
            allp = [r for r in rows if r["scene"] == sc and good(r, qty)]
            if allp:
                idx = pareto([(float(r["cpu_s"]), eff(r, qty)) for r in allp])
                ax.step([float(allp[i]["cpu_s"]) for i in idx], [eff(allp[i], qty) for i in idx], where="post",
                        color=colours[sc], lw=1.8, label=f"{sc} Pareto front")
            lw_ = [r for r in rows if r["scene"] == sc and r["method"] == "lawson_dp5" and good(r, qty)]
            if lw_:
                ax.scatter([float(r["cpu_s"]) for r in lw_], [eff(r, qty) for r in lw_], marker="*", s=70,
                           color=colours[sc], edgecolor="k", lw=0.5)
        for tgt in (0.05, 0.01):
            ax.axhline(tgt, color="grey", ls="--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("CPU time of the integration (s)")
        ax.set_ylabel("relative error (rms, incl. sampling)")
        ax.set_title(QUANTITY_LABELS[qty])
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title + "; dots: exp_euler (size ~ q_max), stars: lawson_dp5 (no noise); "
                 "error shown as max(error, resolution floor)", fontsize=9)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def replot(out):
    """Redraw the figure from the CSV of a finished run."""
    with open(os.path.join(out, "accuracy_cost.csv")) as f:
        rows = list(csv.DictReader(f))
    scenes = [s for s in SCENES if any(r["scene"] == s for r in rows)]
    plot(rows, scenes, f"Accuracy vs cost, Delta = {EXCESS_AREA}, lambda = 1, kT/kappa = {THERMAL:g}",
         os.path.join(out, "accuracy_cost.png"))


if __name__ == "__main__":
    main()
