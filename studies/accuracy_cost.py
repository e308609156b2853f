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

Errors include the sampling error. Common random numbers: each scene draws, per realisation of the
reference, independent standard normals for every fine step h_b (the reference step) and every mode
of q_max = ``ref_q``; every stochastic setting (q_max, step h_b 2^m) runs its N = ``n_grid``
realisations on the first N of these Brownian paths (per mode of its truncation, the sums of 2^m
consecutive fine normals over sqrt(2^m), fed through ``simulate_ensemble(noise=...)``). Each
setting's noise is still i.i.d. standard normal, so its law is untouched and no estimate is biased;
what changes is the variance of the bias estimates, which come from paired differences
d_i = x_i - x_ref,i of the per-realisation values (time averages over the stretch). For an
ensemble of n realisations we report the expected root-mean-square error of one such run,

    err(n)^2 = bias^2 + s^2/n,   bias^2 = max(0, dbar^2 - var(d)/N),

(s the setting's own per-realisation spread; the subtraction makes bias^2 unbiased for the noise of
dbar), for the measured n <= N and, extrapolated with the measured s, for N < n <= ``max_ensemble``
(marked +). A setting counts towards a target only if its resolution floor 2 sd(dbar) is below it.
The CPU time of an ensemble of n is n times the measured CPU time per realisation (realisations are
independent; measuring them together avoids timing idle threads), plus the library's cost of drawing
the normals (measured per normal), which a run fed with the bank does not pay. The deterministic
``lawson_dp5`` (no noise, one trajectory, rtol 1e-6) is the other method: its error is a pure bias
(no sampling error, noise of the estimate sigma_ref = s_ref/sqrt(N_ref)), what the noise-free model
gets wrong.

Reference per scene: q_max = ``ref_q`` (10 in the full mode), step h_b = h_max/2^``ref_level``
(h_max = max_stable_step of the scene, here limited by the flow, 0.2/max(s, omega)), N_ref
realisations. Its own errors are stated in the output, all paired: the step error (weak order 1:
x(2 h_b) - x(h_b) at q_ref), the truncation (x(q_ref - 2) - x(q_ref), both at 2 h_b) and a
geometric extrapolation of that truncation to q_ref itself; and the statistical error sigma_ref of
its values. The report also gives, from the measured spreads, the N an independent and a paired
design need to resolve 5% and 1%.

Run length: the same for every setting, in units of the reduced models' time
tau = S Lambda / (2 omega) (3.74 t_kappa for all three scenes: at fixed Delta and S it does not
depend on omega/s): a transient of ``transient_tau`` tau is discarded and statistics are taken
over ``stretch_tau`` tau; the flow periods 2 pi/omega this spans are printed.

Usage::

    python studies/accuracy_cost.py --quick      # q_max 2..6, reference q_max = 6, N = 8: about a minute
    python studies/accuracy_cost.py --reduced    # full q_max range, N = N_ref = 16: about 10 min
    nice -n 19 python studies/accuracy_cost.py   # full: N = N_ref = 32 (the committed results, ~20 min)

Writes ``accuracy_cost.md``, ``accuracy_cost.png`` and ``accuracy_cost.csv`` (raw settings)
plus ``accuracy_cost_scan.csv`` (the regime scan) to ``--out`` (default studies/results).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time
from dataclasses import dataclass

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from codegen.emit import emit  # noqa: E402
from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.kernels.loader import load_kernel  # noqa: E402
from harmonicvesicle.solvers import (DEFAULT_MAX_DEFORMATION, FlowProtocol, integrate_deterministic,  # noqa: E402
                                     max_stable_step, simulate_ensemble)
from harmonicvesicle.observe.section import TR, TT, TU, regime_from_inclination, section_observables  # noqa: E402
from harmonicvesicle.model.spectral import problem_from_kernel, sphere_state  # noqa: E402

