"""Shapes and fluctuation spectra per regime, against the experiments' observations (study 4).

Stage: a study on top of the run and its analysis (run on demand, not a test).

What is computed
----------------
The experiments' example vesicles with lambda = 1 (docs/physics.md section 5, "Example vesicles": excess
area 0.64, 1.16, 0.71, 1.13), r0 = 10 um, kappa = 25 kT, eta = 10 mPa s, 295 K, simulated with
:func:`harmonicvesicle.runtime.run.run_scene` (q_max 6, odd and out-of-plane modes, thermal noise, ``model.energy =
"auto"``, i.e. exact geometry at these excess areas, every other default: the accuracy-chosen step, the
sample interval tied to the flow, skip fraction 0.2). One scene per vesicle with three flow segments at
S = 10, chosen from the project's own findings (README "Findings", studies/results/spectral_phase_diagram):

* TT: simple shear, omega/s = 1 (Lambda = 0.57, 0.60, 0.75, 0.76 for Delta = 0.64, 0.71, 1.13, 1.16; the
  spectral model with noise leaves TT near Lambda 1.0);
* TR: Lambda = 1.45 (the rule-TR band is 1.00-1.80 at S = 10, the noise-free trembling cycle 1.42-1.50);
* TU: Lambda = 3.0 (the TU fraction passes 1/2 at Lambda 1.9-2.2).

Each segment lasts a whole number of flow periods 2 pi/omega. The regime each realisation actually reaches
is read from the file (``regime``, ``regime_fraction``); every number below is grouped by that realised
regime, never by the intended one. Also run: Delta = 0.64 in shear at S = 114.11 (the experiments'
spectra vesicle, TT), and the intermittent point S = 4.7, Lambda = 1.59 (Delta 0.64 and 1.16) with windows
of one flow period (``run.regime_window_periods = 1``).

Per realisation and segment (from the file): <A_q> (q = 0..8), the fluctuation spectrum <(A_q - <A_q>)^2>,
eps(q) with the run's tension (``eps_thermal``), its exact projection (``eps_projected``), the simulated 3D
spectrum projected (``eps_projected_simulated``), and here also eps(q) with the experiments' large-S tension
0.77 S sqrt(Delta) and the zero-tension law r0^2 kT/(kappa q^4). Measured/model ratios are geometric means
over q = 3..6 (q_max = 6: the contour harmonics q > 6 have no linear mode of their own), and the exponent of
a power law fitted to the fluctuation spectrum over q = 3..6. In TR: the zero-lag correlations of A_2 with
A_3 and with theta, and the fraction of the A_2 minima that have an A_3 maximum (a theta minimum) within a
tenth of the period, beside the fraction expected by chance. Intermittency: fractions of time, switches and
mean dwell times per realisation.

Usage::

    python studies/shapes_spectra.py --quick     # q_max 4, Delta 0.64 only, short runs: well under a minute
    nice -n 10 python studies/shapes_spectra.py  # the committed results (about 10 minutes on a shared 2-core machine)
    nice -n 10 python studies/shapes_spectra.py --hydrodynamics second --lambda-tr 2.0 --lambda-tu 4.0

``--hydrodynamics second`` runs the same scenes with second-order hydrodynamics (the shape-dependent mobility
with its noise, the strain x shape terms and the spin), keeping the vesicles that the mobility validity map
admits at q_max 6 (excess area <= 1.0: Delta 0.64 and 0.71, the intermittent point at 0.64); its results go
to studies/results/shapes_spectra_second. ``--lambda-tr`` / ``--lambda-tu`` move the TR and TU segments: the
defaults sit mid-regime in the leading order's diagram, while with noise the second order's edges at S 10.7 are
1.37 (TT) and 2.67 (TU), so the committed second-order run takes 2.0 and 4.0.

Writes ``shapes_spectra.md``, ``shapes_spectra.csv``, ``shapes_spectra.nc`` (the per-run numbers, xarray) and
``shapes_spectra_{modes,fluctuations,contours,tr_intermittency}.png`` to ``--out`` (default
studies/results/shapes_spectra); the run files go to a temporary folder, or to ``--out``/runs with
``--keep-runs`` (about 15 MB in the full mode).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

from harmonicvesicle.analysis.spectra import thermal_spectrum  # noqa: E402
from harmonicvesicle.config.parameters import Medium, Vesicle, flow_from_groups, lambda_prefactor  # noqa: E402
from harmonicvesicle.observe.regimes import REGIME_NAMES, TR, TT, TU  # noqa: E402
from harmonicvesicle.runtime import run_scene  # noqa: E402
from harmonicvesicle.config.scene import scene_from_dict  # noqa: E402

R0_UM = 10.0
KAPPA_KT = 25.0
ETA_MPA_S = 10.0
TEMPERATURE_K = 295.0
KT_OVER_KAPPA = 1.0 / KAPPA_KT
VISCOSITY_CONTRAST = 1.0
EXAMPLE_VESICLES = (0.64, 1.16, 0.71, 1.13)
S_REGIMES = 10.0
S_SPECTRA = 114.11                       # the experiments' TT spectra vesicle (Delta 0.64)
INTERMITTENT = (4.7, 1.59)               # (S, Lambda) of the experiments' trembling <-> tumbling switches
REGIME_FLOWS = (("TT", {"omega_over_s": 1.0}), ("TR", {"Lambda": 1.45}), ("TU", {"Lambda": 3.0}))
CLASSES = (TT, TR, TU)
CLASS_NAMES = ("TT", "TR", "TU")
Q_FIT = (3, 4, 5, 6)                     # q range of the spectral comparisons (q <= q_max)
Q_OBS = 8
DEFAULT_OUT = HERE / "results" / "shapes_spectra"


@dataclass
class Config:
    quick: bool
    q_max: int
    vesicles: tuple
    periods: dict                        # flow periods per segment, by intended regime
    ensemble: int
    spectra_run: bool                    # Delta 0.64 at S = 114.11
    spectra_periods: float
    intermittent: tuple                  # excess areas at the intermittent point
    intermittent_periods: float
    seed: int = 4
    q_fit: tuple = field(default=Q_FIT)
    hydrodynamics: str = "leading"
    regime_flows: tuple = REGIME_FLOWS


def config(quick: bool, hydrodynamics: str = "leading", lambda_tr: float | None = None,
           lambda_tu: float | None = None) -> Config:
    """The study's settings; at second order only the vesicles inside the mobility validity map (with noise the
    second-order mobility is trusted up to an excess area that falls with q_max: model.mobility). ``lambda_tr``,
    ``lambda_tu``: the TR and TU segments' Lambda (default REGIME_FLOWS')."""
    if quick:
        cfg = Config(True, 4, (0.64,), {"TT": 3, "TR": 8, "TU": 8}, 2, False, 0, (), 0, q_fit=(3, 4))
    else:
        cfg = Config(False, 6, EXAMPLE_VESICLES, {"TT": 8, "TR": 20, "TU": 20}, 4, True, 30.0, (0.64, 1.16), 40.0)
    from dataclasses import replace

    flows = dict(REGIME_FLOWS)
    for k, v in (("TR", lambda_tr), ("TU", lambda_tu)):
        if v is not None:
            flows[k] = {"Lambda": float(v)}
    cfg = replace(cfg, regime_flows=tuple(flows.items()))
    if hydrodynamics == "leading":
        return cfg

    from harmonicvesicle.model.mobility import mobility_valid_excess_area

    top = mobility_valid_excess_area(cfg.q_max)
    return replace(cfg, hydrodynamics=hydrodynamics, vesicles=tuple(D for D in cfg.vesicles if D <= top),
                   intermittent=tuple(D for D in cfg.intermittent if D <= top))


def lambda_of(excess_area: float, omega_over_s: float) -> float:
    return lambda_prefactor(VISCOSITY_CONTRAST) * omega_over_s * math.sqrt(excess_area)


def flow_period_s(excess_area: float, S: float, Lambda: float) -> float:
    """2 pi/omega in seconds for this vesicle at (S, Lambda)."""
    f = flow_from_groups(Vesicle(R0_UM, excess_area, VISCOSITY_CONTRAST, KAPPA_KT), Medium(ETA_MPA_S, TEMPERATURE_K),
                         S=S, Lambda=Lambda)
    return 2.0 * math.pi / f.vorticity_per_s


def segment(excess_area: float, S: float, flow: dict, periods: float, label: str) -> dict:
    Lam = flow["Lambda"] if "Lambda" in flow else lambda_of(excess_area, flow["omega_over_s"])
    dur = max(10.0, round(periods * flow_period_s(excess_area, S, Lam) / 10.0) * 10.0)   # whole 10 s
    return {"duration_s": float(dur), "S": float(S), "Lambda": float(Lam), "label": label}


def make_scene(name: str, excess_area: float, segments: list, cfg: Config, path: Path, window_periods: float = 2.0):
    return scene_from_dict({
        "name": name,
        "vesicle": {"radius_um": R0_UM, "excess_area": float(excess_area), "viscosity_contrast": VISCOSITY_CONTRAST,
                    "bending_rigidity_kT": KAPPA_KT},
        "medium": {"viscosity_mPa_s": ETA_MPA_S, "temperature_K": TEMPERATURE_K},
        "flow": segments,
        "model": {"q_max": cfg.q_max, "odd_modes": True, "out_of_plane": True, "noise": True, "energy": "auto",
                  "hydrodynamics": cfg.hydrodynamics},
        "run": {"ensemble": cfg.ensemble, "seed": cfg.seed, "regime_window_periods": float(window_periods)},
        "output": {"path": str(path), "q_obs": Q_OBS},
    })


def plan_runs(cfg: Config) -> list:
    """[(run name, excess area, segments, window periods)]."""
    runs = []
    for D in cfg.vesicles:
        segs = [segment(D, S_REGIMES, fl, cfg.periods[lab], lab) for lab, fl in cfg.regime_flows]
        runs.append((f"regimes_D{D:g}", D, segs, 2.0))
    if cfg.spectra_run:
        runs.append(("spectra_D0.64_S114", 0.64, [segment(0.64, S_SPECTRA, {"omega_over_s": 1.0},
                                                          cfg.spectra_periods, "TT")], 2.0))
    for D in cfg.intermittent:
        S, Lam = INTERMITTENT
        runs.append((f"intermittent_D{D:g}", D, [segment(D, S, {"Lambda": Lam}, cfg.intermittent_periods, "mixed")],
                     1.0))
    return runs


# ------------------------------------------------------------------ numbers from a run file
def zero_tension_spectrum(q):
    q = np.asarray(q, dtype=float)
    return R0_UM ** 2 * KT_OVER_KAPPA / q ** 4


def large_s_spectrum(q, S, excess_area):
    return thermal_spectrum(np.asarray(q, dtype=float), R0_UM, KT_OVER_KAPPA, 1.0, 0.77 * S * math.sqrt(excess_area))


def geometric_ratio(measured, model, qs) -> float:
    """exp(mean over qs of ln(measured/model)); NaN if any term is not positive and finite."""
    r = np.array([measured[q] / model[q] for q in qs], dtype=float)
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        return math.nan
    return float(np.exp(np.mean(np.log(r))))


def fitted_exponent(spectrum, qs) -> float:
    """Slope of ln(spectrum) against ln(q) over qs (least squares)."""
    y = np.array([spectrum[q] for q in qs], dtype=float)
    if not np.all(np.isfinite(y)) or np.any(y <= 0):
        return math.nan
    return float(np.polyfit(np.log(np.asarray(qs, dtype=float)), np.log(y), 1)[0])


def run_rows(path: Path, run_name: str, excess_area: float, labels: list, q_fit) -> list:
    """One row per (segment, realisation): the file's analysis and the spectral comparisons."""
    import xarray as xr

    rows = []
    with xr.open_dataset(path) as ds:
        q = ds["q"].values
        skip = json.loads(ds.attrs["scene"])["run"]["analysis_skip_fraction"]
        for j in range(ds.sizes["segment"]):
            S = float(ds["segment_S"].values[j])
            Lam = float(ds["segment_Lambda"].values[j])
            eps_large = np.full(q.size, np.nan)
            eps_large[2:] = large_s_spectrum(q[2:], S, excess_area)
            eps_zero = np.full(q.size, np.nan)
            eps_zero[1:] = zero_tension_spectrum(q[1:])
            for e in range(ds.sizes["realization"]):
                fl = ds["A_fluctuation"].values[e, j]
                row = {
                    "run": run_name, "excess_area": excess_area, "segment": j, "intended": labels[j],
                    "realization": e, "S": S, "Lambda": Lam,
                    "omega_over_s": Lam / lambda_of(excess_area, 1.0),
                    "regime": REGIME_NAMES.get(int(ds["regime"].values[e, j]), "undetermined"),
                    "theta_mean": float(ds["theta_mean"].values[e, j]),
                    "theta_rms": float(ds["theta_rms"].values[e, j]),
                    "tension_mean": float(ds["tension_mean"].values[e, j]),
                    "tension_large_S": 0.77 * S * math.sqrt(excess_area),
                    "period_s": float(ds["period"].values[e, j]),
                    "flow_period_s": 2 * math.pi / float(ds["segment_vorticity_per_s"].values[j]),
                    "axis_turns": float(ds["axis_turns"].values[e, j]),
                    "turns_per_period": float(ds["axis_turns"].values[e, j]) / (
                        (1.0 - skip) * (float(ds["segment_end_s"].values[j]) - float(ds["segment_start_s"].values[j]))
                        * float(ds["segment_vorticity_per_s"].values[j]) / (2 * math.pi)),
                    "frac_TT": float(ds["regime_fraction"].values[e, j, 0]),
                    "frac_TR": float(ds["regime_fraction"].values[e, j, 1]),
                    "frac_TU": float(ds["regime_fraction"].values[e, j, 2]),
                    "switches": int(ds["regime_switches"].values[e, j]),
                    "dwell_mean_TT_s": float(ds["dwell_mean"].values[e, j, 0]),
                    "dwell_mean_TR_s": float(ds["dwell_mean"].values[e, j, 1]),
                    "dwell_mean_TU_s": float(ds["dwell_mean"].values[e, j, 2]),
                    "window_s": float(ds["regime_window_s"].values[j]),
                    "window_count": int(ds["regime_window_count"].values[j]),
                    "A_mean": ds["A_mean"].values[e, j].astype(float),
                    "A_fluct": fl.astype(float),
                    "eps_thermal": ds["eps_thermal"].values[e, j].astype(float),
                    "eps_projected": ds["eps_projected"].values[e, j].astype(float),
                    "eps_projected_simulated": ds["eps_projected_simulated"].values[e, j].astype(float),
                    "eps_large_S": eps_large, "eps_zero_tension": eps_zero,
                }
                for key in ("eps_thermal", "eps_projected", "eps_projected_simulated", "eps_large_S",
                            "eps_zero_tension"):
                    row[f"ratio_{key}"] = geometric_ratio(fl, row[key], q_fit)
                row["exponent"] = fitted_exponent(fl, q_fit)
                rows.append(row)
    return rows


