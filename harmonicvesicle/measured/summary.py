"""Measured vesicles: the analysis of a measurement's records, the run's analysis and what a measurement adds.

Stage: measured. Owns :func:`measured_summary`: the run's own analysis (:func:`harmonicvesicle.runtime.analyse`)
of theta(t), A_q(t) of a measurement, with the period from the longest stretch of consecutive finite frames,
the contour-noise floor (estimated from the spectrum and predicted from the pixel noise), contour snapshots
and frame counts. Imports errors, config, observe, analysis, io, runtime and the measured package's own
modules; not sweeps or plots.

A frame without an accepted contour is recorded as missing (NaN theta and A_q): the statistics of a segment
use its finite frames; the period (winding of theta, spectral test), which needs uniform sampling, uses the
longest stretch of consecutive finite frames (``period_frames``).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from harmonicvesicle.measured.noise import (NOISE_FLOOR_Q_MIN, contour_length_factor, estimate_noise_floor,
                                            predicted_noise_floor)
from harmonicvesicle.measured.records import MeasuredRecords


def _longest_finite_run(ok: np.ndarray) -> slice:
    best, start, best_len = slice(0, 0), None, 0
    for i, v in enumerate(list(ok) + [False]):
        if v and start is None:
            start = i
        elif not v and start is not None:
            if i - start > best_len:
                best, best_len = slice(start, i), i - start
            start = None
    return best


def measured_summary(rec: MeasuredRecords, theta, A, segments, *, skip_fraction=0.0, window_s=None,
                     alpha=0.01, area=None):
    """The run's analysis (:func:`harmonicvesicle.runtime.run.analyse`) of the measured records, with what a
    measurement adds: the period from the longest stretch of consecutive finite frames, the noise floor
    (estimated from the spectrum and predicted from the pixel noise), contour snapshots, frame counts."""
    from harmonicvesicle.analysis import summarize_stretch
    from harmonicvesicle.runtime import REGIME_CLASSES, _window, analyse

    dt = rec.frame_interval_s
    ok = ~rec.missing & np.isfinite(theta) & np.all(np.isfinite(A), axis=1)
    win = float(window_s) if window_s is not None else math.nan
    scene = SimpleNamespace(
        run=SimpleNamespace(sample_interval_s=dt, analysis_skip_fraction=skip_fraction, period_significance=alpha,
                            regime_window_periods=1.0),
        vesicle=SimpleNamespace(bending_rigidity_kT=math.nan, radius_um=math.nan),
        model=SimpleNamespace(noise=False), flow_period_s=lambda j: win)
    plan = SimpleNamespace(scene=scene, segments=segments, problem=None)
    t = rec.time
    records = {"time": t[ok], "theta": theta[None, ok], "A": A[None, ok], "tension": np.full((1, ok.sum()), np.nan)}
    out = analyse(plan, records, np.zeros((1, 3)))
    nq = A.shape[1]
    q = np.arange(nq)
    n_seg = len(segments)
    period_frames = np.zeros((1, n_seg), dtype=np.int32)
    frames_total = np.zeros((1, n_seg), dtype=np.int32)
    frames_missing = np.zeros((1, n_seg), dtype=np.int32)
    floor = np.full((1, n_seg), np.nan)
    floor_err = np.full((1, n_seg), np.nan)
    floor_pred = np.full((1, n_seg, nq), np.nan)
    pix_noise = np.full((1, n_seg), np.nan)
    edge_slope = np.full((1, n_seg), np.nan)
    msq = np.full((1, n_seg, nq), np.nan)
    mean_r = np.full((1, n_seg), np.nan)
    s_px = float(rec.settings.get("smoothing_px", math.nan)) if rec.kind == "frames" else math.nan
    for j, g in enumerate(segments):
        sel = _window(t, g, skip_fraction)
        frames_total[0, j] = int(sel.sum())
        frames_missing[0, j] = int((sel & ~ok).sum())
        good = sel & ok
        if good.sum() < 4:
            continue
        msq[0, j] = np.mean(A[good] ** 2, axis=0)
        mean_r[0, j] = float(np.mean(A[good, 0]))
        R_px = mean_r[0, j] / rec.pixel_size_um if rec.pixel_size_um else math.nan
        shape = np.exp(-(q * s_px / R_px) ** 2) if math.isfinite(s_px) and math.isfinite(R_px) else None
        b, e, _, _ = estimate_noise_floor(q, msq[0, j], shape=shape)
        floor[0, j], floor_err[0, j] = b, e
        if rec.kind == "frames":
            nz = rec.noise[sel & np.isfinite(rec.noise)]
            sl = rec.slope[good & np.isfinite(rec.slope)]
            if nz.size and sl.size:
                pix_noise[0, j], edge_slope[0, j] = float(np.median(nz)), float(np.mean(sl))
                floor_pred[0, j] = predicted_noise_floor(
                    q, pixel_noise=pix_noise[0, j], edge_slope=edge_slope[0, j], smoothing_px=s_px, radius_px=R_px,
                    pixel_size_um=rec.pixel_size_um,
                    length_factor=contour_length_factor(rec.radius[good], rec.pixel_size_um))
        if frames_missing[0, j]:
            # the period needs uniform sampling: the longest stretch of consecutive finite frames
            idx = np.nonzero(sel)[0]
            run = _longest_finite_run(ok[idx])
            stretch = idx[run]
            period_frames[0, j] = stretch.size
            fields = ("period", "period_spread", "period_method", "period_reason", "period_winding",
                      "period_spectral", "period_p_value", "axis_turns")
            if stretch.size >= 4:
                s = summarize_stretch(theta[stretch], A[stretch], dt, alpha=alpha)
                vals = (s.period, s.period_spread, s.period_method, s.period_reason, s.period_winding,
                        s.period_spectral, s.period_p_value, s.axis_turns)
            else:
                vals = (math.nan, math.nan, 0, 4, math.nan, math.nan, math.nan, math.nan)
            for name, v in zip(fields, vals):
                out[name][1][0, j] = v
            k = [int(c) for c in REGIME_CLASSES].index(int(out["regime"][1][0, j])) \
                if int(out["regime"][1][0, j]) in REGIME_CLASSES else None
            out["ensemble_period"][1][j] = math.nan
            out["ensemble_period_count"][1][j] = 0
            if k is not None and math.isfinite(vals[0]):
                out["ensemble_period"][1][j, k] = vals[0]
                out["ensemble_period_count"][1][j, k] = 1
        else:
            period_frames[0, j] = int(good.sum())
    out["period_frames"] = (("realization", "segment"), period_frames, {
        "long_name": "frames behind the period: the longest stretch of consecutive finite frames of the analysis "
                     "window (the period needs uniform sampling; the other statistics use every finite frame)",
        "units": "1"})
    out["frame_count"] = (("realization", "segment"), frames_total, {
        "long_name": "frames in the analysis window", "units": "1"})
    out["missing_frame_count"] = (("realization", "segment"), frames_missing, {
        "long_name": "frames of the analysis window without an accepted contour (left out of its statistics)",
        "units": "1"})
    out["mean_square_amplitude"] = (("realization", "segment", "q"), msq, {
        "long_name": "<A_q^2> = <|r_q|^2> over the finite frames of the analysis window (contour noise included)",
        "units": "um2"})
    out["contour_noise_floor"] = (("realization", "segment"), floor, {
        "long_name": "contour-noise floor V_0 estimated from the spectrum alone: <A_q^2> = a q^-beta + V_0 "
                     f"exp(-(q s/R)^2) fitted at q >= max({NOISE_FLOOR_Q_MIN}, q_obs/2) (s the smoothing, R the mean radius in px; "
                     "flat for contour files)", "units": "um2"})
    out["contour_noise_floor_error"] = (("realization", "segment"), floor_err, {
        "long_name": "standard error of contour_noise_floor (from the fit's residuals)", "units": "um2"})
    out["contour_noise_floor_predicted"] = (("realization", "segment", "q"), floor_pred, {
        "long_name": "contour-noise floor V_q predicted from the pixel noise and the edge slope, p^2 sigma^2 I / "
                     "(8 pi^2.5 s g^2) exp(-(q s/R)^2), I the integral of ds/rho^2 along the contour (NaN for "
                     "contour files)", "units": "um2"})
    out["pixel_noise"] = (("realization", "segment"), pix_noise, {
        "long_name": "standard deviation of the pixel noise in units of the local background (robust, from "
                     "neighbour differences outside the objects)", "units": "1"})
    out["edge_slope"] = (("realization", "segment"), edge_slope, {
        "long_name": "mean slope of the smoothed flat field across the contour", "units": "px-1"})
    # contour snapshots (as a run's, about the centroid here)
    m = 128
    n_snap = 4
    snaps = np.full((n_seg, n_snap, m), np.nan)
    snap_t = np.full((n_seg, n_snap), np.nan)
    step = rec.radius.shape[1] // m
    for j, g in enumerate(segments):
        for k, frac in enumerate((0.25, 0.5, 0.75, 1.0)):
            tk = g["start_s"] + frac * (g["end_s"] - g["start_s"])
            inside = np.nonzero(ok & (t > g["start_s"]) & (t <= g["end_s"] + 1e-9))[0]
            if inside.size:
                i = int(inside[np.argmin(np.abs(t[inside] - tk))])
                snaps[j, k] = rec.radius[i, ::step][:m]
                snap_t[j, k] = t[i]
    out["contour_radius"] = (("segment", "snapshot", "phi"), snaps, {
        "long_name": "measured contour radius about its centroid at 1/4, 1/2, 3/4 and the end of each segment",
        "units": "um"})
    out["contour_phi"] = (("phi",), 2 * np.pi * np.arange(m) / m, {"long_name": "azimuth of the contour samples",
                                                                 "units": "rad"})
    out["contour_time"] = (("segment", "snapshot"), snap_t, {"long_name": "time of the contour snapshot",
                                                             "units": "s"})
    return out