EXCESS_AREA = 0.64
VISCOSITY_CONTRAST = 1.0
THERMAL = 1.0 / 25.0          # kT / kappa
Q_OBS = 5
SPECTRUM_Q = (2, 3, 4, 5)
REGIME_NAMES = {-1: "undetermined", TT: "TT", TR: "TR", TU: "TU"}
SCHEME = ["exp_heun"]          # set from --scheme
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
    levels: dict           # q_max -> number of steps run: h_b 2^m for m = m_max(q), m_max(q) - 1, ... (>= 0)
    ensembles: tuple       # ensemble sizes reported from the measured realisations (n <= n_grid)
    n_grid: int            # realisations run per stochastic setting (paired with the first n_grid of the reference)
    ref_q: int
    ref_level: int         # reference step h_b = h_max(ref_q) / 2^ref_level
    n_ref: int
    transient_tau: float
    stretch_tau: float
    lawson_q: tuple
    rec_dt: float = 0.05   # recording interval (t_kappa): h_b 2^r nearest to it, or the step if larger
    scan: bool = True
    scan_tau: float = 20.0
    max_ensemble: int = 1024   # ensembles n_grid < n <= max_ensemble: extrapolated (bias + s^2/n, measured s)


# the grid run for the committed results (about 20 min wall on the shared 2-core machine)
FULL = Config("full", (2, 3, 4, 6, 8, 10), {2: 5, 3: 5, 4: 5, 6: 4, 8: 2, 10: 1},
              (1, 2, 4, 8, 16, 32), 32, 10, 1, 32, 3.0, 12.0, (2, 3, 4, 6, 8, 10))
# half the realisations (about 10 min)
REDUCED = Config("reduced", (2, 3, 4, 6, 8, 10), {2: 5, 3: 5, 4: 5, 6: 4, 8: 2, 10: 1},
                 (1, 2, 4, 8, 16), 16, 10, 1, 16, 3.0, 12.0, (2, 3, 4, 6, 8, 10))
QUICK = Config("quick", (2, 3, 4, 6), {2: 4, 3: 4, 4: 4, 6: 2},
               (1, 2, 4, 8), 8, 6, 2, 8, 2.0, 8.0, (2, 4, 6), scan_tau=12.0, max_ensemble=256)
# validity bound of the runs (max |r/r0 - 1 - u_00|): the library default
MAX_DEFORMATION = DEFAULT_MAX_DEFORMATION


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


def run_seeded(P, S, ratio, h, n_real, seed, cfg, warm=True):
    """Independent realisations from the library's own generators (the regime scan)."""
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
        simulate_ensemble(P, u0[:1], t_end=4 * h, step=h, flow=flow, seed=seed + 99991, scheme=SCHEME[0])
    c0 = time.process_time()
    w0 = time.perf_counter()
    r = simulate_ensemble(P, u0, t_end=n_steps * h, step=h, record_every=rec, flow=flow, seed=seed, scheme=SCHEME[0],
                          max_deformation=MAX_DEFORMATION)
    cpu = time.process_time() - c0
    wall = time.perf_counter() - w0
    ok = r.status[:, 0] == 0
    out = {"cpu": cpu, "wall": wall, "n_ok": int(ok.sum()), "n_real": n_real, "messages": r.messages,
           "steps": n_steps}
    if ok.sum() >= 2:
        out.update(statistics(P, r.u[ok], r.t, cfg.transient_tau * tau))
    return out