def _smooth(x, n):
    if n <= 1:
        return np.asarray(x, float)
    k = np.ones(n) / n
    return np.convolve(np.pad(x, (n // 2, n - 1 - n // 2), mode="edge"), k, mode="valid")


def lagged_correlation(x, y, max_lag):
    """Pearson correlation of x(t) with y(t + k dt) for k = -max_lag..max_lag: (lags, correlations)."""
    lags = np.arange(-max_lag, max_lag + 1)
    cc = np.empty(lags.size)
    for i, k in enumerate(lags):
        a, b = (x[:x.size - k], y[k:]) if k >= 0 else (x[-k:], y[:y.size + k])
        cc[i] = np.corrcoef(a, b)[0, 1]
    return lags, cc


def coincidence(a2, a3, theta, dt, period):
    """A_2 dips against A_3 peaks and theta minima on one TR record (the segment's analysis window).

    Returns zero-lag Pearson correlations (raw records) and, on records smoothed over period/20, the fraction
    of prominent A_2 minima with an A_3 maximum (theta minimum) within period/10, and the fraction a random
    placement would give (the density of A_3 maxima (theta minima) times the width 2 period/10, capped at 1).
    """
    from scipy.signal import find_peaks

    out = {"corr_A2_A3": float(np.corrcoef(a2, a3)[0, 1]), "corr_A2_theta": float(np.corrcoef(a2, theta)[0, 1])}
    n = max(1, int(round(period / 20.0 / dt)))
    s2, s3, st = _smooth(a2, n), _smooth(a3, n), _smooth(theta, n)
    dist = max(1, int(round(0.5 * period / dt)))
    mins2, _ = find_peaks(-s2, prominence=0.5 * np.std(s2), distance=dist)
    tol = max(1, int(round(0.1 * period / dt)))
    T = len(a2) * dt
    out["n_A2_minima"] = int(mins2.size)
    # the strongest correlation within a quarter period of lag (smoothed records; lag > 0: the second lags A_2)
    m = max(1, int(round(0.25 * period / dt)))
    for key, y, sign in (("A2_A3", s3, -1.0), ("A2_theta", st, 1.0)):
        lags, cc = lagged_correlation(s2, y, m)
        i = int(np.argmax(sign * cc))
        out[f"best_corr_{key}"] = float(cc[i])
        out[f"best_lag_{key}_T"] = float(lags[i] * dt / period)
    for key, sig in (("A3_max", s3), ("theta_min", -st)):
        pk, _ = find_peaks(sig, prominence=0.5 * np.std(sig), distance=max(1, dist // 2))
        hit = [np.any(np.abs(pk - i) <= tol) for i in mins2] if pk.size else [False] * mins2.size
        out[f"frac_{key}"] = float(np.mean(hit)) if mins2.size else math.nan
        out[f"chance_{key}"] = float(min(1.0, pk.size / T * 2 * tol * dt))
    return out


def tr_records(path: Path, run_name: str, excess_area: float, rows: list) -> list:
    """Coincidence numbers for every realisation whose segment regime is TR."""
    import xarray as xr

    res = []
    with xr.open_dataset(path) as ds:
        t = ds["time"].values
        dt = float(t[1] - t[0])
        skip = json.loads(ds.attrs["scene"])["run"]["analysis_skip_fraction"]
        for r in rows:
            if r["run"] != run_name or r["regime"] != "TR":
                continue
            j, e = r["segment"], r["realization"]
            a, b = float(ds["segment_start_s"].values[j]), float(ds["segment_end_s"].values[j])
            sel = (t > a + skip * (b - a) + 1e-9) & (t <= b + 1e-9)
            a2, a3, th = ds["A"].values[e, sel, 2], ds["A"].values[e, sel, 3], ds["theta"].values[e, sel]
            if not (np.all(np.isfinite(a2)) and np.all(np.isfinite(th))):
                continue
            period = r["period_s"] if np.isfinite(r["period_s"]) else r["flow_period_s"]
            c = coincidence(a2, a3, th, dt, period)
            c.update(run=run_name, excess_area=excess_area, segment=j, realization=e, period_used_s=period,
                     period_measured=bool(np.isfinite(r["period_s"])))
            res.append(c)
    return res


# ------------------------------------------------------------------ summaries
def by_regime(rows, run_name):
    """{regime name: rows of that realised regime} for one run's realisations."""
    out = {}
    for r in rows:
        if r["run"] == run_name:
            out.setdefault(r["regime"], []).append(r)
    return out


def _nanmean_rows(arrays):
    """Mean over rows ignoring NaN, NaN (without a warning) where a column has no finite value."""
    a = np.asarray(arrays, dtype=float)
    n = np.sum(np.isfinite(a), axis=0)
    return np.where(n > 0, np.nansum(a, axis=0) / np.maximum(n, 1), np.nan)


def mean_of(rows, key, q=None):
    v = [r[key][q] if q is not None else r[key] for r in rows]
    v = np.array(v, dtype=float)
    return float(np.nanmean(v)) if v.size and np.any(np.isfinite(v)) else math.nan


def shape_table(rows, cfg):
    """Per vesicle and realised regime: n, <A_q> q = 1..q_max, fluctuation of q = 2, 3."""
    tab = []
    for D in cfg.vesicles:
        g = by_regime(rows, f"regimes_D{D:g}")
        for name in CLASS_NAMES:
            rr = g.get(name, [])
            tab.append({"excess_area": D, "regime": name, "n": len(rr),
                        "segments": sorted({r["intended"] for r in rr}),
                        "A": [mean_of(rr, "A_mean", q) for q in range(cfg.q_max + 1)],
                        "A3_sd": float(np.std([r["A_mean"][3] for r in rr], ddof=1)) if len(rr) > 1 else math.nan,
                        "F": [mean_of(rr, "A_fluct", q) for q in range(cfg.q_max + 1)]})
    return tab


def conclusions(rows, tr, cfg):
    """The numbers behind each verdict (dict)."""
    tab = shape_table(rows, cfg)
    c = {"shape_table": tab}
    get = {(t["excess_area"], t["regime"]): t for t in tab}
    ratios = {}
    for D in cfg.vesicles:
        tt = get[D, "TT"]
        for name in ("TR", "TU"):
            o = get[D, name]
            for q in (3, 5) if cfg.q_max >= 5 else (3,):
                ratios[f"A{q}_{name}/TT_D{D:g}"] = o["A"][q] / tt["A"][q] if tt["n"] and o["n"] else math.nan
            for q in (2, 3):
                ratios[f"F{q}_TT/{name}_D{D:g}"] = tt["F"][q] / o["F"][q] if tt["n"] and o["n"] else math.nan
    c["ratios"] = ratios
    a1 = [t["A"][1] / t["A"][2] for t in tab if t["n"]]
    c["A1_over_A2_max"] = float(np.nanmax(a1)) if a1 else math.nan
    spread = {}
    for q in (2, 4):
        if q > cfg.q_max:
            continue
        for D in cfg.vesicles:
            v = [get[D, n]["A"][q] for n in CLASS_NAMES if get[D, n]["n"]]
            spread[f"A{q}_D{D:g}"] = (max(v) / min(v) - 1.0) if len(v) > 1 else math.nan
    c["A2_A4_spread"] = spread
    a3_delta = {}
    for name in CLASS_NAMES:
        pts = sorted((D, get[D, name]["A"][3]) for D in cfg.vesicles if get[D, name]["n"])
        a3_delta[name] = pts
    c["A3_vs_delta"] = a3_delta
    # spectra: per realised regime of the regime runs (all vesicles) and of the S = 114 run
    spec = {}
    for label, sel in (("S10", lambda r: r["run"].startswith("regimes_")),
                       ("S114", lambda r: r["run"].startswith("spectra_"))):
        for name in CLASS_NAMES:
            rr = [r for r in rows if sel(r) and r["regime"] == name]
            if not rr:
                continue
            spec[label, name] = {"n": len(rr), **{k: mean_of(rr, k) for k in (
                "ratio_eps_thermal", "ratio_eps_projected", "ratio_eps_projected_simulated", "ratio_eps_large_S",
                "ratio_eps_zero_tension", "exponent", "tension_mean", "tension_large_S")}}
            for k in list(spec[label, name]):
                if k.startswith("ratio_") or k == "exponent":
                    vals = np.array([r[k] for r in rr], dtype=float)
                    if k.startswith("ratio_"):      # geometric mean across realisations too
                        good = vals[np.isfinite(vals) & (vals > 0)]
                        spec[label, name][k] = float(np.exp(np.mean(np.log(good)))) if good.size else math.nan
            for key in ("eps_zero_tension", "eps_large_S", "eps_thermal", "eps_projected"):
                spec[label, name][f"exponent_{key}"] = fitted_exponent(_nanmean_rows([r[key] for r in rr]),
                                                                       cfg.q_fit)
            spec[label, name]["turns_per_period"] = mean_of(rr, "turns_per_period")
    c["spectra"] = spec
    if tr:
        c["tr"] = {k: float(np.nanmean([x[k] for x in tr])) for k in (
            "corr_A2_A3", "corr_A2_theta", "frac_A3_max", "chance_A3_max", "frac_theta_min", "chance_theta_min",
            "best_corr_A2_A3", "best_lag_A2_A3_T", "best_corr_A2_theta", "best_lag_A2_theta_T")}
        c["tr"]["turns_per_period"] = mean_of([r for r in rows if r["run"].startswith("regimes_")
                                               and r["regime"] == "TR"], "turns_per_period")
        c["tr"]["n"] = len(tr)
        c["tr"]["n_A2_minima"] = int(sum(x["n_A2_minima"] for x in tr))
    inter = {}
    for D in cfg.intermittent:
        rr = [r for r in rows if r["run"] == f"intermittent_D{D:g}"]
        inter[D] = rr
    c["intermittent"] = inter
    return c


def verdict(ok, text_ok, text_no, partial=None):
    if ok is None:
        return "undecided (too few realisations in a regime)"
    if ok == "partial":
        return "partly: " + (partial or "")
    return ("agrees: " + text_ok) if ok else ("disagrees: " + text_no)


# ------------------------------------------------------------------ outputs
def write_csv(rows, path: Path, q_max: int):
    scalar = [k for k, v in rows[0].items() if not isinstance(v, np.ndarray)]
    arrays = ("A_mean", "A_fluct", "eps_thermal", "eps_projected", "eps_projected_simulated", "eps_large_S",
              "eps_zero_tension")
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(scalar + [f"{a}_{q}" for a in arrays for q in range(Q_OBS + 1)])
        for r in rows:
            w.writerow([r[k] for k in scalar] + [f"{x:.6g}" for a in arrays for x in r[a]])


def write_nc(rows, tr, path: Path, meta: dict):
    import xarray as xr

    scalar = [k for k, v in rows[0].items() if not isinstance(v, np.ndarray)]
    arrays = ("A_mean", "A_fluct", "eps_thermal", "eps_projected", "eps_projected_simulated", "eps_large_S",
              "eps_zero_tension")
    units = {"A_mean": "um", "A_fluct": "um2", "S": "1", "Lambda": "1", "theta_mean": "rad", "theta_rms": "rad",
             "period_s": "s", "flow_period_s": "s"}
    data = {}
    for k in scalar:
        v = [r[k] for r in rows]
        data[k] = (("row",), np.array(v, dtype=str if isinstance(v[0], str) else float))
    for a in arrays:
        data[a] = (("row", "q"), np.array([r[a] for r in rows]), {"units": units.get(a, "um2")})
    ds = xr.Dataset(data, coords={"q": np.arange(Q_OBS + 1)})
    for k, u in units.items():
        if k in ds:
            ds[k].attrs["units"] = u
    if tr:
        for k in tr[0]:
            v = [x[k] for x in tr]
            ds[f"tr_{k}"] = (("tr_record",), np.array(v, dtype=str if isinstance(v[0], str) else float))
    ds.attrs.update({k: json.dumps(v) if not isinstance(v, str) else v for k, v in meta.items()})
    ds.attrs["title"] = "harmonicvesicle study 4: shapes and fluctuation spectra per regime"
    ds.to_netcdf(path)


def _save(fig, path: Path) -> Path:
    """Lay out, write (PNG, 110 dpi) and close a figure; its path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_all(rows, tr, c, cfg, run_files, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import xarray as xr

    cols = {"TT": "C0", "TR": "C1", "TU": "C2"}
    files = []
    # mean modes
    nv = len(cfg.vesicles)
    fig, axs = plt.subplots(1, nv, figsize=(3.6 * nv + 0.5, 3.4), squeeze=False)
    for ax, D in zip(axs[0], cfg.vesicles):
        for t in c["shape_table"]:
            if t["excess_area"] == D and t["n"]:
                qs = np.arange(1, cfg.q_max + 1)
                ax.semilogy(qs, [t["A"][q] for q in qs], "o-", color=cols[t["regime"]],
                            label=f"{t['regime']} (n={t['n']})")
        ax.set_title(f"Delta = {D:g}, S = {S_REGIMES:g}")
        ax.set_xlabel("q")
        ax.set_ylabel("<A_q> [um]")
        ax.legend(fontsize=8)
    files.append(_save(fig, out / "shapes_spectra_modes.png"))
    # fluctuation spectra
    panels = [("S10", n) for n in CLASS_NAMES] + ([("S114", "TT")] if cfg.spectra_run else [])
    fig, axs = plt.subplots(1, len(panels), figsize=(3.8 * len(panels), 3.6), squeeze=False)
    qs = np.arange(2, cfg.q_max + 1)
    for ax, (lab, name) in zip(axs[0], panels):
        rr = [r for r in rows if r["regime"] == name and
              (r["run"].startswith("regimes_") if lab == "S10" else r["run"].startswith("spectra_"))]
        if not rr:
            ax.set_title(f"{name}, {lab}: none")
            continue
        for D in sorted({r["excess_area"] for r in rr}):
            sub = [r for r in rr if r["excess_area"] == D]
            ax.loglog(qs, _nanmean_rows([r["A_fluct"] for r in sub])[qs], "s", ms=4, label=f"measured D{D:g}")
        for key, sty, lbl in (("eps_zero_tension", "k--", "r0^2 kT/(kappa q^4)"),
                              ("eps_large_S", "k:", "eps(q), 0.77 S sqrt(D)"),
                              ("eps_thermal", "r-", "eps(q), run's tension"),
                              ("eps_projected", "m-.", "projected, run's tension")):
            y = _nanmean_rows([r[key] for r in rr])[qs]
            ax.loglog(qs[y > 0], y[y > 0], sty, lw=1, label=lbl)
        ax.set_title(f"{name} ({lab.replace('S', 'S = ')}, n = {len(rr)})")
        ax.set_xlabel("q")
        ax.set_ylabel("<(A_q - <A_q>)^2> [um^2]")
        ax.legend(fontsize=6)
    files.append(_save(fig, out / "shapes_spectra_fluctuations.png"))
    # contours of the first vesicle's regime run (realisation 0)
    f0 = run_files[f"regimes_D{cfg.vesicles[0]:g}"]
    r0rows = [r for r in rows if r["run"] == f"regimes_D{cfg.vesicles[0]:g}" and r["realization"] == 0]
    with xr.open_dataset(f0) as ds:
        cr, phi, ct = ds["contour_radius"].values, ds["contour_phi"].values, ds["contour_time"].values
    fig, axs = plt.subplots(1, cr.shape[0], figsize=(3.4 * cr.shape[0], 3.4), squeeze=False)
    for j, ax in enumerate(axs[0]):
        for k in range(cr.shape[1]):
            r = np.append(cr[j, k], cr[j, k, 0])
            ph = np.append(phi, phi[0])
            ax.plot(r * np.cos(ph), r * np.sin(ph), lw=1, label=f"t = {ct[j, k]:.0f} s")
        rg = r0rows[j]
        ax.set_title(f"{rg['intended']} flow (Lambda {rg['Lambda']:.2f}): rule {rg['regime']}", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x [um]")
        ax.legend(fontsize=6)
    fig.suptitle(f"equatorial contours, Delta = {cfg.vesicles[0]:g}, realisation 0", fontsize=9)
    files.append(_save(fig, out / "shapes_spectra_contours.png"))
    # TR time series and intermittency
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5))
    trrow = next((r for r in rows if r["run"].startswith("regimes_") and r["regime"] == "TR"), None)
    if trrow is not None:
        with xr.open_dataset(run_files[trrow["run"]]) as ds:
            j, e = trrow["segment"], trrow["realization"]
            a, b = ds["segment_start_s"].values[j], ds["segment_end_s"].values[j]
            t = ds["time"].values
            sel = (t > a + 0.2 * (b - a)) & (t <= b)
            sel &= t <= t[sel][0] + 6 * trrow["flow_period_s"]
            ax = axs[0]
            ax.plot(t[sel], ds["A"].values[e, sel, 2], label="A_2 [um]")
            ax.plot(t[sel], 5 * ds["A"].values[e, sel, 3], label="5 A_3 [um]")
            ax.plot(t[sel], ds["theta"].values[e, sel], label="theta [rad]")
            ax.set_title(f"TR: {trrow['run']}, realisation {e}, Lambda {trrow['Lambda']:.2f}", fontsize=9)
            ax.set_xlabel("t [s]")
            ax.legend(fontsize=7)
    ax = axs[1]
    any_int = False
    for D in cfg.intermittent:
        with xr.open_dataset(run_files[f"intermittent_D{D:g}"]) as ds:
            wr = ds["window_regime"].values[:, 0, :]
            n = int(ds["regime_window_count"].values[0])
            for e in range(wr.shape[0]):
                ax.step(np.arange(n), wr[e, :n] + 0.06 * e + (4 if D != cfg.intermittent[0] else 0), where="post",
                        label=f"Delta {D:g}, realisation {e}")
        any_int = True
    if any_int:
        ax.set_yticks([0, 1, 2, 4, 5, 6])
        ax.set_yticklabels(["TT", "TR", "TU"] * 2)
        ax.set_xlabel("window (one flow period)")
        ax.set_title(f"intermittent point S = {INTERMITTENT[0]}, Lambda = {INTERMITTENT[1]}: window regimes",
                     fontsize=9)
        ax.legend(fontsize=6, ncol=2)
    else:
        ax.set_visible(False)
    files.append(_save(fig, out / "shapes_spectra_tr_intermittency.png"))
    return files


def _f(x, fmt="{:.3g}"):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def write_md(c, rows, tr, cfg, timing, out: Path, runs):
    L = []
    mode = "quick" if cfg.quick else "full"
    L.append("# Study 4: shapes and fluctuation spectra per regime\n")
    flag = "" if cfg.hydrodynamics == "leading" else f" --hydrodynamics {cfg.hydrodynamics}"
    flag += "".join(f" --lambda-{k.lower()} {fl['Lambda']:g}" for (k, fl), (_, d) in zip(cfg.regime_flows, REGIME_FLOWS)
                    if fl != d)
    L.append(f"`python studies/shapes_spectra.py{' --quick' if cfg.quick else ''}{flag}` ({mode} mode, "
             f"{cfg.hydrodynamics}-order hydrodynamics). "
             f"Run time **{timing['total']:.0f} s** wall (time.perf_counter, whole script; runs "
             f"{timing['runs']:.0f} s) on a shared 2-core machine (other jobs running, `nice -n 10`).\n")
    L.append(f"Vesicles lambda = 1, r0 = {R0_UM:g} um, kappa = {KAPPA_KT:g} kT, eta = {ETA_MPA_S:g} mPa s, "
             f"{TEMPERATURE_K:g} K; q_max {cfg.q_max}, odd and out-of-plane modes, noise, energy \"auto\" (exact "
             f"geometry); {cfg.ensemble} realisations per run; every number is grouped by the regime each "
             "realisation reached (the file's `regime`), not by the flow's intent.\n")
    L.append("| run | Delta | segment | S | Lambda | omega/s | duration [flow periods] | realised regimes | "
             "fractions TT/TR/TU (mean) | tension (run) | 0.77 S sqrt(Delta) |")
    L.append("|---|---:|---|---:|---:|---:|---:|---|---|---:|---:|")
    for name, D, segs, _ in runs:
        for j, sg in enumerate(segs):
            rr = [r for r in rows if r["run"] == name and r["segment"] == j]
            regs = ", ".join(f"{n}:{sum(r['regime'] == n for r in rr)}" for n in sorted({r['regime'] for r in rr}))
            fr = "/".join(_f(mean_of(rr, f"frac_{n}"), "{:.2f}") for n in CLASS_NAMES)
            L.append(f"| {name} | {D:g} | {sg['label']} | {sg['S']:g} | {sg['Lambda']:.3f} | "
                     f"{rr[0]['omega_over_s']:.2f} | {sg['duration_s'] / rr[0]['flow_period_s']:.1f} | {regs} | {fr} | "
                     f"{_f(mean_of(rr, 'tension_mean'), '{:.2f}')} | {rr[0]['tension_large_S']:.2f} |")
    L.append("")
    # shapes
    L.append("## 1. Mean contour harmonics <A_q> [um] per realised regime\n")
    qs = range(1, cfg.q_max + 1)
    L.append("| Delta | regime | n | " + " | ".join(f"A_{q}" for q in qs)
             + " | sd of A_3 across realisations | fluct A_2 [um^2] | fluct A_3 [um^2] |")
    L.append("|---:|---|---:|" + "---:|" * (len(qs) + 3))
    for t in c["shape_table"]:
        L.append(f"| {t['excess_area']:g} | {t['regime']} | {t['n']} | " +
                 " | ".join(_f(t["A"][q], "{:.4f}") for q in qs) +
                 f" | {_f(t['A3_sd'], '{:.4f}')} | {_f(t['F'][2], '{:.3g}')} | {_f(t['F'][3], '{:.3g}')} |")
    L.append("")
    rat = c["ratios"]
    L.append("Ratios per vesicle (mean amplitudes; fluctuation = <(A_q - <A_q>)^2>):\n")
    L.append("| Delta | A_3 TR/TT | A_3 TU/TT | A_5 TR/TT | A_5 TU/TT | fluct A_2 TT/TR | fluct A_2 TT/TU | "
             "fluct A_3 TT/TR | fluct A_3 TT/TU |")
    L.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for D in cfg.vesicles:
        g = lambda k: _f(rat.get(k, math.nan), "{:.2f}")  # noqa: E731
        L.append(f"| {D:g} | {g(f'A3_TR/TT_D{D:g}')} | {g(f'A3_TU/TT_D{D:g}')} | {g(f'A5_TR/TT_D{D:g}')} | "
                 f"{g(f'A5_TU/TT_D{D:g}')} | {g(f'F2_TT/TR_D{D:g}')} | {g(f'F2_TT/TU_D{D:g}')} | "
                 f"{g(f'F3_TT/TR_D{D:g}')} | {g(f'F3_TT/TU_D{D:g}')} |")
    L.append("")
    L.append("## 2. Fluctuation spectra against the references (q = " + ", ".join(map(str, cfg.q_fit)) + ")\n")
    L.append("Level: geometric mean over q and realisations of the measured <(A_q - <A_q>)^2> / reference. Shape: the "
             "exponent of a power law fitted over the same q to the measured spectrum and to each reference (zero "
             "tension: -4; a tension that dominates q(q+1) flattens it towards -2). Note on the level: the "
             "references (eps(q) and its projection) are <|r_q|^2> of a zero-mean mode, while the experiments' "
             "<(A_q - <A_q>)^2> is var|r_q|; for a zero-mean complex Gaussian r_q that is 1 - pi/4 = 0.21 of "
             "<|r_q|^2>, which is about what the column '/ projected simulated 3D' (var|r_q| against var r_q from "
             "the run's own modes) shows.\n")
    L.append("| flow | regime | n | / eps(q) run's tension | / projected, run's tension | / projected simulated 3D | "
             "/ eps(q) 0.77 S sqrt(Delta) | / r0^2 kT/(kappa q^4) | exponent measured | "
             "exponent eps(q) 0.77 S sqrt(Delta) | exponent eps(q) run's tension | exponent projected | "
             "tension (run) | 0.77 S sqrt(Delta) |")
    L.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for (lab, name), s in c["spectra"].items():
        L.append(f"| {lab.replace('S', 'S = ')} | {name} | {s['n']} | {_f(s['ratio_eps_thermal'])} | "
                 f"{_f(s['ratio_eps_projected'])} | {_f(s['ratio_eps_projected_simulated'])} | "
                 f"{_f(s['ratio_eps_large_S'])} | {_f(s['ratio_eps_zero_tension'])} | {_f(s['exponent'], '{:.2f}')} | "
                 f"{_f(s['exponent_eps_large_S'], '{:.2f}')} | {_f(s['exponent_eps_thermal'], '{:.2f}')} | "
                 f"{_f(s['exponent_eps_projected'], '{:.2f}')} | "
                 f"{_f(s['tension_mean'], '{:.2f}')} | {_f(s['tension_large_S'], '{:.1f}')} |")
    L.append("")
    if tr:
        L.append("## 3. TR: A_2 dips against A_3 peaks and theta minima\n")
        L.append("Zero-lag correlations on the raw records; 'best' = strongest correlation within +-T/4 of lag on "
                 "records smoothed over T/20 (lag in periods, > 0: A_3 or theta after A_2); matches: prominent A_2 "
                 "minima (at least T/2 apart) with an A_3 maximum (theta minimum) within T/10, against the fraction a "
                 "random placement of those extrema would give. T is the file's TR period (significant spectral peak). "
                 "Axis turns: net turns of the major axis by pi per flow period over the analysis window; the TR "
                 "realisations include flips of the axis (tumbling with pauses), not only trembling.\n")
        L.append("| run | realisation | T [s] | axis turns / flow period | corr(A_2, A_3) | best (lag/T) | "
                 "corr(A_2, theta) | best (lag/T) | A_2 minima | with A_3 max | chance | with theta min | chance |")
        L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for x in tr:
            r = next(r for r in rows if r["run"] == x["run"] and r["segment"] == x["segment"]
                     and r["realization"] == x["realization"])
            L.append(f"| {x['run']} | {x['realization']} | {x['period_used_s']:.0f}"
                     f"{'' if x['period_measured'] else ' (flow)'} | {r['turns_per_period']:.2f} | "
                     f"{x['corr_A2_A3']:.2f} | {x['best_corr_A2_A3']:.2f} ({x['best_lag_A2_A3_T']:+.2f}) | "
                     f"{x['corr_A2_theta']:.2f} | {x['best_corr_A2_theta']:.2f} ({x['best_lag_A2_theta_T']:+.2f}) | "
                     f"{x['n_A2_minima']} | {_f(x['frac_A3_max'], '{:.2f}')} | {x['chance_A3_max']:.2f} | "
                     f"{_f(x['frac_theta_min'], '{:.2f}')} | {x['chance_theta_min']:.2f} |")
        L.append("")
    if cfg.intermittent:
        L.append(f"## 4. Intermittent point S = {INTERMITTENT[0]}, Lambda = {INTERMITTENT[1]} "
                 "(windows of one flow period)\n")
        L.append("| Delta | realisation | regime | fraction TT | TR | TU | switches | windows | "
                 "mean dwell TR [periods] | mean dwell TU [periods] | axis turns / flow period |")
        L.append("|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for D, rr in c["intermittent"].items():
            for r in rr:
                P = r["flow_period_s"]
                L.append(f"| {D:g} | {r['realization']} | {r['regime']} | {r['frac_TT']:.2f} | {r['frac_TR']:.2f} | "
                         f"{r['frac_TU']:.2f} | {r['switches']} | {r['window_count']} | "
                         f"{_f(r['dwell_mean_TR_s'] / P, '{:.1f}')} | {_f(r['dwell_mean_TU_s'] / P, '{:.1f}')} | "
                         f"{r['turns_per_period']:.2f} |")
        L.append("")
        L.append("Mean dwells are over uncensored dwells only (the first and last are cut by the window); a TU dwell "
                 "of 1.0 is a single window. Axis turns by pi per flow period: a steadily tumbling vesicle makes about "
                 "2 (one revolution per 2 pi/omega).\n")
    L.append("## Verdicts\n")
    for v in c["verdicts"]:
        L.append(f"* {v}")
    L.append("")
    L.append("## What limits these numbers\n")
    L.append(f"* Truncation: q_max {cfg.q_max}, so the contour harmonics q = {cfg.q_max - 1}, {cfg.q_max} come from "
             "the truncation's top degrees and the fitted exponents lean on them; in TR and TU the even q lie above "
             "the odd ones (figure), which a single power law does not describe. studies/results/accuracy_cost.md "
             "finds A_3 and the spectra not converged even at q_max 10 in TR and TU. The spectral verdicts are about "
             "the shape (exponent) only: every measured level is far below every reference.")
    L.append(f"* Sampling: {cfg.ensemble} realisations per run, {cfg.periods['TT']} (TT) or {cfg.periods['TR']} "
             "(TR, TU) flow periods per segment, the first 20 % left out; the 'sd of A_3' column gives the spread "
             "of the realisations' means (the standard error of a mean is that over sqrt(n)).")
    lam = dict(cfg.regime_flows)
    L.append(f"* Flows: the regime runs are at S = {S_REGIMES:g} (TT in shear, TR and TU in a four-roll mill at "
             f"Lambda {lam['TR']['Lambda']:g} and {lam['TU']['Lambda']:g}), chosen from the project's phase diagram "
             f"({cfg.hydrodynamics} order), not the experiments' own S for each "
             f"vesicle. The rule-TR realisations at Lambda {lam['TR']['Lambda']:g} include flips of the axis (turns "
             "per period in section 3), as README 'Findings' reports for the rule-TR band with noise.")
    L.append("* Tension: the run's tension (the area constraint's multiplier) is negative in TR and TU and small "
             "in TT at S = 10, against the experiments' large-S estimate 0.77 S sqrt(Delta); at S = 114.11 in TT it "
             "is close to it (first table). eps(q) with a negative tension lies above the zero-tension law.")
    L.append("")
    L.append("Figures: `shapes_spectra_modes.png` (mean A_q), `shapes_spectra_fluctuations.png` (spectra against "
             "the references), `shapes_spectra_contours.png` (equatorial contours of realisation 0 from the file's "
             "`contour_radius`, about the 3D origin), `shapes_spectra_tr_intermittency.png` (a TR record; the window "
             "regimes at the intermittent point). Data: `shapes_spectra.nc` and `.csv` (one row per run, segment and "
             "realisation).\n")
    (out / "shapes_spectra.md").write_text("\n".join(L))


def make_verdicts(c, cfg):
    """One line per observation of docs/physics.md section 5 with the number behind it. Criteria (stated in
    each line): 'hardly depends' < 25 % spread; 'several times' >= 2 (1.3-2: partly); 'much less' < 0.3;
    a spectrum follows the reference whose fitted exponent over q_fit is the closer one."""
    V = []
    a1 = c["A1_over_A2_max"]
    V.append("Mode 1 is small: " + verdict(a1 < 0.1 if math.isfinite(a1) else None,
                                            f"A_1/A_2 <= {a1:.3f} in every vesicle and regime.",
                                            f"A_1/A_2 reaches {a1:.3f}."))
    sp = c["A2_A4_spread"]
    for q in (2, 4):
        v = [x for k, x in sp.items() if k.startswith(f"A{q}_") and math.isfinite(x)]
        if v:
            m = max(v)
            per = ", ".join(f"Delta {k.split('_D')[1]}: {x:.0%}" for k, x in sp.items() if k.startswith(f"A{q}_"))
            V.append(f"<A_{q}> hardly depends on the regime: " + verdict(
                m < 0.25, f"max/min over TT, TR, TU - 1 is at most {m:.0%} ({per}; 'hardly' taken as < 25 %).",
                f"max/min over TT, TR, TU - 1 reaches {m:.0%} ({per}; 'hardly' taken as < 25 %)."))
    rat = c["ratios"]
    for q in (3, 5):
        v = [x for k, x in rat.items() if k.startswith(f"A{q}_") and math.isfinite(x)]
        if not v:
            continue
        lo, hi = min(v), max(v)
        txt = f"TR/TT and TU/TT ratios of <A_{q}> {lo:.2f}-{hi:.2f} ('several times' taken as >= 2)."
        V.append(f"A_{q} several times smaller in TT than in TR/TU: " + verdict(
            True if lo >= 2 else ("partial" if lo >= 1.3 else False), txt, txt,
            txt + " Larger in TR/TU, but not several times everywhere."))
    a3 = c["A3_vs_delta"]
    parts, oks = [], []
    for name, pts in a3.items():
        if len(pts) >= 2:
            d = np.array([p[0] for p in pts])
            y = np.array([p[1] for p in pts])
            rho = float(np.corrcoef(np.argsort(np.argsort(d)), np.argsort(np.argsort(y)))[0, 1])
            oks.append(rho)
            parts.append(f"{name}: rank correlation {rho:+.2f} (" + ", ".join(f"{a:g}: {b:.3f}" for a, b in pts)
                         + f" um; {pts[-1][1] / pts[0][1] - 1:+.0%} from Delta {pts[0][0]:g} to {pts[-1][0]:g})")
    if oks:
        V.append("A_3 smaller for smaller Delta: " + verdict(
            True if min(oks) >= 0.75 else ("partial" if np.mean(oks) > 0 else False),
            "; ".join(parts) + ".", "; ".join(parts) + ".", "; ".join(parts) + "."))
    else:
        V.append("A_3 smaller for smaller Delta: not tested (one vesicle in this mode).")
    f2 = [x for k, x in rat.items() if k.startswith("F2_") and math.isfinite(x)]
    f3 = [x for k, x in rat.items() if k.startswith("F3_") and math.isfinite(x)]
    if f2:
        txt = (f"fluctuation of A_2 TT/TR and TT/TU = {min(f2):.3f}-{max(f2):.3f}, of A_3 {min(f3):.2f}-{max(f3):.2f} "
               "('much less' taken as < 0.3).")
        V.append("Low modes fluctuate much less in TT than in TR/TU: " + verdict(
            True if max(f2) < 0.3 else ("partial" if max(f2) < 0.7 else False), txt, txt, txt))
    for (lab, name), s in c["spectra"].items():
        z, ls, ex = s["ratio_eps_zero_tension"], s["ratio_eps_large_S"], s["exponent"]
        ez, el = s["exponent_eps_zero_tension"], s["exponent_eps_large_S"]
        closer = "zero tension" if abs(ex - ez) < abs(ex - el) else "eps(q) with the large-S tension"
        expect = "eps(q) with the large-S tension" if name == "TT" else "zero tension"
        txt = (f"fitted exponent {ex:.2f} against {ez:.2f} (zero tension) and {el:.2f} (eps(q), 0.77 S sqrt(Delta) = "
               f"{s['tension_large_S']:.1f}): the shape is closer to {closer}. Level: measured/zero-tension law "
               f"{z:.2f}, measured/eps(q) large-S {ls:.2f} (both far below 1; about 0.21 expected from var|r_q| "
               "against <|r_q|^2>, see section 2).")
        V.append(f"Spectrum {name} at {lab.replace('S', 'S = ')} (experiments: {expect}): " +
                 verdict(closer == expect, txt, txt))
    tr = c.get("tr")
    if tr:
        ok_a3 = tr["corr_A2_A3"] < -0.2 and tr["frac_A3_max"] > tr["chance_A3_max"] + 0.15
        ok_th = tr["frac_theta_min"] > tr["chance_theta_min"] + 0.15 and abs(tr["best_lag_A2_theta_T"]) <= 0.1
        txt = (f"over {tr['n']} TR realisations ({tr['n_A2_minima']} A_2 minima): corr(A_2, A_3) = "
               f"{tr['corr_A2_A3']:+.2f} at zero lag ({tr['best_corr_A2_A3']:+.2f} at best, lag "
               f"{tr['best_lag_A2_A3_T']:+.2f} T); A_2 minima with an A_3 maximum within T/10 {tr['frac_A3_max']:.2f} "
               f"(chance {tr['chance_A3_max']:.2f}). Theta: corr(A_2, theta) = {tr['corr_A2_theta']:+.2f} at zero lag "
               f"({tr['best_corr_A2_theta']:+.2f} at best, lag {tr['best_lag_A2_theta_T']:+.2f} T; theta is a "
               f"sawtooth, not a sine), A_2 minima with a theta minimum within T/10 {tr['frac_theta_min']:.2f} "
               f"(chance {tr['chance_theta_min']:.2f}). The TR realisations turn their axis "
               f"{tr['turns_per_period']:.2f} times by pi per flow period (flips between trembling stretches). "
               "Criteria: A_3 coincides if corr < -0.2 and matches exceed chance by 0.15; theta if its matches exceed "
               "chance by 0.15 and its best lag is within T/10.")
        V.append("TR: A_2 dips coincide with A_3 peaks and theta minima: " +
                 verdict(True if ok_a3 and ok_th else ("partial" if ok_a3 or ok_th else False), txt, txt, txt))
    else:
        V.append("TR: A_2 dips against A_3 peaks: no realisation reached TR; not measured.")
    for D, rr in c["intermittent"].items():
        flips = [r for r in rr if r["frac_TR"] > 0 and r["frac_TU"] > 0 and r["switches"] >= 2]
        dw = [r["dwell_mean_TU_s"] / r["flow_period_s"] for r in rr if math.isfinite(r["dwell_mean_TU_s"])]
        txt = (f"Delta {D:g}: {len(flips)} of {len(rr)} realisations have both TR and TU windows and >= 2 switches "
               f"(TU fraction {', '.join(format(r['frac_TU'], '.2f') for r in rr)}; switches "
               f"{', '.join(str(r['switches']) for r in rr)}; mean TU dwell "
               f"{', '.join(format(x, '.1f') for x in dw) or '-'} flow periods; axis turns per flow period "
               f"{', '.join(format(r['turns_per_period'], '.2f') for r in rr)}); every realisation's whole-segment "
               f"rule: {', '.join(r['regime'] for r in rr)}.")
        V.append(f"Intermittency at S = {INTERMITTENT[0]}, Lambda = {INTERMITTENT[1]}: " + verdict(
            True if len(flips) == len(rr) else ("partial" if flips else False), txt, txt, txt))
    return V


def run(quick: bool, out: str, log=print, keep_runs: bool = False, hydrodynamics: str = "leading",
        lambda_tr: float | None = None, lambda_tu: float | None = None) -> dict:
    """Run the study; ``keep_runs`` keeps the run files in ``out``/runs (otherwise a temporary folder, removed)."""
    t_start = time.perf_counter()
    cfg = config(quick, hydrodynamics, lambda_tr, lambda_tu)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = None
    if keep_runs:
        run_dir = out / "runs"
        run_dir.mkdir(exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="shapes_spectra_")
        run_dir = Path(tmp.name)
    try:
        return _run(cfg, out, run_dir, log, t_start)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _run(cfg, out, run_dir, log, t_start):
    quick = cfg.quick
    runs = plan_runs(cfg)
    rows, tr, files, walls = [], [], {}, {}
    t_runs = 0.0
    for name, D, segs, win in runs:
        path = run_dir / f"{name}.nc"
        sc = make_scene(name, D, segs, cfg, path, win)
        t0 = time.perf_counter()
        p = run_scene(sc, overwrite=True)
        walls[name] = time.perf_counter() - t0
        t_runs += walls[name]
        files[name] = p
        rr = run_rows(p, name, D, [s["label"] for s in segs], cfg.q_fit)
        rows += rr
        tr += tr_records(p, name, D, rr) if name.startswith("regimes_") else []
        log(f"{name}: {walls[name]:.1f} s; regimes " + ", ".join(f"{r['intended']}->{r['regime']}" for r in rr))
    c = conclusions(rows, tr, cfg)
    c["verdicts"] = make_verdicts(c, cfg)
    png = plot_all(rows, tr, c, cfg, files, out)
    write_csv(rows, out / "shapes_spectra.csv", cfg.q_max)
    timing = {"runs": t_runs, "per_run": walls}
    timing["total"] = time.perf_counter() - t_start
    write_nc(rows, tr, out / "shapes_spectra.nc",
             {"mode": "quick" if quick else "full", "q_max": cfg.q_max, "ensemble": cfg.ensemble,
              "run_wall_s": walls, "verdicts": c["verdicts"]})
    timing["total"] = time.perf_counter() - t_start
    write_md(c, rows, tr, cfg, timing, out, runs)
    for v in c["verdicts"]:
        log("  " + v)
    log(f"total {timing['total']:.1f} s")
    return {"rows": rows, "tr": tr, "conclusion": c, "timing": timing, "files": files, "png": png, "config": cfg}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="q_max 4, Delta 0.64 only, short runs (< 60 s)")
    ap.add_argument("--out", default=None, help="output folder (default studies/results/shapes_spectra; with --quick "
                    "its quick/, so that a quick run never replaces the committed results)")
    ap.add_argument("--keep-runs", action="store_true", help="keep the run files in OUT/runs")
    ap.add_argument("--hydrodynamics", choices=("leading", "second"), default="leading",
                    help="the runs' model.hydrodynamics (second: the vesicles inside the mobility validity map; "
                         "default folder studies/results/shapes_spectra_second)")
    for k, fl in REGIME_FLOWS[1:]:
        ap.add_argument(f"--lambda-{k.lower()}", type=float, default=None,
                        help=f"Lambda of the {k} segments (default {fl['Lambda']:g}: mid-regime in the leading order's "
                             "diagram)")
    a = ap.parse_args(argv)
    base = DEFAULT_OUT if a.hydrodynamics == "leading" else HERE / "results" / f"shapes_spectra_{a.hydrodynamics}"
    out = a.out or str(Path(base) / "quick" if a.quick else base)
    run(a.quick, out, keep_runs=a.keep_runs, hydrodynamics=a.hydrodynamics, lambda_tr=a.lambda_tr,
        lambda_tu=a.lambda_tu)


if __name__ == "__main__":
    main()
