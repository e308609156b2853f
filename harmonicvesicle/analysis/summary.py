"""The summary of recorded observables: per realisation and segment, and per regime over the ensemble.

Stage: analysis. Input: the records (time, theta, A_q, tension, optionally the modes and the
energy monitor's errors) and an :class:`AnalysisSpec` saying how they were sampled and which rules
apply; output: an ``xarray.Dataset``. A simulated run (the plan's ``analysis``) and measured frames
(:mod:`harmonicvesicle.measured`) build their own ``AnalysisSpec``: the analysis knows nothing of
scenes or plans. May import errors, observe and the other analysis modules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from harmonicvesicle.analysis.periods import PERIOD_METHODS, PERIOD_REASONS
from harmonicvesicle.analysis.spectra import equilibrium_section_spectrum, projected_section_spectrum, thermal_spectrum
from harmonicvesicle.analysis.stretch import segment_window, summarize_stretch
from harmonicvesicle.observe import TR, TT, TU, UNDETERMINED, equatorial_radius, flag_attrs

REGIME_CLASSES = (TT, TR, TU)       # the classes of the ensemble summaries and of the regime fractions
STATUS_OK = 0                        # realisation status code of a realisation that ran to its end


@dataclass(frozen=True)
class AnalysisSpec:
    """How records were sampled and which rules their analysis applies.

    ``segments``: per flow segment a mapping with ``start_s`` and ``end_s``; ``window_s``: per
    segment the length of the intermittency windows (s; not finite: the whole analysis window);
    ``window_periods``: that length in flow periods (for the variables' descriptions);
    ``thermal``: the records carry thermal noise (the thermal predictions are added, which need
    ``kT_over_kappa``, ``radius_um`` and the mode table ``modes``); ``modes`` is also what the
    simulated 3D spectrum and the contour snapshots are computed with when the records hold the
    modes ("u"). ``status_codes``: the realisation status codes and their names, for the file.
    """

    segments: tuple
    sample_interval_s: float
    skip_fraction: float
    period_significance: float
    window_s: tuple
    window_periods: float
    thermal: bool = False
    kT_over_kappa: float = math.nan
    radius_um: float = math.nan
    modes: object = None
    status_codes: tuple = ((0, "ok"),)


def _window(t, g, skip_fraction):
    return segment_window(t, g["start_s"], g["end_s"], skip_fraction)


def _flags(names: dict) -> dict:
    return {"flag_values": np.array(sorted(names), dtype=np.int32),
            "flag_meanings": " ".join(names[k] for k in sorted(names))}


def _nanmean(x, axis=0):
    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore"):
        n = np.sum(np.isfinite(x), axis=axis)
        tot = np.nansum(x, axis=axis)
        return np.where(n > 0, tot / np.maximum(n, 1), np.nan)


def _full(shape, value=np.nan, dtype=float):
    return np.full(shape, value, dtype=dtype)


def _thermal_predictions(spec: AnalysisSpec, q: np.ndarray, sigma: float, nq: int):
    """eps(q) and its exact section projection at tension sigma (NaN arrays where not predicted)."""
    eps, proj = _full(nq), _full(nq)
    if spec.thermal and math.isfinite(sigma):
        with np.errstate(invalid="ignore", divide="ignore"):
            eps[2:] = thermal_spectrum(q[2:], spec.radius_um, spec.kT_over_kappa, 1.0, sigma)
            proj[:] = equilibrium_section_spectrum(spec.modes, spec.radius_um, spec.kT_over_kappa, 1.0, sigma,
                                                   nq - 1)
    return eps, proj


def _stretches(spec: AnalysisSpec, rec: dict) -> dict:
    """Per realisation and segment: the stretch summary of the records in the segment's window."""
    t, theta, A, tension = rec["time"], rec["theta"], rec["A"], rec["tension"]
    n_real, nq, n_seg = theta.shape[0], A.shape[2], len(spec.segments)
    q = np.arange(nq)
    dt = spec.sample_interval_s
    rs = (n_real, n_seg)
    r = {"regime": _full(rs, UNDETERMINED, np.int32), "negative": np.zeros(rs, dtype=bool),
         "method": np.zeros(rs, dtype=np.int32), "reason": _full(rs, 5, np.int32),      # not_finite until measured
         "switches": np.zeros(rs, dtype=np.int32), "win_len": _full(n_seg),
         "win_count": np.zeros(n_seg, dtype=np.int32), "win_labels": {}, "dwells": {},
         "fractions": _full(rs + (len(REGIME_CLASSES),))}
    for name in ("th_mean", "th_rms", "period", "spread", "p_wind", "p_spec", "p_val", "turns", "sig_mean",
                 "frac_neg"):
        r[name] = _full(rs)
    for name in ("A_mean", "A_fluct", "eps", "proj"):
        r[name] = _full(rs + (nq,))
    for j, g in enumerate(spec.segments):
        sel = _window(t, g, spec.skip_fraction)
        if sel.sum() < 4:
            r["reason"][:, j] = 4                          # too_short
            continue
        for e in range(n_real):
            th, Ae = theta[e, sel], A[e, sel]
            if not (np.all(np.isfinite(th)) and np.all(np.isfinite(Ae))):
                continue
            w = spec.window_s[j] if math.isfinite(spec.window_s[j]) else sel.sum() * dt
            summ = summarize_stretch(th, Ae, dt, window=w, alpha=spec.period_significance)
            r["regime"][e, j], r["negative"][e, j] = summ.regime, summ.steady_negative
            r["th_mean"][e, j], r["th_rms"][e, j] = summ.theta_mean, summ.theta_rms
            r["period"][e, j], r["spread"][e, j] = summ.period, summ.period_spread
            r["method"][e, j], r["reason"][e, j] = summ.period_method, summ.period_reason
            r["p_wind"][e, j], r["p_spec"][e, j] = summ.period_winding, summ.period_spectral
            r["p_val"][e, j], r["turns"][e, j] = summ.period_p_value, summ.axis_turns
            r["A_mean"][e, j], r["A_fluct"][e, j] = summ.mean_spectrum, summ.fluctuation_spectrum
            r["sig_mean"][e, j] = float(np.mean(tension[e, sel]))
            iw = summ.windows
            r["fractions"][e, j], r["frac_neg"][e, j], r["switches"][e, j] = (iw.fractions, iw.fraction_negative,
                                                                              iw.n_switches)
            r["win_len"][j], r["win_count"][j] = iw.window, iw.labels.size
            r["win_labels"][e, j] = iw.labels
            r["dwells"][e, j] = (iw.dwell_regime, iw.dwell_time, iw.dwell_censored)
            r["eps"][e, j], r["proj"][e, j] = _thermal_predictions(spec, q, r["sig_mean"][e, j], nq)
    return r


def _dwell_tables(r: dict, n_real: int, n_seg: int) -> dict:
    """The window labels and dwells of every stretch padded into arrays, and the mean dwell per class."""
    rs = (n_real, n_seg)
    n_win = max([1] + [v.size for v in r["win_labels"].values()])
    n_dwell = max([1] + [v[0].size for v in r["dwells"].values()])
    d = {"window_regime": _full(rs + (n_win,), UNDETERMINED, np.int32),
         "dwell_regime": _full(rs + (n_dwell,), UNDETERMINED, np.int32), "dwell_time": _full(rs + (n_dwell,)),
         "dwell_censored": np.zeros(rs + (n_dwell,), dtype=bool), "dwell_count": np.zeros(rs, dtype=np.int32),
         "dwell_mean": _full(rs + (len(REGIME_CLASSES),))}
    for (e, j), lab in r["win_labels"].items():
        d["window_regime"][e, j, :lab.size] = lab
        reg, dur, cen = r["dwells"][e, j]
        d["dwell_regime"][e, j, :reg.size], d["dwell_time"][e, j, :reg.size] = reg, dur
        d["dwell_censored"][e, j, :reg.size] = cen
        d["dwell_count"][e, j] = reg.size
        for k, c in enumerate(REGIME_CLASSES):
            dd = dur[(reg == c) & ~cen]
            if dd.size:
                d["dwell_mean"][e, j, k] = float(dd.mean())
    return d


def _ensemble_summaries(spec: AnalysisSpec, r: dict, nq: int) -> dict:
    """Per segment and regime class: means over the realisations in that class (never pooled across
    regimes), their number and the spread of their periods; the fractions and dwells over all."""
    regime, dwells = r["regime"], r["dwells"]
    n_real, n_seg = regime.shape
    q = np.arange(nq)
    cs = (n_seg, len(REGIME_CLASSES))
    m = {"count": np.zeros(cs, dtype=np.int32), "period_n": np.zeros(cs, dtype=np.int32),
         "dwell_n": np.zeros(cs, dtype=np.int32)}
    for name in ("th_mean", "th_rms", "period", "period_std", "sig", "frac", "dwell_mean"):
        m[name] = _full(cs)
    for name in ("A_mean", "A_fluct", "eps", "proj"):
        m[name] = _full(cs + (nq,))
    for j in range(n_seg):
        m["frac"][j] = _nanmean(r["fractions"][:, j], axis=0)
        for k, c in enumerate(REGIME_CLASSES):
            mem = regime[:, j] == c
            m["count"][j, k] = int(mem.sum())
            d = [dwells[e, j][1][(dwells[e, j][0] == c) & ~dwells[e, j][2]] for e in range(n_real) if (e, j) in dwells]
            d = np.concatenate(d) if d else np.zeros(0)
            m["dwell_n"][j, k] = d.size
            if d.size:
                m["dwell_mean"][j, k] = float(d.mean())
            if not mem.any():
                continue
            m["th_mean"][j, k], m["th_rms"][j, k] = r["th_mean"][mem, j].mean(), r["th_rms"][mem, j].mean()
            per = r["period"][mem, j][np.isfinite(r["period"][mem, j])]
            m["period_n"][j, k] = per.size
            if per.size:
                m["period"][j, k] = float(per.mean())
            if per.size >= 2:
                m["period_std"][j, k] = float(per.std(ddof=1))
            m["sig"][j, k] = float(r["sig_mean"][mem, j].mean())
            m["A_mean"][j, k], m["A_fluct"][j, k] = r["A_mean"][mem, j].mean(axis=0), r["A_fluct"][mem, j].mean(axis=0)
            if spec.thermal and math.isfinite(m["sig"][j, k]):
                with np.errstate(invalid="ignore", divide="ignore"):
                    m["eps"][j, k, 2:] = thermal_spectrum(q[2:], spec.radius_um, spec.kT_over_kappa, 1.0,
                                                          m["sig"][j, k])
                    m["proj"][j, k] = equilibrium_section_spectrum(spec.modes, spec.radius_um, spec.kT_over_kappa,
                                                                   1.0, m["sig"][j, k], nq - 1)
    return m


def _mode_summaries(spec: AnalysisSpec, rec: dict, regime: np.ndarray, out: dict, per_regime: str, nq: int):
    """From the stored modes: the simulated 3D spectrum projected onto the section (per realisation and
    per regime class) and contour snapshots of realisation 0; added to ``out``."""
    t = rec["time"]
    n_real, n_seg = regime.shape
    r0 = spec.radius_um
    rs, cs = (n_real, n_seg), (n_seg, len(REGIME_CLASSES))
    RSQ, SCQ = ("realization", "segment", "q"), ("segment", "regime_class", "q")
    proj_sim = _full(rs + (nq,))
    e_proj_sim = _full(cs + (nq,))
    n_snap = 4
    phi = np.linspace(0.0, 2 * math.pi, 128, endpoint=False)
    snaps = np.full((n_seg, n_snap, phi.size), np.nan)
    snap_t = np.full((n_seg, n_snap), np.nan)
    for j, g in enumerate(spec.segments):
        sel = _window(t, g, spec.skip_fraction)
        if sel.sum() >= 4:
            for e in range(n_real):
                uu = rec["u"][e, sel, :]
                if np.all(np.isfinite(uu)):
                    var = (uu ** 2).mean(axis=0) - uu.mean(axis=0) ** 2
                    proj_sim[e, j] = projected_section_spectrum(spec.modes, var, r0, nq - 1)
            for k, c in enumerate(REGIME_CLASSES):
                mem = (regime[:, j] == c) & np.all(np.isfinite(proj_sim[:, j]), axis=-1)
                if mem.any():
                    e_proj_sim[j, k] = proj_sim[mem, j].mean(axis=0)
        for k, frac in enumerate((0.25, 0.5, 0.75, 1.0)):
            tk = g["start_s"] + frac * (g["end_s"] - g["start_s"])
            i = int(np.argmin(np.abs(t - tk)))
            if np.all(np.isfinite(rec["u"][0, i])):
                snaps[j, k] = equatorial_radius(spec.modes, rec["u"][0, i], phi, r0)
                snap_t[j, k] = t[i]
    out["eps_projected_simulated"] = (RSQ, proj_sim, {
        "long_name": "the simulated 3D mode variances <u^2> - <u>^2 of the realisation over the segment "
                     "projected exactly onto the section: the fluctuation <|r_q - <r_q>|^2> about the centroid "
                     "(mode covariances left out)", "units": "um2"})
    out["ensemble_eps_projected_simulated"] = (SCQ, e_proj_sim, {
        "long_name": "eps_projected_simulated" + per_regime, "units": "um2"})
    out["contour_radius"] = (("segment", "snapshot", "phi"), snaps,
                             {"long_name": "equatorial radius r(pi/2, phi) from the 3D origin of realisation 0 "
                                           "at 1/4, 1/2, 3/4 and the end of each segment", "units": "um"})
    out["contour_phi"] = (("phi",), phi, {"long_name": "azimuth of the contour samples", "units": "rad"})
    out["contour_time"] = (("segment", "snapshot"), snap_t, {"long_name": "time of the contour snapshot",
                                                             "units": "s"})


PER_REGIME = "; mean over the realisations whose segment regime is that class (NaN where none)"


def _realisation_variables(spec: AnalysisSpec, r: dict) -> dict:
    """The per-realisation, per-segment variables (dims, values, attrs) of the summary (a table)."""
    flags = flag_attrs()
    reasons, methods = _flags(PERIOD_REASONS), _flags(PERIOD_METHODS)
    rule = (f"after {spec.skip_fraction:g} of the segment; rms > pi/5 TU, else mean > rms TT, else TR")
    alpha = spec.period_significance
    RS, RSQ = ("realization", "segment"), ("realization", "segment", "q")
    return {
        "regime_class": (("regime_class",), np.array(REGIME_CLASSES, dtype=np.int32),
                         {"long_name": "regime class of the ensemble summaries and of the regime fractions",
                          "units": "1", **flags}),
        "regime": (RS, r["regime"], {"long_name": f"regime by the experiments' rule on theta over the segment "
                                                  f"({rule})", "units": "1", **flags}),
        "steady_negative_inclination": (RS, r["negative"], {
            "long_name": "steady state with negative inclination: TR by the rule, mean(theta) < -rms(theta) and no "
                         "significant spectral peak of theta or A_2 (the rule has no class for it)", "units": "1"}),
        "theta_mean": (RS, r["th_mean"], {"long_name": "mean inclination theta", "units": "rad"}),
        "theta_rms": (RS, r["th_rms"], {"long_name": "rms deviation of theta from its mean", "units": "rad"}),
        "period": (RS, r["period"], {
            "long_name": "oscillation period as the experiments define it: TU one revolution of the major axis "
                         "(2 pi; the halved A_2 frequency) from the winding of theta, 2 x duration / turns; TR 1/f of "
                         "the significant multitaper spectral peak of theta or A_2 against the local red-noise "
                         f"floor (false-alarm probability {alpha:g}); NaN with period_reason", "units": "s"}),
        "period_spread": (RS, r["spread"], {"long_name": "standard deviation of the individual revolutions (TU)",
                                            "units": "s"}),
        "period_method": (RS, r["method"], {"long_name": "how the period was obtained", "units": "1", **methods}),
        "period_reason": (RS, r["reason"], {"long_name": "why the period is what it is (measured, or why NaN)",
                                            "units": "1", **reasons}),
        "period_winding": (RS, r["p_wind"], {"long_name": "time per revolution from the winding of theta, 2 x "
                                                          "duration / turns (whatever the regime; NaN below one "
                                                          "revolution)", "units": "s"}),
        "period_spectral": (RS, r["p_spec"], {"long_name": "period from the significant spectral peak of theta or "
                                                           "A_2 (frequency halved in TU; whatever the regime; NaN "
                                                           "without a significant peak)", "units": "s"}),
        "period_p_value": (RS, r["p_val"], {"long_name": "false-alarm probability of the spectral peak (the smaller "
                                                         "of theta's and A_2's when neither is significant)",
                                            "units": "1"}),
        "axis_turns": (RS, r["turns"], {"long_name": "net turns of the major axis by pi over the analysis window "
                                                     "(wraps of theta)", "units": "1"}),
        "tension_mean": (RS, r["sig_mean"], {"long_name": "mean tension sigma r0^2/kappa", "units": "1"}),
        "A_mean": (RSQ, r["A_mean"], {"long_name": "mean contour harmonic <A_q> over the segment", "units": "um"}),
        "A_fluctuation": (RSQ, r["A_fluct"], {"long_name": "fluctuation spectrum <(A_q - <A_q>)^2> over the "
                                                           "segment", "units": "um2"}),
        "eps_thermal": (RSQ, r["eps"], {"long_name": "thermal prediction r0^2 kT/(kappa (q-1)(q+2)[q(q+1) + sigma "
                                                     "r0^2/kappa]) with the realisation's mean tension",
                                        "units": "um2"}),
        "eps_projected": (RSQ, r["proj"], {"long_name": "the thermal 3D spectrum kT/(kappa (l-1)(l+2)[l(l+1) + "
                                                        "sigma r0^2/kappa]) of the truncation projected exactly onto "
                                                        "the section: <|r_q|^2> about the centroid, with the "
                                                        "realisation's mean tension", "units": "um2"}),
    }


def _window_variables(spec: AnalysisSpec, r: dict, d: dict) -> dict:
    """The intermittency variables (windows, fractions, dwells) of the summary (a table)."""
    flags = flag_attrs()
    RS = ("realization", "segment")
    RSD = ("realization", "segment", "dwell")
    return {
        "regime_window_s": (("segment",), r["win_len"], {
            "long_name": f"length of the windows of the intermittency analysis: about "
                         f"{spec.window_periods:g} flow periods 2 pi/omega (2 pi/s without vorticity), "
                         "adjusted to tile the analysis window", "units": "s"}),
        "regime_window_count": (("segment",), r["win_count"], {"long_name": "number of windows", "units": "1"}),
        "window_regime": (("realization", "segment", "window"), d["window_regime"], {
            "long_name": "the experiments' rule on each window (undetermined beyond regime_window_count)",
            "units": "1", **flags}),
        "regime_fraction": (("realization", "segment", "regime_class"), r["fractions"], {
            "long_name": "fraction of the windows (of the time) in each regime class", "units": "1"}),
        "negative_inclination_fraction": (RS, r["frac_neg"], {
            "long_name": "fraction of the windows that the rule calls TR with mean(theta) < -rms(theta) (steady "
                         "negative inclination; part of the TR fraction)", "units": "1"}),
        "regime_switches": (RS, r["switches"], {"long_name": "changes of the window regime between consecutive "
                                                             "windows", "units": "1"}),
        "dwell_count": (RS, d["dwell_count"], {"long_name": "number of dwells (runs of windows in one regime)",
                                               "units": "1"}),
        "dwell_regime": (RSD, d["dwell_regime"], {
            "long_name": "regime of each dwell, in order (undetermined beyond dwell_count)", "units": "1", **flags}),
        "dwell_time": (RSD, d["dwell_time"], {
            "long_name": "duration of each dwell, a whole number of windows (NaN beyond dwell_count)", "units": "s"}),
        "dwell_censored": (RSD, d["dwell_censored"], {
            "long_name": "the dwell touches the start or the end of the analysis window (its true length is "
                         "longer or equal)", "units": "1"}),
        "dwell_mean": (("realization", "segment", "regime_class"), d["dwell_mean"], {
            "long_name": "mean of the uncensored dwell times in each regime class", "units": "s"}),
    }


def _ensemble_variables(m: dict) -> dict:
    """The ensemble summaries per segment and regime class (a table)."""
    SC, SCQ = ("segment", "regime_class"), ("segment", "regime_class", "q")
    return {
        "ensemble_count": (SC, m["count"], {"long_name": "number of realisations whose segment regime is that "
                                                         "class", "units": "1"}),
        "ensemble_theta_mean": (SC, m["th_mean"], {"long_name": "mean inclination" + PER_REGIME, "units": "rad"}),
        "ensemble_theta_rms": (SC, m["th_rms"], {"long_name": "rms deviation of theta" + PER_REGIME,
                                                 "units": "rad"}),
        "ensemble_period": (SC, m["period"], {"long_name": "period" + PER_REGIME + " and a finite period",
                                              "units": "s"}),
        "ensemble_period_std": (SC, m["period_std"], {"long_name": "standard deviation (ddof 1) of the periods of "
                                                                   "those realisations", "units": "s"}),
        "ensemble_period_count": (SC, m["period_n"], {"long_name": "realisations in the class with a finite period",
                                                      "units": "1"}),
        "ensemble_tension_mean": (SC, m["sig"], {"long_name": "mean tension sigma r0^2/kappa" + PER_REGIME,
                                                 "units": "1"}),
        "ensemble_A_mean": (SCQ, m["A_mean"], {"long_name": "mean contour harmonic <A_q>" + PER_REGIME,
                                               "units": "um"}),
        "ensemble_A_fluctuation": (SCQ, m["A_fluct"], {"long_name": "fluctuation spectrum <(A_q - <A_q>)^2>, each "
                                                                    "realisation's own, averaged" + PER_REGIME,
                                                       "units": "um2"}),
        "ensemble_eps_thermal": (SCQ, m["eps"], {"long_name": "thermal prediction eps(q) with the class's mean "
                                                              "tension", "units": "um2"}),
        "ensemble_eps_projected": (SCQ, m["proj"], {"long_name": "the thermal 3D spectrum projected onto the "
                                                                 "section, with the class's mean tension",
                                                    "units": "um2"}),
        "ensemble_regime_fraction": (SC, m["frac"], {"long_name": "fraction of the time in each regime class, mean "
                                                                  "over all realisations (the windows' rule)",
                                                     "units": "1"}),
        "ensemble_dwell_mean": (SC, m["dwell_mean"], {"long_name": "mean uncensored dwell time in each regime "
                                                                   "class, over the dwells of all realisations",
                                                      "units": "s"}),
        "ensemble_dwell_count": (SC, m["dwell_n"], {"long_name": "number of uncensored dwells in each regime class",
                                                    "units": "1"}),
    }


def summary_variables(spec: AnalysisSpec, rec: dict, status: np.ndarray) -> dict:
    """The summary as ``{name: (dims, values, attrs)}`` in the order the file stores it (see :func:`analyse`)."""
    n_real, nq, n_seg = rec["theta"].shape[0], rec["A"].shape[2], len(spec.segments)
    r = _stretches(spec, rec)
    out = {**_realisation_variables(spec, r), **_window_variables(spec, r, _dwell_tables(r, n_real, n_seg)),
           **_ensemble_variables(_ensemble_summaries(spec, r, nq))}
    out["ensemble_realizations"] = (("segment",), np.sum(np.isfinite(r["th_mean"]), axis=0).astype(np.int32), {
        "long_name": "realisations the segment's statistics rest on (finite records over its analysis window; a "
                     "realisation lost before or during the window is left out)", "units": "1"})
    codes = dict(spec.status_codes)
    out["realization_status"] = (("realization",), status[:, 0].astype(np.int32),
                                 {"long_name": "how the realisation's integration ended", "units": "1",
                                  "flag_values": np.array(list(codes), dtype=np.int32),
                                  "flag_meanings": " ".join(codes.values())})
    if "energy_expansion_error" in rec:
        de = np.abs(rec["energy_expansion_error"])
        with np.errstate(invalid="ignore"):
            worst = np.where(np.any(np.isfinite(de), axis=1), np.nanmax(np.where(np.isfinite(de), de, -1.0), axis=1),
                             np.nan)
        out["energy_expansion_error_max"] = (("realization",), worst, {
            "long_name": "largest |energy_expansion_error| over the realisation's samples (energy monitor), in "
                         "units of kT",
            "units": "1"})
    if "u" in rec:
        _mode_summaries(spec, rec, r["regime"], out, PER_REGIME, nq)
    return out


def analyse(spec: AnalysisSpec, rec: dict, status: np.ndarray) -> xr.Dataset:
    """Per-realisation, per-segment statistics of the recorded observables, the intermittency of each
    stretch, and ensemble summaries per regime, as an ``xarray.Dataset``.

    Per realisation and segment (dims (realization, segment[, q]); the segment's analysis window,
    after ``spec.skip_fraction`` of it; a realisation with a non-finite record in the window
    gets NaN and the undetermined regime): the experiments' regime, the steady-negative-inclination
    flag, theta mean and rms, the period with its spread, method and reason
    (:func:`harmonicvesicle.analysis.stretch_period`), both period estimates, the turns of the axis,
    mean tension, A_q mean and fluctuation, eps(q) with the realisation's tension, the projected
    spectra; the rule on windows of ``spec.window_s``: fractions of time in TT, TR, TU, switches,
    dwell times. Ensemble summaries (dims (segment, regime_class[, q])): means over the realisations
    whose segment regime is that class (never pooled across regimes), their number, the spread of
    their periods; the fractions and dwell times over all realisations.
    """
    return as_dataset(summary_variables(spec, rec, status))


def as_dataset(variables: dict) -> xr.Dataset:
    """A summary ``{name: (dims, values, attrs)}`` as a Dataset (the values are not copied)."""
    return xr.Dataset({name: xr.Variable(dims, values, attrs) for name, (dims, values, attrs) in variables.items()})


def as_variables(ds: xr.Dataset) -> dict:
    """A summary Dataset as ``{name: (dims, values, attrs)}``, data variables and coordinates alike."""
    return {name: (v.dims, v.values, dict(v.attrs)) for name, v in ds.variables.items()}