class NoiseBank:
    """Common random numbers: the standard normals of the reference (finest step h_b, all modes of
    ref_q) for every realisation; a setting with step h_b 2^m and fewer modes gets, per mode of its
    truncation (the modes of q_max < ref_q are the first ones of ref_q, same (l, m) order), the sums
    of 2^m consecutive fine normals divided by sqrt(2^m): again independent standard normals, so each
    setting's own law is untouched, but its Brownian path is the reference's."""

    def __init__(self, seed, n_real, n_fine, n_modes):
        self.fine = np.empty((n_real, n_fine, n_modes))
        for i, ss in enumerate(np.random.SeedSequence(seed).spawn(n_real)):
            self.fine[i] = np.random.default_rng(ss).standard_normal((n_fine, n_modes))

    def at(self, m, n_modes, n_real):
        f = self.fine[:n_real, :, :n_modes]
        if m == 0:
            return np.ascontiguousarray(f)
        k = 2 ** m
        return f.reshape(n_real, f.shape[1] // k, k, n_modes).sum(axis=2) / math.sqrt(k)


def normal_cost(n_modes=117, reps=10):
    """CPU seconds per standard normal as the library draws them (one block per realisation, stacked):
    added to the timed integration of a run fed with the bank's normals."""
    gens = [np.random.default_rng(i) for i in range(4)]
    np.stack([g.standard_normal((4096, n_modes)) for g in gens])
    c0 = time.process_time()
    for _ in range(reps):
        np.stack([g.standard_normal((4096, n_modes)) for g in gens])
    return (time.process_time() - c0) / (reps * 4 * 4096 * n_modes)


def run_stochastic(P, S, ratio, h_b, m, bank, n_real, cfg, rec_pow, c_normal, warm=True):
    """n_real realisations at step h_b 2^m on the bank's Brownian paths (the first n_real)."""
    s = strain_from_S(S)
    w = ratio * s
    tau = tau_of(S, ratio)
    h = h_b * 2 ** m
    noise = bank.at(m, P.n_modes, n_real)
    n_steps = noise.shape[1]
    rec = 2 ** max(0, rec_pow - m)
    u0 = np.tile(sphere_state(P), (n_real, 1))
    flow = FlowProtocol.constant(s, w)
    if warm:   # compilation / cache loading outside the timing
        simulate_ensemble(P, u0[:1], t_end=4 * h, step=h, flow=flow, seed=12345, scheme=SCHEME[0])
    c0 = time.process_time()
    w0 = time.perf_counter()
    r = simulate_ensemble(P, u0, t_end=n_steps * h, step=h, record_every=rec, flow=flow, noise=noise, scheme=SCHEME[0],
                          max_deformation=MAX_DEFORMATION)
    cpu = time.process_time() - c0 + c_normal * noise.size
    wall = time.perf_counter() - w0
    del noise
    ok = r.status[:, 0] == 0
    out = {"cpu": cpu, "wall": wall, "n_ok": int(ok.sum()), "n_real": n_real, "messages": r.messages,
           "steps": n_steps, "ok_idx": np.flatnonzero(ok), "step": h, "m": m}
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
    r = integrate_deterministic(P, u0, t_out, flow=flow, rtol=rtol, max_deformation=MAX_DEFORMATION)
    u, status, counters = r.u[0], r.status[0], r.n_steps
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


def paired(run, ref, qty):
    """Per-realisation values of a setting and of the reference on the realisations ok in both."""
    common, ia, ib = np.intersect1d(run["ok_idx"], ref["ok_idx"], return_indices=True)
    return run[qty][ia], ref[qty][ib]


def errors(run, ref, refv, n, deterministic=False):
    """Expected relative rms error of one run with n realisations, its bias and statistical parts.

    Stochastic settings: the bias is the mean of the paired differences d_i = x_i - x_ref,i (same
    Brownian path), bias^2 = max(0, dbar^2 - var(d)/N); the sampling part s^2/n uses the setting's
    own spread s. Deterministic (lawson_dp5): dbar = x - xbar_ref, its noise sigma_ref^2.
    Returned per quantity: (err, bias, stat, raw |dbar|, floor = 2 sd(dbar), paired per-realisation sd),
    all relative to the scale, the spectrum as the rms over q."""
    res = {}
    for qty in QUANTITIES:
        xr, sr = refv[qty]
        sc = scale_of(qty, refv)
        if deterministic:
            x = run[qty]
            dbar = x.mean(axis=0) - xr
            vd = sr ** 2
            s2 = np.zeros_like(dbar)
            sd_pair = np.full_like(dbar, np.nan)
        else:
            x, y = paired(run, ref, qty)
            N = x.shape[0]
            d = x - y
            dbar = d.mean(axis=0)
            vd = d.var(axis=0, ddof=1) / N
            s2 = run[qty].var(axis=0, ddof=1)
            sd_pair = np.sqrt(vd * N)
        b2 = np.maximum(0.0, dbar ** 2 - vd)
        e2 = (b2 + s2 / n) / sc ** 2
        res[qty] = (float(np.sqrt(np.mean(e2))), float(np.sqrt(np.mean(b2 / sc ** 2))),
                    float(np.sqrt(np.mean(s2 / n / sc ** 2))), float(np.sqrt(np.mean(dbar ** 2 / sc ** 2))),
                    float(2.0 * np.sqrt(np.mean(vd / sc ** 2))), float(np.sqrt(np.mean(sd_pair ** 2 / sc ** 2))))
    return res


def diff_rel(ra, rb, qty, refv):
    """Paired relative difference x_a - x_b of two settings (rms over q for the spectrum) and its sd;
    per component (signed) for extrapolation."""
    x, y = paired(ra, rb, qty)
    sc = scale_of(qty, refv)
    d = (x - y) / sc
    dbar = d.mean(axis=0)
    sd = d.std(axis=0, ddof=1) / math.sqrt(d.shape[0])
    return float(np.sqrt(np.mean(dbar ** 2))), float(np.sqrt(np.mean(sd ** 2))), np.atleast_1d(dbar)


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
            r = run_seeded(P, S, ratio, h, 4, 1000 + len(rows), c2)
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
                    help="the full q_max range with N = N_ref = 16 (about 10 min)")
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    ap.add_argument("--kernels", default=None, help="kernel cache directory (default: codegen's)")
    ap.add_argument("--no-scan", action="store_true")
    ap.add_argument("--seed", type=int, default=20240)
    ap.add_argument("--scheme", default="exp_heun", choices=("exp_heun", "exp_euler"),
                    help="the stochastic stepper (default: the runs' default, exp_heun)")
    ap.add_argument("--replot", action="store_true", help="only redraw the figure from the CSV in --out")
    args = ap.parse_args(argv)
    SCHEME[0] = args.scheme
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
    c_normal = normal_cost()
    log(f"standard normal: {c_normal * 1e9:.2f} ns CPU each (added to the timing of runs fed with the bank)")
    ens = list(cfg.ensembles) + [2 ** k for k in range(1, 21) if cfg.n_grid < 2 ** k <= cfg.max_ensemble]

    def add_rows(scene, method, q, r, m, h_max_q, ref, refv, deterministic=False):
        for n in ([1] if deterministic else ens):
            row = dict(scene=scene, method=method, q_max=q, step=math.nan if deterministic else r["step"],
                       step_level=-1 if deterministic else m, h_over_hmax=math.nan if deterministic else
                       r["step"] / h_max_q, ensemble=n, extrapolated=int(n > cfg.n_grid and not deterministic),
                       cpu_s=r["cpu"] * n / r["n_real"], n_ok=r["n_ok"], n_run=r["n_real"], steps=r["steps"])
            if r["n_ok"] == r["n_real"]:
                for k, v in errors(r, ref, refv, n, deterministic).items():
                    row.update({f"err_{k}": v[0], f"bias_{k}": v[1], f"stat_{k}": v[2], f"raw_{k}": v[3],
                                f"floor_{k}": v[4], f"sdpair_{k}": v[5]})
                for k in ("mean_theta", "rms_theta", "mean_A3"):
                    row[f"value_{k}"] = float(r[k].mean())
            rows.append(row)

    for scene, (S, ratio) in SCENES.items():
        s = strain_from_S(S)
        w = ratio * s
        tau = tau_of(S, ratio)
        Pref = problem(cfg.ref_q, args.kernels)
        h_maxes = {q: max_stable_step(problem(q, args.kernels), s, w) for q in cfg.q_list}
        h_max = max_stable_step(Pref, s, w)
        h_b = h_max / 2 ** cfg.ref_level
        # steps h_b 2^m (nested, for the common Brownian paths); m_max(q): the largest with h <= h_max(q)
        ms = {}
        for q in cfg.q_list:
            m_top = int(math.floor(math.log2(h_maxes[q] / h_b) + 1e-9))
            lo = 1 if q == cfg.ref_q else 0
            ms[q] = [m for m in range(m_top, m_top - cfg.levels[q], -1) if m >= lo]
        m_all = max(max(v) for v in ms.values() if v)
        T = (cfg.transient_tau + cfg.stretch_tau) * tau
        n_fine = int(math.ceil(T / h_b / 2 ** m_all)) * 2 ** m_all
        rec_pow = max(0, int(round(math.log2(cfg.rec_dt / h_b))))
        log(f"  h_max per q_max: " + ", ".join(f"{q}: {h:.4g}" for q, h in h_maxes.items()))
        log(f"scene {scene}: S={S:g}, omega/s={ratio:g}, Lambda={Lambda_of(ratio):.3f}, s={s:.4f}, omega={w:.4f} "
            f"(1/t_kappa), tau={tau:.3f}, h_max={h_max:.4g}, h_b={h_b:.4g}, {n_fine} fine steps "
            f"(T={n_fine * h_b:.2f}), records every {h_b * 2 ** rec_pow:.4f}, stretch {cfg.stretch_tau:g} tau = "
            f"{cfg.stretch_tau * tau * w / (2 * math.pi):.1f} flow periods; step exponents m per q_max {ms}")
        seed += 1000
        bank = NoiseBank(seed, cfg.n_ref, n_fine, Pref.n_modes)
        ref = run_stochastic(Pref, S, ratio, h_b, 0, bank, cfg.n_ref, cfg, rec_pow, c_normal)
        if ref["n_ok"] < 2:
            raise RuntimeError(f"reference of {scene} failed: {ref['messages'][:3]}")
        refv = reference_values(ref)
        regs = [REGIME_NAMES[int(g)] for g in ref["regime"]]
        log(f"  reference q={cfg.ref_q} h={h_b:.4g} N={ref['n_ok']}/{cfg.n_ref}: "
            f"cpu {ref['cpu']:.1f}s; regimes {'/'.join(regs)}; <theta>={refv['mean_theta'][0]:.4f}"
            f"+-{refv['mean_theta'][1]:.4f}, rms={refv['rms_theta'][0]:.4f}+-{refv['rms_theta'][1]:.4f}, "
            f"A3={refv['mean_A3'][0]:.5f}+-{refv['mean_A3'][1]:.5f}")
        runs = {}
        for q in cfg.q_list:
            P = problem(q, args.kernels)
            for m in ms[q]:
                r = run_stochastic(P, S, ratio, h_b, m, bank, cfg.n_grid, cfg, rec_pow, c_normal)
                runs[(q, m)] = r
                line = f"  {SCHEME[0]} q={q:2d} h={r['step']:.4g}: cpu {r['cpu']:.2f}s ok {r['n_ok']}/{cfg.n_grid}"
                if r["n_ok"] == cfg.n_grid:
                    e = errors(r, ref, refv, cfg.n_grid)
                    line += (" bias " + " ".join(f"{k}={v[1]:.3g}(+-{v[4] / 2:.2g})" for k, v in e.items()))
                else:
                    line += " " + "; ".join(r["messages"][:1])
                log(line)
                add_rows(scene, SCHEME[0], q, r, m, h_maxes[q], ref, refv)
        del bank
        lawson = {}
        for q in cfg.lawson_q:
            P = problem(q, args.kernels)
            r = run_lawson(P, S, ratio, cfg)
            lawson[q] = r
            line = f"  lawson_dp5 q={q:2d}: cpu {r['cpu']:.3f}s steps {r['steps']}"
            if r["n_ok"]:
                e = errors(r, ref, refv, 1, deterministic=True)
                line += (f" regime {REGIME_NAMES[int(r['regime'][0])]} <theta>={r['mean_theta'][0]:.4f} "
                         f"rms={r['rms_theta'][0]:.4f} A3={r['mean_A3'][0]:.5f} err " +
                         " ".join(f"{k}={v[0]:.3g}" for k, v in e.items()))
            else:
                line += " " + "; ".join(r["messages"])
            log(line)
            add_rows(scene, "lawson_dp5", q, r, -1, math.nan, ref, refv, deterministic=True)
        # the reference's own errors, all paired: step (q_ref at 2 h_b vs the reference at h_b; weak order 1,
        # so this is also the estimate of the reference's step error), truncation (q_lo vs q_ref, both at
        # 2 h_b) and its geometric extrapolation to q_ref (ratio of the q_lo2 -> q_lo and q_lo -> q_ref steps)
        own = {}
        q_lo = max(q for q in cfg.q_list if q < cfg.ref_q)
        q_lo2 = max([q for q in cfg.q_list if q < q_lo], default=None)
        r2 = runs.get((cfg.ref_q, 1))
        ra = runs.get((q_lo, 1))
        rb = runs.get((q_lo2, 1)) if q_lo2 is not None else None
        good = [x for x in (r2, ra, rb) if x is not None and x["n_ok"] >= 2]
        for qty in QUANTITIES:
            sc = scale_of(qty, refv)
            xr, sr = refv[qty]
            x_all = ref[qty]
            d = {"stat": float(np.sqrt(np.mean((sr / sc) ** 2))),
                 "spread": float(np.sqrt(np.mean((x_all.std(axis=0, ddof=1) / sc) ** 2)))}
            if r2 is not None and r2 in good:
                d["step"], d["step_noise"], _ = diff_rel(r2, ref, qty, refv)
            if ra is not None and ra in good and r2 in good:
                d["trunc"], d["trunc_noise"], c1 = diff_rel(ra, r2, qty, refv)
                if rb is not None and rb in good:
                    _, _, c0 = diff_rel(rb, ra, qty, refv)
                    rho = np.abs(c1) / np.maximum(np.abs(c0), 1e-300)
                    ext = np.where(rho < 1, np.abs(c1) * rho / np.maximum(1 - rho, 1e-12), np.inf)
                    d["trunc_ext"] = float(np.sqrt(np.mean(ext ** 2)))
            own[qty] = d
        summary[scene] = dict(S=S, ratio=ratio, Lambda=Lambda_of(ratio), s=s, w=w, tau=tau, h_max=h_max,
                              h_maxes=h_maxes, ms=ms, n_fine=n_fine, rec=h_b * 2 ** rec_pow,
                              ref=ref, refv=refv, regimes=regs, own=own, q_lo=q_lo, q_lo2=q_lo2, lawson=lawson,
                              h_ref=h_b)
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
    plus = "+" if int(r.get("extrapolated", 0) or 0) else ""
    return f"{r['method']} q_max={r['q_max']}, h={float(r['step']):.3g}, n={r['ensemble']}{plus}"


