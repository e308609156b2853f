"""Study 5, transients and periods: how fast a new regime is established after an abrupt change of the
flow, and the TR / TU periods against 2 pi/omega (docs/physics.md section 5, "Dynamics").

What is computed
----------------
1. **Abrupt flow changes.** A vesicle (Delta = 0.64, lambda = 1, r0 = 10 um, kappa = 25 kT, eta = 10 mPa s,
   295 K) in a four-roll mill at fixed S = 30 (s = 0.0231 1/s) is driven through segments
   TT -> TR -> TU -> TT ("forward") and TT -> TU -> TR -> TT ("reverse"): the flow type omega/s moves
   Lambda = (23 lambda + 32)/(8 sqrt(30 pi)) (omega/s) sqrt(Delta) to 0.7 (TT), 1.45 (TR) and 3.0 (TU).
   Each segment lasts ``seg_periods`` flow periods 2 pi/omega of its own flow (12; --quick 5). Models:

   * ``spectral_noise``: the spectral model, q_max 6 (--quick 4), odd and out-of-plane modes, thermal
     noise, exact geometry (``model.energy = "auto"``), 4 realisations (--quick 2), through
     :func:`harmonicvesicle.runtime.run.run_scene`, sample interval 1 s;
   * ``spectral_nonoise``: the same scene with ``model.noise = false`` (one deterministic realisation);
   * ``LTV`` and ``DBPVM``: :func:`harmonicvesicle.reduced.solve`, noise free, each segment started from
     the previous segment's end state (the first from Theta = 0.1, psi = pi/4), psi sampled every 1 s
     (time unit tau = S Lambda/(2 omega) = 368 s, the same for every segment at fixed S).

   The regime a segment reaches (its *final regime*) is the experiments' rule
   (:func:`harmonicvesicle.observe.section.regime_from_inclination`) on theta (psi for the reduced models) over the
   segment's second half. Two settling rules, applied alike to every model and realisation, on sliding
   windows of one flow period P = 2 pi/omega of the new flow, started every P/10 from the switch:

   * **rule A (regime)**: the time from the switch to the start of the first window from which on every
     window gets the final regime by the rule; with it the "first entry" (the first such window at all)
     and the "flicker" (the fraction of the windows after the first entry that do not have it);
   * **rule B (band)**: the time from which on the running mean and standard deviation of theta over the
     window stay inside the range their windows take in the segment's last quarter, widened by
     ``BAND_RAD`` = 0.05 rad (for a noisy run that range contains its noise, for a cycle its own swing).

   Rule B is at most 3/4 of the segment less one window by construction (8.25 P at 12 P); a value near it
   means "still drifting". Times are given in P, in 1/s and in the reduced models' unit tau/chi (chi t/tau,
   chi = 2 eta r0^3 s/kappa = 4.54 here, so tau/chi = 81 s = 0.76 P of the TR flow).
2. **Periods against 2 pi/omega.** The stored sweeps are read (never recomputed): the noisy phase diagram
   ``studies/results/spectral_phase_diagram/spectral_phase_diagram.nc`` (q_max 6, S = 4..60, Lambda =
   0.6..3.0; mean period of the most frequent regime's realisations and its spread across realisations) and
   the noise-free l = 2, 4 sweeps ``studies/results/hydrodynamics_order/q4_*.nc`` (S = 30). New noisy runs
   (q_max 6, 3 realisations, one segment of 16 flow periods, every run default) extend TU to Lambda = 4, 6,
   10 at S = 30, add TR at Lambda = 1.3, 1.45, 1.6, and vary Delta (0.36, 1.0) and S (10) at Lambda = 3 and
   1.45. Per run: period / (2 pi/omega); the cycle-to-cycle scatter (TU: the individual revolutions from the
   winding of theta; TR: the times between upward crossings of theta through mean + h after it was below
   mean - h, h = half (and, to show how much the threshold matters, a quarter of) the standard deviation
   of theta) as a coefficient of variation (CV) pooled over the realisations, and the CV of the
   realisations' mean periods. The same TR detector on the noise-free TR segments of part 1 (second
   half) gives its noise-free baseline. LTV's exact TU period
   (:func:`harmonicvesicle.reduced.classify`) is given for reference (it tends to 2 pi/omega).
   --quick uses the stored files only.

Usage::

    python studies/transients.py --quick        # q_max 4, one switch (TT -> TR), stored sweeps: < 60 s
    nice -n 10 python studies/transients.py     # the committed results (about 5 min on a shared 2-core machine)
    nice -n 10 python studies/transients.py --hydrodynamics second --lambda-tr 2.0 --lambda-tu 4.0

``--hydrodynamics second`` runs every spectral scene (the switches, with and without noise, and the period runs)
with second-order hydrodynamics (the shape-dependent mobility with its noise, strain x shape, the spin) and
reads the second-order headline diagram (``studies/results/spectral_phase_diagram_second``) as the stored
noisy sweep; LTV, DBPVM and the noise-free l = 2, 4 sweeps of both orders are as above. Results go to
studies/results/transients_second. ``--lambda-tr`` / ``--lambda-tu`` move the switches' TR and TU flows (the
defaults sit mid-regime in the leading order's diagram; with noise the second order's TT edge is 1.34 and its
TU edge 2.67 at S 28.7, so its TR flow 1.45 would sit at its TT edge and 3.0 near its TU edge: the committed
second-order run takes 2.0 and 4.0).

Writes ``transients.md``, ``transients.nc`` (per model, switch and realisation: the settling times),
``transient_traces.nc`` (theta / psi across the switches), ``periods.nc`` (per run and sweep point: the
period ratios and CVs), ``transients.png`` and ``periods.png`` to ``--out`` (default
studies/results/transients).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from harmonicvesicle.analysis.periods import pi_passage_times, unwrap_inclination  # noqa: E402
from harmonicvesicle.observe.section import regime_from_inclination  # noqa: E402
from harmonicvesicle.config.parameters import Lambda1, Lambda2, lambda_prefactor  # noqa: E402
from harmonicvesicle.reduced import classify, model_parameters, solve  # noqa: E402
from harmonicvesicle.reduced.bifurcation import HOPF, fixed_point_bifurcations  # noqa: E402
from harmonicvesicle.reduced.models import polar_to_sphere  # noqa: E402
from harmonicvesicle.observe.regimes import TR, TT, TU, UNDETERMINED  # noqa: E402

# ------------------------------------------------------------------ the vesicle and the flows
EXCESS_AREA = 0.64
VISCOSITY_CONTRAST = 1.0
RADIUS_UM = 10.0
KAPPA_KT = 25.0
ETA_MPA_S = 10.0
TEMPERATURE_K = 295.0
K_B = 1.380649e-23
S_SWITCH = 30.0
DEFAULT_LAMBDA_OF = {"TT": 0.7, "TR": 1.45, "TU": 3.0}
LAMBDA_OF = dict(DEFAULT_LAMBDA_OF)       # the switch flows (--lambda-tr / --lambda-tu change them for a run)
ORDERS = {"forward": ("TT", "TR", "TU", "TT"), "reverse": ("TT", "TU", "TR", "TT")}
QUICK_ORDERS = {"forward": ("TT", "TR")}
SAMPLE_S = 1.0
WINDOW_PERIODS = 1.0          # settling windows: one flow period of the new flow
WINDOW_STEP_PERIODS = 0.1     # started every tenth of it
BAND_RAD = 0.05               # rule B: widening of the late range of the running mean / std
LATE_FRACTION = 0.75          # rule B: the late range is that of the windows starting in the last quarter
MODELS = ("spectral_noise", "spectral_nonoise", "LTV", "DBPVM")
NAMES = {UNDETERMINED: "-", TT: "TT", TR: "TR", TU: "TU"}

PHASE_FILE = os.path.join(HERE, "results", "spectral_phase_diagram", "spectral_phase_diagram.nc")
PHASE_FILES = {"leading": PHASE_FILE,
               "second": os.path.join(HERE, "results", "spectral_phase_diagram_second",
                                      "spectral_phase_diagram_second.nc")}
HYDRO_FILES = {"leading": os.path.join(HERE, "results", "hydrodynamics_order", "q4_leading.nc"),
               "second": os.path.join(HERE, "results", "hydrodynamics_order", "q4_second.nc")}


def t_kappa_s(radius_um=RADIUS_UM, kappa_kT=KAPPA_KT, eta=ETA_MPA_S, T=TEMPERATURE_K) -> float:
    """eta r0^3 / kappa in seconds."""
    return eta * 1e-3 * (radius_um * 1e-6) ** 3 / (kappa_kT * K_B * T)


def strain_rate(S: float, excess_area: float = EXCESS_AREA) -> float:
    """s [1/s] from S = 14 pi eta r0^3 s/(3 sqrt(3) kappa Delta)."""
    return S * 3.0 * math.sqrt(3.0) * excess_area / (14.0 * math.pi * t_kappa_s())


def chi_of(S: float, excess_area: float = EXCESS_AREA) -> float:
    """chi = 2 eta r0^3 s/kappa = 3 sqrt(3) Delta S/(7 pi)."""
    return 3.0 * math.sqrt(3.0) * excess_area * S / (7.0 * math.pi)


def omega_over_s(Lam: float, excess_area: float = EXCESS_AREA) -> float:
    return Lam / (lambda_prefactor(VISCOSITY_CONTRAST) * math.sqrt(excess_area))


def flow_period(S: float, Lam: float, excess_area: float = EXCESS_AREA) -> float:
    """2 pi/omega [s]."""
    return 2.0 * math.pi / (omega_over_s(Lam, excess_area) * strain_rate(S, excess_area))


def tau_of(S: float, Lam: float, excess_area: float = EXCESS_AREA) -> float:
    """tau = S Lambda/(2 omega) [s] (the reduced models' time unit; independent of the flow at fixed S)."""
    return S * Lam / (2.0 * omega_over_s(Lam, excess_area) * strain_rate(S, excess_area))


def segment_durations(order, seg_periods: float, S: float = S_SWITCH, dt: float = SAMPLE_S):
    """Each segment seg_periods flow periods of its own flow, rounded to whole samples."""
    return [float(max(2, round(seg_periods * flow_period(S, LAMBDA_OF[k]) / dt)) * dt) for k in order]


# ------------------------------------------------------------------ settling rules
def _windows(n: int, w: int, step: int):
    return np.arange(0, n - w + 1, step, dtype=np.int64)


def final_regime(theta) -> int:
    """The rule over the segment's second half."""
    th = np.asarray(theta, float)
    return regime_from_inclination(th[th.size // 2:])


def settling_times(theta, dt: float, period: float, final: int | None = None, band: float = BAND_RAD) -> dict:
    """Settling after a switch at theta[0]: rule A (regime) and rule B (band), in the unit of dt.

    Sliding windows of ``period`` started every period/10. Rule A: start of the first window from which on
    every window has the final regime (NaN if the last window has not); ``first``: the first window with
    it; ``flicker``: the fraction of the windows from ``first`` on without it. Rule B: start of the first
    window from which on the window's mean and std of theta lie within [min, max] of their values over the
    windows starting in the last quarter of the window starts (``LATE_FRACTION``), widened by ``band`` rad;
    it can be at most 3/4 of the last window start.
    """
    th = np.asarray(theta, float)
    out = dict(final=UNDETERMINED, first=math.nan, settle=math.nan, band=math.nan, n_windows=0, flicker=math.nan)
    if th.size < 4 or not np.all(np.isfinite(th)):
        return out
    fin = final_regime(th) if final is None else int(final)
    w = max(2, int(round(WINDOW_PERIODS * period / dt)))
    step = max(1, int(round(WINDOW_STEP_PERIODS * period / dt)))
    starts = _windows(th.size, w, step)
    if starts.size == 0:
        return out
    lab = np.array([regime_from_inclination(th[i:i + w]) for i in starts])
    mean = np.array([th[i:i + w].mean() for i in starts])
    std = np.array([th[i:i + w].std() for i in starts])
    out.update(final=fin, n_windows=int(starts.size))
    hit = np.nonzero(lab == fin)[0]
    if hit.size:
        out["first"] = starts[hit[0]] * dt
        out["flicker"] = float(np.mean(lab[hit[0]:] != fin))
    bad = np.nonzero(lab != fin)[0]
    if bad.size == 0:
        out["settle"] = 0.0
    elif bad[-1] + 1 < starts.size:
        out["settle"] = starts[bad[-1] + 1] * dt
    late = starts >= LATE_FRACTION * starts[-1]
    if late.any():
        ok = ((mean >= mean[late].min() - band) & (mean <= mean[late].max() + band)
              & (std >= std[late].min() - band) & (std <= std[late].max() + band))
        badb = np.nonzero(~ok)[0]
        out["band"] = 0.0 if badb.size == 0 else starts[badb[-1] + 1] * dt
    return out


# ------------------------------------------------------------------ the runs
def scene_dict(flows, q_max, noise, ensemble, seed, path, excess_area=EXCESS_AREA, sample_s=SAMPLE_S,
               hydrodynamics="leading"):
    d = {"name": "study 5: transients",
         "vesicle": {"radius_um": RADIUS_UM, "excess_area": excess_area, "viscosity_contrast": VISCOSITY_CONTRAST,
                     "bending_rigidity_kT": KAPPA_KT},
         "medium": {"viscosity_mPa_s": ETA_MPA_S, "temperature_K": TEMPERATURE_K},
         "flow": flows,
         "model": {"q_max": int(q_max), "odd_modes": True, "out_of_plane": True, "noise": bool(noise),
                   "hydrodynamics": hydrodynamics},
         "run": {"ensemble": int(ensemble), "seed": int(seed)},
         "output": {"path": path, "modes": False}}
    if sample_s is not None:
        d["run"]["sample_interval_s"] = float(sample_s)
    return d


def run_spectral(d):
    """run_scene on a scene dict; returns the dataset (loaded) and the wall time."""
    import xarray as xr

    from harmonicvesicle.runtime import run_scene
    from harmonicvesicle.config.scene import scene_from_dict

    t0 = time.perf_counter()
    run_scene(scene_from_dict(d), overwrite=True)
    wall = time.perf_counter() - t0
    with xr.open_dataset(d["output"]["path"]) as ds:
        ds = ds.load()
    os.remove(d["output"]["path"])
    return ds, wall


def spectral_switch_run(order, noise, q_max, ensemble, seed, seg_periods, workdir, hydrodynamics="leading"):
    """theta (realization, time) of a switch scene, the segment starts and the run's own segment regimes."""
    durs = segment_durations(order, seg_periods)
    flows = [{"duration_s": dur, "S": S_SWITCH, "Lambda": LAMBDA_OF[k], "label": k} for k, dur in zip(order, durs)]
    tag = f"{'-'.join(order)}_{'noise' if noise else 'nonoise'}_q{q_max}"
    ds, wall = run_spectral(scene_dict(flows, q_max, noise, ensemble if noise else 1, seed,
                                       os.path.join(workdir, tag + ".nc"), hydrodynamics=hydrodynamics))
    t = ds["time"].values
    th = ds["theta"].values
    a2 = ds["A"].sel(q=2).values if "q" in ds["A"].coords else ds["A"].values[..., 2]
    th = np.concatenate([np.full((th.shape[0], 1), np.nan), th], axis=1)  # no record at t = 0
    a2 = np.concatenate([np.full((a2.shape[0], 1), np.nan), a2], axis=1)
    t = np.r_[0.0, t]
    return dict(t=t, theta=th, A2=a2, starts=np.r_[0.0, np.cumsum(durs)[:-1]], durations=durs,
                run_regime=ds["regime"].values, steps=ds.attrs.get("step_s"), wall=wall)


def reduced_switch_run(model, order, seg_periods):
    """psi(t) of a reduced model across the segments, each started from the previous end state."""
    durs = segment_durations(order, seg_periods)
    tau = tau_of(S_SWITCH, LAMBDA_OF["TT"])
    n0 = polar_to_sphere(0.1, math.pi / 4)
    ts, ps = [np.array([0.0])], [np.array([math.pi / 4])]
    t0 = 0.0
    for k, dur in zip(order, durs):
        p = model_parameters(model.lower(), S_SWITCH, LAMBDA_OF[k], EXCESS_AREA, Lambda1(VISCOSITY_CONTRAST),
                             Lambda2(VISCOSITY_CONTRAST))
        tt = np.arange(0.0, dur + 0.5 * SAMPLE_S, SAMPLE_S)
        r = solve(p, n0, tt / tau, rtol=1e-9, atol=1e-11)
        if not r.success:
            raise RuntimeError(f"{model} {k}: {r.message}")
        n0 = r.n[-1]
        ts.append(t0 + tt[1:])
        ps.append(r.psi[1:])
        t0 += dur
    t = np.concatenate(ts)
    return dict(t=t, theta=np.concatenate(ps)[None, :], starts=np.r_[0.0, np.cumsum(durs)[:-1]], durations=durs,
                run_regime=None, steps=None, wall=0.0)


def analyse_switches(run, order, model, order_name):
    """One row per switch and realisation."""
    rows = []
    t, th = run["t"], run["theta"]
    for k in range(1, len(order)):
        a, b = run["starts"][k], run["starts"][k] + run["durations"][k]
        m = (t >= a - 1e-9) & (t <= b + 1e-9)
        P = flow_period(S_SWITCH, LAMBDA_OF[order[k]])
        tau = tau_of(S_SWITCH, LAMBDA_OF[order[k]])
        chi = chi_of(S_SWITCH)
        s = strain_rate(S_SWITCH)
        for r in range(th.shape[0]):
            st = settling_times(th[r, m], SAMPLE_S, P)
            seg = th[r, m]
            a2 = run["A2"][r, m][seg.size // 2:] if "A2" in run else np.full(1, np.nan)
            row = dict(model=model, order=order_name, switch=k, frm=order[k - 1], to=order[k], realization=r,
                       Lambda_from=LAMBDA_OF[order[k - 1]], Lambda_to=LAMBDA_OF[order[k]], period_s=P,
                       final=st["final"], reached=int(st["final"] == {"TT": TT, "TR": TR, "TU": TU}[order[k]]),
                       first_s=st["first"], settle_s=st["settle"], band_s=st["band"], flicker=st["flicker"],
                       A2_late_um=float(np.mean(a2)), theta_rms_late=float(np.std(seg[seg.size // 2:])),
                       segment_s=b - a)
            for key in ("first", "settle", "band"):
                row[key + "_P"] = st[key] / P
                row[key + "_chi"] = st[key] * chi / tau
                row[key + "_strain"] = st[key] * s
            rows.append(row)
    return rows


# ------------------------------------------------------------------ periods
def cycle_durations_tr(theta, dt, h_factor: float = 0.5):
    """Durations between upward crossings of mean + h after theta was below mean - h (h = h_factor std)."""
    th = np.asarray(theta, float)
    th = th[np.isfinite(th)]
    if th.size < 8:
        return np.zeros(0)
    m, h = th.mean(), h_factor * th.std()
    times, armed = [], False
    for i in range(1, th.size):
        if th[i] < m - h:
            armed = True
        elif armed and th[i] >= m + h and th[i - 1] < m + h:
            f = (m + h - th[i - 1]) / (th[i] - th[i - 1])
            times.append((i - 1 + f) * dt)
            armed = False
    return np.diff(times) if len(times) > 1 else np.zeros(0)


def revolution_durations(theta, dt):
    """Durations of consecutive revolutions (2 turns by pi of the unwrapped axis), as observe.winding_period."""
    th = np.asarray(theta, float)
    th = th[np.isfinite(th)]
    if th.size < 4:
        return np.zeros(0)
    phi = unwrap_inclination(th)
    sgn = 1.0 if phi[-1] >= phi[0] else -1.0
    psi = sgn * (phi - phi[0])
    c = pi_passage_times(psi, dt)
    return c[2::2] - c[:-2:2] if c.size >= 3 else np.zeros(0)


def cv(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.std(x, ddof=1) / np.mean(x)) if x.size >= 2 else math.nan


PERIOD_RUNS_FULL = (  # (S, Lambda, Delta)
    [(30.0, L, 0.64) for L in (1.3, 1.45, 1.6, 2.4, 3.0, 4.0, 6.0, 10.0)]
    + [(30.0, 1.45, 0.36), (30.0, 1.45, 1.0), (30.0, 3.0, 0.36), (30.0, 3.0, 1.0)]
    + [(10.0, 1.45, 0.64), (10.0, 3.0, 0.64)]
)


def period_run(S, Lam, Delta, q_max, ensemble, seed, n_periods, workdir, hydrodynamics="leading"):
    P = flow_period(S, Lam, Delta)
    dur = float(round(n_periods * P))
    flows = [{"duration_s": dur, "S": S, "Lambda": Lam}]
    ds, wall = run_spectral(scene_dict(flows, q_max, True, ensemble, seed,
                                       os.path.join(workdir, f"period_S{S:g}_L{Lam:g}_D{Delta:g}.nc"),
                                       excess_area=Delta, sample_s=None, hydrodynamics=hydrodynamics))
    t = ds["time"].values
    dt = float(t[1] - t[0])
    skip = 0.2 * dur
    th = ds["theta"].values[:, t > skip]
    reg = ds["regime"].values[:, 0]
    per = ds["period"].values[:, 0]
    tr_cyc = np.concatenate([cycle_durations_tr(th[r], dt) for r in range(th.shape[0]) if reg[r] == TR] or [np.zeros(0)])
    tr_cyc4 = np.concatenate([cycle_durations_tr(th[r], dt, 0.25) for r in range(th.shape[0]) if reg[r] == TR]
                             or [np.zeros(0)])
    tu_rev = np.concatenate([revolution_durations(th[r], dt) for r in range(th.shape[0]) if reg[r] == TU] or [np.zeros(0)])
    vals, cnt = np.unique(reg[reg >= 0], return_counts=True)
    major = int(vals[np.argmax(cnt)]) if vals.size else UNDETERMINED
    sel = per[(reg == major) & np.isfinite(per)]
    cycles = tu_rev if major == TU else tr_cyc
    cycles4 = tu_rev if major == TU else tr_cyc4
    return dict(source="run_q%d" % q_max, S=S, Lambda=Lam, Delta=Delta, period_flow_s=P, regime=major,
                n_major=int(np.sum(reg == major)), n_real=int(reg.size),
                period_s=float(np.mean(sel)) if sel.size else math.nan,
                ratio=float(np.mean(sel)) / P if sel.size else math.nan,
                cv_realizations=cv(sel), cv_cycles=cv(cycles), n_cycles=int(cycles.size),
                cv_cycles_h4=cv(cycles4), ratio_cycles_h4=float(np.mean(cycles4)) / P if cycles4.size else math.nan,
                ratio_cycles=float(np.mean(cycles)) / P if cycles.size else math.nan,
                wall=wall, regimes="".join(NAMES[int(x)][-1] if x >= 0 else "-" for x in reg))


def stored_periods(phase_file=PHASE_FILE):
    """Rows from the stored sweeps: noisy phase diagram (q_max 6; ``phase_file``) and the noise-free l = 2, 4
    sweeps."""
    import xarray as xr

    rows = []
    if os.path.exists(phase_file):
        with xr.open_dataset(phase_file) as ds:
            for i, S in enumerate(ds["S"].values):
                for j, L in enumerate(ds["Lambda"].values):
                    reg = int(ds["regime"].values[i, j])
                    if reg not in (TR, TU):
                        continue
                    P = 2 * math.pi / float(ds["vorticity_per_s"].values[i, j])
                    ps = float(ds["period_s"].values[i, j])
                    sp = float(ds["period_spread_s"].values[i, j])
                    rows.append(dict(source="sweep_noise_q6", S=float(S), Lambda=float(L),
                                     Delta=float(ds["excess_area"].values[i, j]), period_flow_s=P, regime=reg,
                                     n_major=int(ds["period_count"].values[i, j]),
                                     n_real=int(ds["n_realizations"].values[i, j]), period_s=ps, ratio=ps / P,
                                     cv_realizations=sp / ps if ps > 0 else math.nan, cv_cycles=math.nan,
                                     n_cycles=0, cv_cycles_h4=math.nan, ratio_cycles_h4=math.nan,
                                     ratio_cycles=math.nan, wall=math.nan, regimes=""))
    for name, f in HYDRO_FILES.items():
        if not os.path.exists(f):
            continue
        with xr.open_dataset(f) as ds:
            for j, L in enumerate(ds["Lambda"].values):
                reg = int(ds["regime"].values[j])
                if reg not in (TR, TU):
                    continue
                P = 2 * math.pi / float(ds["vorticity_per_s"].values[j])
                ps = float(ds["period_s"].values[j])
                rows.append(dict(source=f"sweep_nonoise_q4_{name}", S=float(ds["S"].values[j]), Lambda=float(L),
                                 Delta=float(ds["excess_area"].values[j]), period_flow_s=P, regime=reg, n_major=1,
                                 n_real=1, period_s=ps, ratio=ps / P, cv_realizations=math.nan, cv_cycles=math.nan,
                                 n_cycles=0, cv_cycles_h4=math.nan, ratio_cycles_h4=math.nan, ratio_cycles=math.nan, wall=math.nan, regimes=""))
    return rows


def hopf_points(model: str, S: float):
    """Hopf points (Lambda) of a reduced model at S, in 0.8..2.6 (Delta 0.64, lambda 1)."""
    p = model_parameters(model.lower(), S, 1.0, EXCESS_AREA, Lambda1(VISCOSITY_CONTRAST), Lambda2(VISCOSITY_CONTRAST))
    rows = fixed_point_bifurcations(S, p[2], p[3], 4001)
    return sorted({round(float(r[0]), 4) for r in rows if int(r[1]) == HOPF and 0.8 <= r[0] <= 2.6})


def ltv_period_ratio(S, Lam):
    c = classify(model_parameters("ltv", S, Lam))
    if c.regime_name not in ("TR", "TU"):
        return math.nan, c.regime_name
    return c.period_tau * tau_of(S, Lam) / flow_period(S, Lam), c.regime_name


def spearman(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return math.nan, int(ok.sum())
    rx = np.argsort(np.argsort(x[ok])).astype(float)
    ry = np.argsort(np.argsort(y[ok])).astype(float)
    return float(np.corrcoef(rx, ry)[0, 1]), int(ok.sum())


# ------------------------------------------------------------------ outputs
def _rows_to_dataset(rows, dim):
    import xarray as xr

    data = {}
    for key in rows[0]:
        vals = [r[key] for r in rows]
        data[key] = (dim, np.asarray(vals, dtype=object if isinstance(vals[0], str) else None))
        if isinstance(vals[0], str):
            data[key] = (dim, np.asarray(vals, dtype=str))
    return xr.Dataset(data)


UNITS = {"period_s": "s", "first_s": "s", "settle_s": "s", "band_s": "s", "segment_s": "s",
         "first_P": "2 pi/omega", "settle_P": "2 pi/omega", "band_P": "2 pi/omega",
         "first_chi": "tau/chi", "settle_chi": "tau/chi", "band_chi": "tau/chi",
         "first_strain": "1/s", "settle_strain": "1/s", "band_strain": "1/s", "period_flow_s": "s", "ratio": "1"}
LONG = {"final": "regime by the rule over the segment's second half (-1 undetermined, 0 TT, 1 TR, 2 TU)",
        "reached": "1 if the final regime is the one the segment's flow was chosen for",
        "first_s": "time from the switch to the first one-period window with the final regime",
        "settle_s": "rule A: time from the switch after which every one-period window has the final regime",
        "band_s": "rule B: time from the switch after which the one-period running mean and std of theta stay "
                  "within their second-half range +- 0.05 rad",
        "ratio": "period / (2 pi/omega)",
        "cv_cycles": "coefficient of variation of the individual cycles (TR) or revolutions (TU), pooled",
        "cv_realizations": "coefficient of variation of the realisations' periods"}


def _annotate(ds):
    for k in ds.data_vars:
        for suf, u in UNITS.items():
            if k == suf:
                ds[k].attrs["units"] = u
        if k in LONG:
            ds[k].attrs["long_name"] = LONG[k]
    return ds


def _med(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else math.nan


def _rng(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return (float(x.min()), float(x.max())) if x.size else (math.nan, math.nan)


def _f(x, d=2):
    return "-" if not (isinstance(x, (int, float)) and math.isfinite(x)) else f"{x:.{d}f}"


def switch_table(rows, models):
    """Per (order, switch, model): final regimes, median and range of rules A and B, flicker."""
    keys = []
    for r in rows:
        k = (r["order"], r["switch"], r["frm"], r["to"])
        if k not in keys:
            keys.append(k)
    lines = ["| switch | model | final regime (per realisation) | rule A [P] median (range) | flicker after first entry "
             "| rule B [P] median (range) | rule A [tau/chi] median | rule B [tau/chi] median |",
             "|---|---|---|---|---|---|---|---|"]
    summary = {}
    for k in keys:
        for m in models:
            sel = [r for r in rows if (r["order"], r["switch"], r["frm"], r["to"]) == k and r["model"] == m]
            if not sel:
                continue
            fin = "".join(NAMES[r["final"]][-1] if r["final"] >= 0 else "-" for r in sel)
            A = [r["settle_P"] for r in sel]
            B = [r["band_P"] for r in sel]
            nan_a = sum(1 for x in A if not math.isfinite(x))
            a_lo, a_hi = _rng(A)
            b_lo, b_hi = _rng(B)
            fl = [r["flicker"] for r in sel]
            summary[(k, m)] = dict(final=fin, A_med=_med(A), A_max=a_hi, B_med=_med(B), B_max=b_hi, A_nan=nan_a,
                                   flicker_max=_rng(fl)[1],
                                   A_chi=_med([r["settle_chi"] for r in sel]), B_chi=_med([r["band_chi"] for r in sel]))
            s = summary[(k, m)]
            a_txt = f"{_f(s['A_med'])} ({_f(a_lo)}-{_f(a_hi)})" + (f", {nan_a} not settled" if nan_a else "")
            fl_txt = "/".join(f"{100 * x:.0f}%" if math.isfinite(x) else "-" for x in fl)
            lines.append(f"| {k[0]} {k[2]} -> {k[3]} | {m} | {fin} | {a_txt} | {fl_txt} | "
                         f"{_f(s['B_med'])} ({_f(b_lo)}-{_f(b_hi)}) | {_f(s['A_chi'])} | {_f(s['B_chi'])} |")
    return lines, summary


def plot_traces(runs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    orders = sorted({o for (_, o) in runs})
    models = [m for m in MODELS if any((m, o) in runs for o in orders)]
    fig, axes = plt.subplots(len(models), len(orders), figsize=(6.5 * len(orders), 1.9 * len(models)),
                             squeeze=False, sharex="col")
    for j, o in enumerate(orders):
        for i, m in enumerate(models):
            ax = axes[i, j]
            run = runs.get((m, o))
            if run is None:
                ax.axis("off")
                continue
            for r in range(run["theta"].shape[0]):
                ax.plot(run["t"], run["theta"][r], lw=0.6, alpha=0.8)
            for k, st in enumerate(run["starts"]):
                ax.axvline(st, color="k", lw=0.8, ls="--")
                ax.text(st, 1.45, " " + run["order"][k] + f" ({LAMBDA_OF[run['order'][k]]:g})", fontsize=7,
                        va="top")
            ax.set_ylim(-1.65, 1.65)
            ax.set_ylabel(("psi" if m in ("LTV", "DBPVM") else "theta") + " [rad]\n" + m, fontsize=8)
            if i == len(models) - 1:
                ax.set_xlabel("t [s]")
            if i == 0:
                ax.set_title(f"{o}: S = {S_SWITCH:g}, Lambda set by omega/s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_periods(prows, ltv_curve, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {"sweep_noise_q6": ("o", "C0"), "sweep_nonoise_q4_leading": ("s", "C1"),
              "sweep_nonoise_q4_second": ("^", "C2"), "run_q6": ("D", "C3"), "run_q4": ("D", "C3")}
    for src, (mk, c) in styles.items():
        sel = [r for r in prows if r["source"] == src and r["regime"] == TU and abs(r["Delta"] - 0.64) < 1e-9]
        if sel:
            a1.plot([r["Lambda"] for r in sel], [r["ratio"] for r in sel], mk, color=c, ms=4, ls="none",
                    label=f"{src} (TU)")
    if ltv_curve:
        a1.plot([x for x, _ in ltv_curve], [y for _, y in ltv_curve], "k-", lw=1, label="LTV (S = 30)")
    a1.axhline(1.0, color="gray", ls=":")
    a1.set_xscale("log")
    a1.set_xticks([1.5, 2, 3, 4, 6, 10, 20])
    a1.set_xticklabels(["1.5", "2", "3", "4", "6", "10", "20"])
    a1.minorticks_off()
    a1.set_xlabel("Lambda")
    a1.set_ylabel("TU period / (2 pi/omega)")
    a1.legend(fontsize=7)
    for reg, c in ((TR, "C1"), (TU, "C0")):
        sel = [r for r in prows if r["regime"] == reg and math.isfinite(r["cv_realizations"])]
        a2.plot([r["Lambda"] for r in sel], [r["cv_realizations"] for r in sel], "o", color=c, ms=4, alpha=0.6,
                label=f"{NAMES[reg]}: across realisations")
        sel = [r for r in prows if r["regime"] == reg and math.isfinite(r["cv_cycles"])]
        a2.plot([r["Lambda"] for r in sel], [r["cv_cycles"] for r in sel], "x", color=c, ms=7,
                label=f"{NAMES[reg]}: cycle to cycle (runs)")
    a2.set_xlabel("Lambda")
    a2.set_ylabel("coefficient of variation of the period")
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------ the study
def rule_b_null(runs):
    """Rule B applied to the stationary second half of every noisy TR segment as if a switch had happened at its
    start: what rule B gives without any transient (the thermal excursions alone), in P."""
    out = []
    for (m, o), r in runs.items():
        if m != "spectral_noise":
            continue
        for k, name in enumerate(r["order"]):
            if name != "TR" or k == 0:
                continue
            a, b = r["starts"][k], r["starts"][k] + r["durations"][k]
            sel = (r["t"] >= a + 0.5 * (b - a)) & (r["t"] <= b)
            P = flow_period(S_SWITCH, LAMBDA_OF["TR"])
            for i in range(r["theta"].shape[0]):
                out.append(settling_times(r["theta"][i, sel], SAMPLE_S, P)["band"] / P)
    return out


def tr_baseline(runs):
    """Cycle-to-cycle CV of the TR detector on the noise-free TR segments (second half) of part 1."""
    out = {}
    for (m, o), r in runs.items():
        if m == "spectral_noise":
            continue
        for k, name in enumerate(r["order"]):
            if name != "TR":
                continue
            a, b = r["starts"][k], r["starts"][k] + r["durations"][k]
            sel = (r["t"] >= a + 0.5 * (b - a)) & (r["t"] <= b)
            d = cycle_durations_tr(r["theta"][0, sel], SAMPLE_S)
            out[(m, o)] = (cv(d), float(np.mean(d)) / flow_period(S_SWITCH, LAMBDA_OF["TR"]) if d.size else math.nan,
                           int(d.size))
    return out


def run(quick: bool, out: str, log=print, q_max: int | None = None, ensemble: int | None = None,
        hydrodynamics: str = "leading") -> dict:
    import xarray as xr

    w0, c0 = time.perf_counter(), time.process_time()
    os.makedirs(out, exist_ok=True)
    q = q_max or (4 if quick else 6)
    ens = ensemble or (2 if quick else 4)
    seg = 5.0 if quick else 12.0
    orders = QUICK_ORDERS if quick else ORDERS
    runs, rows, walls = {}, [], {}
    with tempfile.TemporaryDirectory(prefix="hv_transients_") as work:
        for oname, order in orders.items():
            for m in MODELS:
                if m.startswith("spectral"):
                    r = spectral_switch_run(order, m == "spectral_noise", q, ens, 5, seg, work, hydrodynamics)
                else:
                    r = reduced_switch_run(m, order, seg)
                r["order"] = order
                runs[(m, oname)] = r
                walls[(m, oname)] = r["wall"]
                rows += analyse_switches(r, order, m, oname)
                log(f"{oname} {m}: {r['wall']:.1f} s, steps {r['steps']}")
        prows = stored_periods(PHASE_FILES[hydrodynamics])
        if not quick:
            for (S, L, D) in PERIOD_RUNS_FULL:
                pr = period_run(S, L, D, q, 3, 11, 16.0, work, hydrodynamics)
                prows.append(pr)
                log(f"period run S {S:g} Lambda {L:g} Delta {D:g}: {pr['regimes']} ratio {pr['ratio']:.3f} "
                    f"cv {pr['cv_cycles']:.3f} ({pr['wall']:.1f} s)")
    ltv_curve = []
    for L in (1.6, 1.8, 2.0, 2.4, 3.0, 4.0, 6.0, 10.0, 20.0):
        v, name = ltv_period_ratio(S_SWITCH, L)
        if name == "TU":
            ltv_curve.append((L, v))
    baseline = tr_baseline(runs)
    b_null = rule_b_null(runs)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0

    # ---------------- files
    ds = _annotate(_rows_to_dataset(rows, "record"))
    ds.attrs.update(title="study 5: settling after abrupt flow changes (studies/transients.py)",
                    S=S_SWITCH, excess_area=EXCESS_AREA, q_max=q, ensemble=ens, segment_periods=seg,
                    hydrodynamics=hydrodynamics,
                    Lambda_TT=LAMBDA_OF["TT"], Lambda_TR=LAMBDA_OF["TR"], Lambda_TU=LAMBDA_OF["TU"],
                    tau_s=tau_of(S_SWITCH, 1.0), chi=chi_of(S_SWITCH), mode="quick" if quick else "full",
                    wall_s=wall, settling_rules=__doc__.split("What is computed")[1].split("2. **Periods")[0])
    ds.to_netcdf(os.path.join(out, "transients.nc"))
    tr = {}
    for (m, o), r in runs.items():
        tr[f"theta_{m}_{o}"] = xr.DataArray(r["theta"].astype(np.float32), dims=("realization_" + m, f"time_{o}_{m}"),
                                            attrs={"units": "rad",
                                                   "long_name": f"theta ({m}; psi for the reduced models), {o}"})
        tr[f"time_{m}_{o}"] = xr.DataArray(r["t"], dims=(f"time_{o}_{m}",), attrs={"units": "s"})
        tr[f"segment_start_{m}_{o}"] = xr.DataArray(r["starts"], dims=(f"segment_{o}",), attrs={"units": "s"})
    xr.Dataset(tr, attrs={"orders": str({k: list(v) for k, v in orders.items()}),
                          "Lambda": str(LAMBDA_OF)}).to_netcdf(os.path.join(out, "transient_traces.nc"))
    pds = _annotate(_rows_to_dataset(prows, "point"))
    pds.attrs["title"] = "study 5: periods against 2 pi/omega (studies/transients.py)"
    pds.to_netcdf(os.path.join(out, "periods.nc"))
    plot_traces(runs, os.path.join(out, "transients.png"))
    plot_periods(prows, ltv_curve, os.path.join(out, "periods.png"))

    res = dict(rows=rows, prows=prows, ltv_curve=ltv_curve, wall=wall, cpu=cpu, q_max=q, ensemble=ens,
               hydrodynamics=hydrodynamics,
               seg_periods=seg, walls=walls, runs=runs, baseline=baseline, b_null=b_null)
    res["conclusion"] = conclusion(rows, prows)
    write_md(out, res, quick)
    return res


def conclusion(rows, prows):
    """Numbers the test and the verdicts use: per model the rule A / B settling times over all switches and
    realisations (median, max, fraction within one period), how often the intended regime was reached; the
    TU ratios at the largest Lambda; the TR and TU cycle-to-cycle CVs of the runs."""
    c = {}
    for m in MODELS:
        sel = [r for r in rows if r["model"] == m]
        if not sel:
            continue
        A = np.array([r["settle_P"] for r in sel], float)
        B = np.array([r["band_P"] for r in sel], float)
        c[m] = dict(A_max=float(np.nanmax(A)) if np.isfinite(A).any() else math.nan,
                    A_median=_med(A), B_median=_med(B), B_max=float(np.nanmax(B)) if np.isfinite(B).any() else math.nan,
                    A_within_1P=float(np.mean(np.nan_to_num(A, nan=np.inf) <= 1.0)),
                    B_within_1P=float(np.mean(np.nan_to_num(B, nan=np.inf) <= 1.0)),
                    A_chi_max=float(np.nanmax([r["settle_chi"] for r in sel])),
                    B_chi_max=float(np.nanmax([r["band_chi"] for r in sel])),
                    not_settled=int(np.sum(~np.isfinite(A))), reached=float(np.mean([r["reached"] for r in sel])),
                    n=len(sel))
    tu = [r for r in prows if r["regime"] == TU and math.isfinite(r["ratio"]) and abs(r["Delta"] - 0.64) < 1e-9]
    if tu:
        big = max(tu, key=lambda r: r["Lambda"])
        c["tu_ratio_at_largest_Lambda"] = (big["Lambda"], big["ratio"], big["source"])
    runs_ = [r for r in prows if r["source"].startswith("run_")]
    for reg in (TR, TU):
        v = [r["cv_cycles"] for r in runs_ if r["regime"] == reg and math.isfinite(r["cv_cycles"])]
        c[f"cv_cycles_{NAMES[reg]}"] = (float(np.median(v)), float(min(v)), float(max(v))) if v else None
    return c


def _sweep_lines(prows):
    """The stored noisy sweep, aggregated over S per Lambda: TU ratio and the CV across realisations."""
    sw = [r for r in prows if r["source"] == "sweep_noise_q6"]
    L = ["| Lambda | TU points (of 12 S) | TU period/(2 pi/omega) median (range) | TU CV across realisations median "
         "| TR points | TR period/(2 pi/omega) median (range) | TR CV across realisations median | rank corr. of "
         "TU ratio with S |", "|---|---|---|---|---|---|---|---|"]
    for Lm in sorted({r["Lambda"] for r in sw}):
        tu = [r for r in sw if r["Lambda"] == Lm and r["regime"] == TU and math.isfinite(r["ratio"])]
        trr = [r for r in sw if r["Lambda"] == Lm and r["regime"] == TR and math.isfinite(r["ratio"])]
        if not tu and not trr:
            continue

        def agg(rr, key, d=3):
            v = [r[key] for r in rr if math.isfinite(r[key])]
            return (f"{np.median(v):.{d}f} ({min(v):.{d}f}-{max(v):.{d}f})" if v else "-"), \
                (f"{np.median(v):.{d}f}" if v else "-")

        rho, n = spearman([r["S"] for r in tu], [r["ratio"] for r in tu])
        L.append(f"| {Lm:.2f} | {len(tu)} | {agg(tu, 'ratio')[0]} | {agg(tu, 'cv_realizations')[1]} | {len(trr)} | "
                 f"{agg(trr, 'ratio')[0]} | {agg(trr, 'cv_realizations')[1]} | "
                 f"{(f'{rho:+.2f} ({n})' if math.isfinite(rho) else '-')} |")
    return L


def _into(rows, models, to):
    return [r for r in rows if r["model"] in models and r["to"] == to]


def verdicts(res):
    c = res["conclusion"]
    rows, prows = res["rows"], res["prows"]
    out = ["## Verdicts (generated from the numbers above)\n"]
    sn, nf, ltv, db = (c.get(m) for m in MODELS)
    if sn:
        ok = sn["A_within_1P"] >= 0.75 and sn["reached"] >= 0.9
        late = [r for r in rows if r["model"] == "spectral_noise" and r["settle_P"] > 1.0]
        miss = [r for r in rows if r["model"] == "spectral_noise" and not r["reached"]]
        exc = []
        if late:
            exc.append("rule A beyond 1 P in " + ", ".join(f"{r['frm']} -> {r['to']} ({r['settle_P']:.1f} P, flicker "
                                                            f"{100 * r['flicker']:.0f} %)" for r in late))
        if miss:
            exc.append("intended regime not reached in " + ", ".join(
                f"{r['frm']} -> {r['to']} (final {NAMES[r['final']]})" for r in miss))
        out.append(f"* **With noise, the new regime within about one period.** Spectral model with noise: rule A "
                   f"settles within 1 P in {100 * sn['A_within_1P']:.0f} % of the {sn['n']} switch-realisations "
                   f"(median {_f(sn['A_median'])} P, longest {_f(sn['A_max'])} P), the intended regime reached in "
                   f"{100 * sn['reached']:.0f} %; rule B (mean and std of theta within their late range) median "
                   f"{_f(sn['B_median'])} P, longest {_f(sn['B_max'])} P. "
                   + ("**Agrees** in the median and in most realisations" if ok else "**Partly disagrees**")
                   + (("; exceptions: " + "; ".join(exc)) if exc else "") + ".")
    if ltv:
        slow = [r for r in rows if r["model"] in ("LTV", "DBPVM", "spectral_nonoise") and r["settle_P"] > 1.0]
        sw_slow = sorted({f"{r['frm']} -> {r['to']}" for r in slow})
        fast = [r for r in rows if r["model"] in ("LTV", "DBPVM", "spectral_nonoise") and r["to"] in ("TT", "TU")]
        fastA = max((r["settle_P"] for r in fast), default=math.nan)
        fastB = max((r["band_P"] for r in fast), default=math.nan)
        fastB_chi = max((r["band_chi"] for r in fast), default=math.nan)
        trr = _into(rows, ("LTV", "DBPVM", "spectral_nonoise"), "TR")
        out.append(f"* **Without noise, transients of order 1/chi** (tau/chi = {tau_of(S_SWITCH, 1) / chi_of(S_SWITCH):.0f} s "
                   f"here). LTV: rule A at most {_f(ltv['A_max'])} P = {_f(ltv['A_chi_max'])} tau/chi, rule B at most "
                   f"{_f(ltv['B_max'])} P = {_f(ltv['B_chi_max'])} tau/chi; DBPVM rule A at most "
                   f"{_f(db['A_max']) if db else '-'} P, rule B at most {_f(db['B_max']) if db else '-'} P; the "
                   f"noise-free spectral model rule A at most {_f(nf['A_max']) if nf else '-'} P, rule B at most "
                   f"{_f(nf['B_max']) if nf else '-'} P. Noise-free switches with rule A beyond one period: "
                   f"{', '.join(sw_slow) if sw_slow else 'none'}. "
                   + (f"Into TT and TU every noise-free model settles within {_f(fastA)} P by rule A and "
                      f"{_f(fastB)} P = {_f(fastB_chi)} tau/chi by rule B; " if fast else "")
                   + (f"into TR (Lambda {LAMBDA_OF['TR']}) rule B takes "
                      + ", ".join(f"{r['model']} {r['frm']} -> TR {r['band_P']:.1f} P = {r['band_chi']:.1f} tau/chi"
                                  for r in trr) + ". " if trr else "")
                   + ("**Agrees** (at most a few tau/chi)" if ltv["B_chi_max"] <= 3.0 else
                      (f"**Agrees only loosely**: from 0 to {ltv['B_chi_max']:.0f} tau/chi (LTV, rule B)"
                       if ltv["B_chi_max"] <= 10 else f"**Disagrees**: LTV's longest transient is "
                                                      f"{ltv['B_chi_max']:.1f} tau/chi"))
                   + ", but the transient depends on the switch far more than on chi: "
                   + ("long only into trembling, where the noise-free models first tumble a few times and then "
                      "approach the small cycle slowly." if sw_slow == ["TT -> TR"] or not fast
                      else "see the table."))
    if sn and nf:
        med_n = _med([r["settle_P"] for r in _into(rows, ("spectral_noise",), "TR")])
        med_f = _med([r["settle_P"] for r in _into(rows, ("spectral_nonoise", "LTV"), "TR")])
        bn = _med([r["band_P"] for r in _into(rows, ("spectral_noise",), "TR")])
        bf = _med([r["band_P"] for r in _into(rows, ("spectral_nonoise",), "TR")])
        out.append(f"* **Noise against no noise** (switches into TR): rule A median {_f(med_n)} P with noise against "
                   f"{_f(med_f)} P for the noise-free spectral model and LTV; rule B median {_f(bn)} P with noise, "
                   f"{_f(bf)} P without (spectral). "
                   + ("By the regime rule noise shortens the approach to trembling in this small ensemble"
                      if med_n < med_f else "Noise does not shorten it by rule A")
                   + "; rule B does not separate them, because with noise it is set by thermal excursions (its null "
                     "above).")
    runs_tu = sorted([r for r in prows if r["source"].startswith("run_") and r["regime"] == TU
                      and abs(r["Delta"] - 0.64) < 1e-9 and r["S"] == S_SWITCH], key=lambda r: r["Lambda"])
    big = c.get("tu_ratio_at_largest_Lambda")
    sw = [r for r in prows if r["source"] == "sweep_noise_q6"]
    sw_tu = [r for r in sw if r["regime"] == TU and math.isfinite(r["ratio"])]
    if runs_tu:
        txt = ", ".join(f"{r['Lambda']:g}: {r['ratio']:.3f}" for r in runs_tu)
        within = [r["Lambda"] for r in runs_tu if abs(r["ratio"] - 1) < 0.02]
        agree = abs(runs_tu[-1]["ratio"] - 1.0) < 0.02
        out.append(f"* **TU periods approach 2 pi/omega at large Lambda.** Noisy spectral runs at S = 30, "
                   f"period/(2 pi/omega) at Lambda {txt}; the stored sweep gives "
                   f"{min(r['ratio'] for r in sw_tu):.2f}-{max(r['ratio'] for r in sw_tu):.2f} at Lambda "
                   f"{min(r['Lambda'] for r in sw_tu):.2f}-{max(r['Lambda'] for r in sw_tu):.2f}. "
                   + (f"**Agrees**: the ratio falls towards 1 and is within 2 % of it from Lambda {min(within):g} on."
                      if agree and within else "**Disagrees**: the ratio does not reach 1 within 2 %."))
    elif big:
        out.append(f"* **TU periods approach 2 pi/omega.** At the largest Lambda available here ({big[0]:.2f}, "
                   f"{big[2]}) the ratio is {big[1]:.3f} (the full mode adds Lambda up to 10).")
    cvtr, cvtu = c.get("cv_cycles_TR"), c.get("cv_cycles_TU")
    cv_sw = {reg: _med([r["cv_realizations"] for r in sw if r["regime"] == reg]) for reg in (TR, TU)}
    own = [r for r in prows if r["source"].startswith("run_")]
    cv_real = {reg: _med([r["cv_realizations"] for r in own if r["regime"] == reg]) for reg in (TR, TU)}
    if cvtr and cvtu:
        base = res.get("baseline", {})
        btxt = ", ".join(f"{m} {o}: {v[0]:.3f}" for (m, o), v in base.items() if math.isfinite(v[0]))
        out.append(f"* **TR periods scatter widely.** Cycle to cycle (new runs), TR CV median {cvtr[0]:.2f} "
                   f"({cvtr[1]:.2f}-{cvtr[2]:.2f}) against TU {cvtu[0]:.3f} ({cvtu[1]:.3f}-{cvtu[2]:.3f}); the same "
                   f"TR detector on the noise-free TR cycles: {btxt or '-'}. Across realisations the CV of the "
                   f"mean periods is TR {_f(cv_real[TR], 3)} and TU {_f(cv_real[TU], 3)} (new runs, medians), "
                   f"TR {_f(cv_sw[TR], 3)} and TU {_f(cv_sw[TU], 3)} (stored sweep, medians). "
                   + ("**Agrees** for the individual oscillations (TR's cycle-to-cycle CV is "
                      f"{cvtr[0] / cvtu[0]:.0f} times TU's, and noise free it is near zero, so the scatter is thermal)"
                      if cvtr[0] > 5 * cvtu[0] else "**Disagrees**: TR's scatter is not much larger than TU's")
                   + ("; the realisations' mean periods scatter less" if cv_real[TR] < 0.5 * cvtr[0] else "")
                   + ". The TR cycle CV depends on the detector's threshold (h = std/4 in the table).")
    # Delta and S
    def pick(S, L, D):
        for r in own:
            if r["S"] == S and r["Lambda"] == L and abs(r["Delta"] - D) < 1e-9:
                return r
        return None
    items = []
    for L in (LAMBDA_OF["TR"], LAMBDA_OF["TU"]):
        rr = [pick(S_SWITCH, L, D) for D in (0.36, 0.64, 1.0)] + [pick(10.0, L, 0.64)]
        if all(rr):
            items.append(f"Lambda {L:g}: Delta 0.36/0.64/1.0 -> " + "/".join(f"{r['ratio']:.3f} ({r['regimes']})"
                                                                        for r in rr[:3])
                         + f"; S 10 against 30 -> {rr[3]['ratio']:.3f} against {rr[1]['ratio']:.3f}")
    trend = []
    for Lm in sorted({r["Lambda"] for r in sw_tu}):
        tu = sorted([r for r in sw_tu if r["Lambda"] == Lm], key=lambda r: r["S"])
        if len(tu) >= 6:
            rho = spearman([r["S"] for r in tu], [r["ratio"] for r in tu])[0]
            k = max(1, len(tu) // 3)
            lo = float(np.mean([r["ratio"] for r in tu[:k]]))
            hi = float(np.mean([r["ratio"] for r in tu[-k:]]))
            trend.append((Lm, rho, lo, hi, tu[0]["S"], tu[k - 1]["S"], tu[-k]["S"], tu[-1]["S"]))
    if items or trend:
        neg = sum(1 for t in trend if t[1] < -0.4)
        txt = ("* **No correlation of the periods (in units of 2 pi/omega) with Delta or S.** " + ". ".join(items)
               + (". " if items else ""))
        if trend:
            txt += ("Stored sweep, TU at fixed Lambda, rank correlation of the ratio with S and the mean ratio of the "
                    "smallest third of S against the largest third: " + "; ".join(
                        f"Lambda {t[0]:.2f}: {t[1]:+.2f}, {t[2]:.3f} (S {t[4]:.3g}-{t[5]:.3g}) -> {t[3]:.3f} "
                        f"(S {t[6]:.3g}-{t[7]:.3g})" for t in trend) + ". ")
            txt += (f"**Disagrees weakly for S**: at {neg} of {len(trend)} Lambda values the TU ratio falls with S "
                    "(rank correlation below -0.4), by a few per cent over S = 4-60; "
                    if neg >= len(trend) / 2 else "**Agrees for S** within the scatter; ")
        dtx = []
        for L in (LAMBDA_OF["TR"], LAMBDA_OF["TU"]):
            rr = [x for x in (pick(S_SWITCH, L, D) for D in (0.36, 0.64, 1.0)) if x is not None]
            pure = [x for x in rr if len(set(x["regimes"])) == 1 and math.isfinite(x["ratio"])]
            mixed = [x for x in rr if len(set(x["regimes"])) > 1]
            if len(pure) >= 2:
                v = [x["ratio"] for x in pure]
                spread = (max(v) - min(v)) / np.mean(v)
                cvr = max(x["cv_realizations"] for x in pure)
                dtx.append(f"Lambda {L:g}: the ratio differs by {100 * spread:.1f} % between Delta "
                           + "/".join("%g" % x["Delta"] for x in pure)
                           + f" (CV across realisations up to {100 * cvr:.1f} %: "
                           + ("within the scatter" if spread <= 2 * cvr else "beyond the scatter") + ")"
                           + (f"; Delta {'/'.join('%g' % x['Delta'] for x in mixed)} is mixed ({mixed[0]['regimes']}), "
                              f"ratio {mixed[0]['ratio']:.2f}: near the TR/TU boundary, which moves with Delta"
                              if mixed else ""))
        if dtx:
            txt += "for Delta (new runs, S 30): " + "; ".join(dtx) + ". "
        txt += "The period in seconds scales with 1/s at fixed Lambda, trivially."
        out.append(txt)
    hl, hd = hopf_points("ltv", S_SWITCH), hopf_points("dbpvm", S_SWITCH)
    near = LAMBDA_OF["TR"] - max(hl + hd, default=math.nan)
    where = ("lies just above" if 0.0 <= near <= 0.1 else
             f"lies {near:+.2f} from the highest of") if math.isfinite(near) else "is compared with"
    out.append("\nWhat is not solid: a few noisy realisations per switch (one realisation is a "
               f"{100 / max(1, res['ensemble']):.0f} % step); one S, one vesicle, one Lambda per regime (the TR flow "
               f"{LAMBDA_OF['TR']} {where} the Hopf points, LTV {', '.join(f'{x:.3f}' for x in hl)}, DBPVM "
               f"{', '.join(f'{x:.3f}' for x in hd)} at S = {S_SWITCH:g}; LTV trembles only up to about 1.52 "
               "there (README findings), so every TR flow of LTV is close to a bifurcation, and the regimes' edges "
               "differ between the models, so one Lambda per regime sits at a different distance from each "
               "model's edges); the settling rules are resolved to "
               "P/10, and rule A inherits the rule's coarseness (a window is TR once part of it trembles).")
    return out


def write_md(out, res, quick):
    rows, prows = res["rows"], res["prows"]
    L = []
    L.append("# Study 5: transients after abrupt flow changes, and the TR / TU periods\n")
    hydro = res.get("hydrodynamics", "leading")
    flag = "" if hydro == "leading" else f" --hydrodynamics {hydro}"
    flag += "".join(f" --lambda-{k.lower()} {LAMBDA_OF[k]:g}" for k in ("TR", "TU")
                    if LAMBDA_OF[k] != DEFAULT_LAMBDA_OF[k])
    L.append(("**Quick mode** (" if quick else "") + f"`python studies/transients.py{' --quick' if quick else ''}{flag}`"
             + (")" if quick else "") + f" ({hydro}-order hydrodynamics in the spectral runs)" + f": wall {res['wall']:.0f} s, CPU {res['cpu']:.0f} s (time.perf_counter / "
             "process_time) on a shared 2-core machine (other jobs running), kernels cached.\n")
    L.append(f"Vesicle Delta = {EXCESS_AREA}, lambda = 1, r0 = 10 um, kappa = 25 kT, eta = 10 mPa s; four-roll mill at "
             f"S = {S_SWITCH:g} (s = {strain_rate(S_SWITCH):.4f} 1/s, chi = {chi_of(S_SWITCH):.2f}, tau = "
             f"{tau_of(S_SWITCH, 1):.0f} s, tau/chi = {tau_of(S_SWITCH, 1) / chi_of(S_SWITCH):.1f} s); Lambda TT "
             f"{LAMBDA_OF['TT']} (2 pi/omega = {flow_period(S_SWITCH, LAMBDA_OF['TT']):.0f} s), TR {LAMBDA_OF['TR']} "
             f"({flow_period(S_SWITCH, LAMBDA_OF['TR']):.0f} s), TU {LAMBDA_OF['TU']} "
             f"({flow_period(S_SWITCH, LAMBDA_OF['TU']):.0f} s). Segments of {res['seg_periods']:g} flow periods; "
             f"spectral model q_max {res['q_max']}, {res['ensemble']} realisations with noise, one without. "
             "P below is the new segment's flow period 2 pi/omega.\n")
    L.append("Settling rules (docstring of studies/transients.py): **A** -- every one-period window (started every "
             "P/10) from then on gets the segment's final regime by the experiments' rule; **flicker** -- the "
             "fraction of windows after the first one with the final regime that do not have it; **B** -- the "
             "one-period running mean and std of theta stay within their last-quarter range +- 0.05 rad (at most "
             f"{LATE_FRACTION * (res['seg_periods'] - WINDOW_PERIODS):.2f} P by construction). Final regime per "
             "realisation: the rule over the segment's second half (T/R/U for TT/TR/TU).\n")
    lines, summary = switch_table(rows, MODELS)
    L += lines
    L.append("")
    res["summary"] = summary
    c = res["conclusion"]
    L.append("Over all switches (rule A, in P): " + "; ".join(
        f"{m} median {_f(c[m]['A_median'])}, max {_f(c[m]['A_max'])}, within 1 P {100 * c[m]['A_within_1P']:.0f} %, "
        f"intended regime reached {c[m]['reached'] * 100:.0f} %" for m in MODELS if m in c) + ".\n")
    L.append("Rule B (in P): " + "; ".join(f"{m} median {_f(c[m]['B_median'])}, max {_f(c[m]['B_max'])}"
                                           for m in MODELS if m in c) + ".\n")
    sn = [r for r in rows if r["model"] == "spectral_noise" and r["final"] != {"TT": TT, "TR": TR, "TU": TU}[r["to"]]]
    for r in sn:
        ok = [x for x in rows if x["model"] == "spectral_noise" and x["order"] == r["order"] and x["switch"] == r["switch"]
              and x["final"] == {"TT": TT, "TR": TR, "TU": TU}[x["to"]]]
        L.append(f"Not reached: {r['order']} {r['frm']} -> {r['to']}, realisation {r['realization']}: final "
                 f"{NAMES[r['final']]}, rms theta {r['theta_rms_late']:.2f} rad, <A_2> {r['A2_late_um']:.2f} um over the "
                 f"second half (the realisations that reached it: <A_2> "
                 + ", ".join("%.2f" % x["A2_late_um"] for x in ok) + " um).\n")
    if res.get("b_null"):
        bn = res["b_null"]
        L.append(f"Null of rule B: applied to the stationary second half of each noisy TR segment (as if a switch "
                 f"had happened at its start; {res['seg_periods'] / 2:g} P long, so at most about "
                 f"{LATE_FRACTION * (res['seg_periods'] / 2 - WINDOW_PERIODS):.2f} P) it gives "
                 + ", ".join(f"{x:.2f}" for x in bn) + " P: with noise, rule B is set by the last thermal "
                 "excursion (a flip) outside the late range, not by a transient.\n")
    L.append("Run times of the switch scenes [s]: " + ", ".join(f"{m} {o} {w:.1f}" for (m, o), w in res["walls"].items()
                                                               if w) + ". Figure: `transients.png` (theta or psi "
             "across the switches, every realisation).\n")
    # periods
    L.append("## Periods against 2 pi/omega\n")
    own = [r for r in prows if r["source"].startswith("run_")]
    if own:
        L.append(f"New runs (noisy spectral model q_max {res['q_max']}, 3 realisations, 16 flow periods, first 20 % "
                 "left out; regime letters per realisation; period: the run's `period` of the majority regime):\n")
        L.append("| S | Delta | Lambda | regimes | period / (2 pi/omega) | CV across realisations | CV cycle to cycle "
                 "(cycles) | same, h = std/4 | mean cycle / (2 pi/omega) | wall [s] |")
        L.append("|---|---|---|---|---|---|---|---|---|---|")
        for r in sorted(own, key=lambda r: (r["regime"], r["Delta"], r["S"], r["Lambda"])):
            L.append(f"| {r['S']:g} | {r['Delta']:.2f} | {r['Lambda']:g} | {r['regimes']} | {_f(r['ratio'], 3)} | "
                     f"{_f(r['cv_realizations'], 3)} | {_f(r['cv_cycles'], 3)} ({r['n_cycles']}) | "
                     f"{_f(r['cv_cycles_h4'], 3)} | {_f(r['ratio_cycles'], 3)} | {_f(r['wall'], 1)} |")
        L.append("")
    phase = os.path.relpath(PHASE_FILES[hydro], os.path.dirname(HERE))
    L.append(f"Stored noisy sweep (`{phase}`, q_max 6, S = 4..60), aggregated over S; the points are in "
             "`periods.nc`:\n")
    L += _sweep_lines(prows)
    L.append("")
    for name in ("leading", "second"):
        hh = [r for r in prows if r["source"] == f"sweep_nonoise_q4_{name}" and r["regime"] == TU]
        if hh:
            L.append(f"Noise-free l = 2, 4 sweep ({name} order, S = 30), TU period/(2 pi/omega): "
                     + ", ".join(f"{r['Lambda']:.2f}: {r['ratio']:.3f}" for r in hh) + ".\n")
    L.append("LTV's exact TU period / (2 pi/omega) at S = 30: " + ", ".join(f"{x:g}: {y:.3f}"
                                                                        for x, y in res["ltv_curve"]) + ".\n")
    base = res.get("baseline", {})
    if base:
        L.append("TR detector on the noise-free TR segments of part 1 (second half): " + ", ".join(
            f"{m} {o}: CV {v[0]:.3f}, mean cycle {v[1]:.3f} P ({v[2]} cycles)" for (m, o), v in base.items()) + ".\n")
    L.append("Figure: `periods.png`.\n")
    L += verdicts(res)
    with open(os.path.join(out, "transients.md"), "w") as fh:
        fh.write("\n".join(L) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="q_max 4, one switch, stored sweeps only (< 60 s)")
    ap.add_argument("--out", default=None, help="output folder (default studies/results/transients; with --quick its "
                    "quick/, so that a quick run never replaces the committed results)")
    ap.add_argument("--hydrodynamics", choices=("leading", "second"), default="leading",
                    help="the spectral runs' model.hydrodynamics (default folder studies/results/transients_second "
                         "for second)")
    for k in ("TR", "TU"):
        ap.add_argument(f"--lambda-{k.lower()}", type=float, default=LAMBDA_OF[k],
                        help=f"Lambda of the {k} segments (default {LAMBDA_OF[k]:g}: mid-regime of the leading "
                             "order's diagram; another order's edges call for its own)")
    a = ap.parse_args(argv)
    LAMBDA_OF.update(TR=a.lambda_tr, TU=a.lambda_tu)      # the switch flows of this run (written in the results)
    folder = "transients" if a.hydrodynamics == "leading" else f"transients_{a.hydrodynamics}"
    a.out = a.out or os.path.join(HERE, "results", folder, *(("quick",) if a.quick else ()))
    res = run(a.quick, a.out, hydrodynamics=a.hydrodynamics)
    print(f"wrote {a.out} in {res['wall']:.1f} s")


if __name__ == "__main__":
    main()