def cheapest(rows, scene, qty, target):
    ok = [r for r in rows if r["scene"] == scene and math.isfinite(r.get(f"err_{qty}", math.nan))
          and r[f"err_{qty}"] <= target and r[f"floor_{qty}"] <= target]
    return min(ok, key=lambda r: r["cpu_s"]) if ok else None


def write_outputs(cfg, args, rows, summary, scan, wall, cpu):
    keys = ["scene", "method", "q_max", "step", "step_level", "h_over_hmax", "ensemble", "extrapolated", "cpu_s",
            "n_ok", "n_run", "steps"]
    for q in QUANTITIES:
        keys += [f"err_{q}", f"bias_{q}", f"stat_{q}", f"raw_{q}", f"floor_{q}", f"sdpair_{q}"]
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
    w(f"Generated by `nice -n 19 python studies/accuracy_cost.py{'' if cfg.name == 'full' else ' --' + cfg.name}` "
      f"(wall {wall / 60:.1f} min, CPU {cpu / 60:.1f} min of this process on a shared 2-core machine). "
      f"Delta = {EXCESS_AREA}, lambda = {VISCOSITY_CONTRAST:g}, kT/kappa = {THERMAL:g}; times in "
      "t_kappa = eta r0^3/kappa. Method and error definitions: the docstring of the script.\n")
    w(f"Grid: {SCHEME[0]} with q_max in {list(cfg.q_list)}, steps h_b 2^m, h_b = h_max({cfg.ref_q})/2^{cfg.ref_level} "
      f"the reference step, the {cfg.levels} largest m per q_max with h_b 2^m <= h_max(q_max) (h_max = "
      "max_stable_step of the scene and truncation; the m used are listed per scene below); "
      f"{cfg.n_grid} realisations run per setting on the first {cfg.n_grid} Brownian paths of the reference "
      f"(common random numbers, see below); ensembles {list(cfg.ensembles)} measured, larger ones up to "
      f"{cfg.max_ensemble} extrapolated (marked +: bias + s^2/n with the measured s); lawson_dp5 (noise-free, "
      f"rtol 1e-6) at q_max in {list(cfg.lawson_q)}. Run length: {cfg.transient_tau:g} tau discarded + "
      f"{cfg.stretch_tau:g} tau of statistics, tau = S Lambda/(2 omega). CPU time = time.process_time of "
      "the integration only (compilation and observers excluded); an ensemble of n costs n times the "
      f"per-realisation CPU time; runs fed with common normals get the library's cost of drawing them added "
      f"(measured per normal). Validity bound max_deformation = {MAX_DEFORMATION} (the library default). "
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
    w("## Design: common random numbers\n")
    w("Every setting of a scene runs on the reference's Brownian paths: the reference draws independent "
      "standard normals per realisation, step h_b and mode; a setting with step h_b 2^m uses, per mode of its "
      "truncation (the modes of a lower q_max are the first modes of q_max = 10, same (l, m) order), sums of "
      "2^m consecutive normals divided by sqrt(2^m). Each setting's own noise is still independent standard "
      "normals, so each run has the law of an ordinary run and nothing is biased; only the estimates of the "
      "biases (paired differences x_i - x_ref,i) change, and their variance falls by the correlation of the "
      "paired time averages. That this holds across q_max and step is measured, not assumed: the column "
      "'paired spread' below is sd(x_i - x_ref,i)/scale per realisation, against sqrt(2) x 'spread' for "
      "independent runs. (The pairing is not exact in law-of-path terms: the exponential-Euler noise of one "
      "coarse step is the exact OU increment, not the sum of the fine ones, so the coupling weakens for the "
      "stiff high modes; this only costs correlation, not validity.) The library's seeded generators would not "
      "give comparable paths (the normals are drawn per step as a block of n_modes, so another step or q_max "
      "reads other numbers).\n")
    w("## Scenes and references\n")
    w(f"| scene | S | omega/s | Lambda | s, omega (1/t_kappa) | tau | h_max(q_max) | m per q_max | reference | "
      f"regimes of the reference realisations | <theta> | rms theta | <A_3> | a_q^2, q=2..5 |")
    w("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for sc, d in summary.items():
        rv = d["refv"]
        rg = d["regimes"]
        regtxt = ", ".join(f"{k} {rg.count(k)}" for k in ("TT", "TR", "TU", "undetermined") if rg.count(k))
        w(f"| {sc} | {d['S']:g} | {d['ratio']:g} | {d['Lambda']:.3f} | {d['s']:.4f}, {d['w']:.4f} | {d['tau']:.3f} "
          f"| " + ", ".join(f"{q}: {h:.3g}" for q, h in d['h_maxes'].items()) + " | "
          + ", ".join(f"{q}: {v}" for q, v in d["ms"].items()) +
          f" | q_max={cfg.ref_q}, h_b={d['h_ref']:.4g}, N={d['ref']['n_ok']}, T={d['n_fine'] * d['h_ref']:.2f}, "
          f"records every {d['rec']:.4f}, cpu {d['ref']['cpu']:.0f} s | {regtxt} | {rv['mean_theta'][0]:.4f} +- "
          f"{rv['mean_theta'][1]:.4f} | {rv['rms_theta'][0]:.4f} +- {rv['rms_theta'][1]:.4f} | "
          f"{rv['mean_A3'][0]:.3e} +- {rv['mean_A3'][1]:.1e} | "
          + ", ".join(f"{x:.2e}" for x in rv['spectrum'][0]) + " |")
    w("")
    w("The reference's own relative errors: statistical (sigma_ref/scale, N_ref realisations; it enters only the "
      "reference values and the noise-free comparison, the stochastic biases are paired); step (x(2 h_b) - x(h_b) "
      f"at q_max = {cfg.ref_q}, paired, +- its sd; weak order 1, so this is also the estimate of the reference's "
      "own step error); truncation (x(q_lo) - x(q_ref), both at 2 h_b, paired, +- sd) and its geometric "
      "extrapolation to the reference itself (d(q_lo, q_ref) rho/(1 - rho), rho = d(q_lo, q_ref)/d(q_lo2, q_lo) "
      "per component; 'no geometric decrease' where a component's difference does not shrink).\n")
    w("| scene | quantity | statistical | step (2h vs h) | truncation | reference truncation (extrapolated) |")
    w("|---|---|---|---|---|---|")
    for sc, d in summary.items():
        for qty in QUANTITIES:
            o = d["own"][qty]
            st = f"{o['step']:.2%} +- {o['step_noise']:.2%}" if "step" in o else "-"
            tr = f"{o['trunc']:.2%} +- {o['trunc_noise']:.2%} (q {d['q_lo']} vs {cfg.ref_q})" if "trunc" in o else "-"
            te = "-"
            if "trunc_ext" in o:
                te = (f"{o['trunc_ext']:.2%}" if math.isfinite(o["trunc_ext"]) else "no geometric decrease") + \
                    f" (from q {d['q_lo2']}, {d['q_lo']}, {cfg.ref_q})"
            w(f"| {sc} | {QUANTITY_LABELS[qty]} | {o['stat']:.2%} | {st} | {tr} | {te} |")
    w("")
    w("## How many realisations each target needs\n")
    w("From the measured spreads (relative to the scale, per realisation): 'spread' s/scale of the reference; "
      "independent design (setting and reference each with N independent realisations, resolution floor "
      "2 s sqrt(2/N)/scale <= target): N = 8 (s/scale)^2/target^2; paired design (floor 2 sd(d)/sqrt(N)/scale "
      "<= target): N = 4 (sd(d)/scale)^2/target^2, for the median and the worst paired spread over the stochastic "
      "settings of the scene; and, separately, the ensemble n a run itself needs for its sampling error alone to "
      "reach the target, (s/scale/target)^2. Ran: N = "
      f"{cfg.n_grid} paired, N_ref = {cfg.n_ref}.\n")
    w("| scene | quantity | spread s/scale | N indep. 5% / 1% | paired spread median / worst | "
      "N paired 5% / 1% (median) | N paired 5% / 1% (worst) | run ensemble n for 5% / 1% |")
    w("|---|---|---|---|---|---|---|---|")
    for sc, d in summary.items():
        for qty in QUANTITIES:
            sp = d["own"][qty]["spread"]
            pr = [float(r[f"sdpair_{qty}"]) for r in rows if r["scene"] == sc and r["method"] in ("exp_euler", "exp_heun")
                  and r["ensemble"] == 1 and math.isfinite(float(r.get(f"sdpair_{qty}", math.nan) or math.nan))]
            med, worst = (float(np.median(pr)), max(pr)) if pr else (math.nan, math.nan)

            def nn(c, x, t):
                return "-" if not math.isfinite(x) else f"{max(2, math.ceil(c * x ** 2 / t ** 2))}"
            w(f"| {sc} | {QUANTITY_LABELS[qty]} | {sp:.2%} | {nn(8, sp, .05)} / {nn(8, sp, .01)} | "
              f"{med:.2%} / {worst:.2%} | {nn(4, med, .05)} / {nn(4, med, .01)} | {nn(4, worst, .05)} / "
              f"{nn(4, worst, .01)} | {nn(1, sp, .05)} / {nn(1, sp, .01)} |")
    w("")
    w("## Cheapest settings reaching 5% and 1%\n")
    w("Expected relative rms error of one run (bias against the reference and sampling error of its ensemble of "
      "n). A setting counts only if also its resolution floor (2 sd of its bias estimate: paired for the stochastic stepper, "
      "2 sigma_ref/scale for lawson_dp5) is below the target. + : ensemble larger than the realisations run "
      "(extrapolated with the measured spread); (*) : target below twice the reference's own step error "
      "estimate (|x(2h_b) - x(h_b)| + its sd), i.e. the error is against the reference, not against the "
      "step-converged model; the truncation of the reference itself is in the table above.\n")
    w("| scene | quantity | <= 5%: setting | CPU s | error | <= 1%: setting | CPU s | error |")
    w("|---|---|---|---|---|---|---|---|")
    for sc, d in summary.items():
        for qty in QUANTITIES:
            cells = []
            o = d["own"][qty]
            for target in (0.05, 0.01):
                r = cheapest(rows, sc, qty, target)
                flag = " (*)" if "step" in o and o["step"] + o["step_noise"] > target / 2 else ""
                if r is None:
                    cells.append(f"not reached{flag} | - | -")
                else:
                    cells.append(f"{_fmt_setting(r)}{flag} | {float(r['cpu_s']):.3g} | {float(r[f'err_{qty}']):.2%}")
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
    w("## Error of every stochastic setting at the largest measured ensemble\n")
    nmax = cfg.n_grid
    w(f"Ensemble n = {nmax}; error (bias part +- half the resolution floor, i.e. 1 sd of the paired bias "
      "estimate); failed = a realisation stopped.\n")
    w("| scene | q_max | step | h/h_max | CPU s | mean theta | rms theta | mean A_3 | spectrum |")
    w("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["method"] not in ("exp_euler", "exp_heun") or r["ensemble"] != nmax:
            continue
        if "err_mean_theta" not in r:
            w(f"| {r['scene']} | {r['q_max']} | {r['step']:.4g} | {r['h_over_hmax']:.3f} | {r['cpu_s']:.3g} | "
              f"failed ({r['n_ok']}/{r['n_run']} ok) | | | |")
            continue
        w(f"| {r['scene']} | {r['q_max']} | {r['step']:.4g} | {r['h_over_hmax']:.3f} | {r['cpu_s']:.3g} | " +
          " | ".join(f"{r[f'err_{q}']:.1%} ({r[f'bias_{q}']:.1%} +- {r[f'floor_{q}'] / 2:.1%})" for q in QUANTITIES)
          + " |")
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
            pts = [r for r in rows if r["scene"] == sc and r["method"] in ("exp_euler", "exp_heun") and good(r, qty)
                   and not int(r.get("extrapolated", 0) or 0)]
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
    fig.suptitle(title + "\ndots: " + SCHEME[0] + " (size ~ q_max), stars: lawson_dp5 (no noise); "
                 "error shown as max(error, resolution floor); fronts include extrapolated ensembles", fontsize=9)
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
