"""Intermittency of a recorded stretch: the regime rule on consecutive windows, the fractions of time
in TT, TR and TU, the switches and the dwell times.

* Intermittency (:func:`intermittency`): the regime rule on consecutive windows (in a run
  ``run.regime_window_periods`` flow periods), fractions of time, switches, dwell times.

Stage: analysis. Imports errors and observe (the regime rule and its codes), numpy.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.observe import TR, TT, TU, regime_from_inclination

__all__ = ["Intermittency", "regime_windows", "dwell_runs", "intermittency"]


# ------------------------------------------------------------ intermittency
class Intermittency(NamedTuple):
    """The experiments' rule on consecutive windows of a stretch (:func:`intermittency`)."""

    window: float               # window length (unit of dt)
    labels: np.ndarray          # (n_windows,) int8 regime per window
    negative: np.ndarray        # (n_windows,) bool: TR by the rule with mean < -rms (steady negative tilt)
    fractions: np.ndarray       # (3,) fraction of the windows in TT, TR, TU (NaN without windows)
    fraction_negative: float    # fraction of the windows with a steady negative inclination (part of TR)
    n_switches: int             # changes of the label between consecutive windows
    dwell_regime: np.ndarray    # (n_dwells,) int8: regime of each run of equal labels
    dwell_time: np.ndarray      # (n_dwells,) its duration (whole windows)
    dwell_censored: np.ndarray  # (n_dwells,) bool: the run touches the start or the end of the stretch


def regime_windows(theta, window_samples: int):
    """The rule on consecutive non-overlapping windows of about ``window_samples`` samples that tile the
    stretch: n_w = max(1, round(n / window_samples)) windows with boundaries round(k n/n_w) (lengths differ
    by at most one sample; nothing is left out). Returns (labels int8 (n_w,), negative bool (n_w,),
    bounds int (n_w + 1,)) with ``negative`` the windows that the rule calls TR with mean(theta) <
    -rms(theta), the mirror image of the TT condition (a steady state with negative inclination)."""
    th = np.asarray(theta, dtype=np.float64)
    m = int(window_samples)
    if m < 2:
        raise ParameterError("window_samples", window_samples, ">= 2 samples per window")
    n = th.size
    if n < 2:
        return np.zeros(0, dtype=np.int8), np.zeros(0, dtype=bool), np.zeros(1, dtype=np.int64)
    nw = max(1, int(round(n / m)))
    bounds = np.round(np.linspace(0, n, nw + 1)).astype(np.int64)
    labels = np.empty(nw, dtype=np.int8)
    negative = np.zeros(nw, dtype=bool)
    for k in range(nw):
        blk = th[bounds[k]:bounds[k + 1]]
        labels[k] = regime_from_inclination(blk)
        negative[k] = labels[k] == TR and blk.mean() < -blk.std()
    return labels, negative, bounds


def dwell_runs(labels, window: float):
    """Runs of equal labels: (regime int8, duration = length * window, censored bool) per run, in order;
    the first and the last run are censored (the stretch cuts them; their true dwell is longer or equal)."""
    lab = np.asarray(labels)
    if lab.size == 0:
        return np.zeros(0, np.int8), np.zeros(0), np.zeros(0, bool)
    edges = np.nonzero(np.diff(lab) != 0)[0] + 1
    starts = np.r_[0, edges]
    ends = np.r_[edges, lab.size]
    cens = np.zeros(starts.size, dtype=bool)
    cens[0] = cens[-1] = True
    return lab[starts].astype(np.int8), (ends - starts) * float(window), cens


def intermittency(theta, dt: float, window: float) -> Intermittency:
    """Fraction of time in TT, TR and TU, switches and dwell times from the rule on consecutive windows.

    The windows are about ``window`` long (in a run ``run.regime_window_periods`` flow periods
    2 pi/omega) and tile the stretch (:func:`regime_windows`; the reported ``window`` is their mean
    length); windows with a non-finite sample are undetermined and count in no fraction. A dwell is a
    run of consecutive windows with the same label; its time is a whole number of windows, so dwell
    times are resolved to one window, and the first and last dwell are censored by the stretch.
    """
    th = np.asarray(theta, dtype=np.float64)
    m = max(2, int(round(window / dt)))
    labels, negative, bounds = regime_windows(th, m)
    n = labels.size
    length = (bounds[-1] - bounds[0]) / n * dt if n else m * dt
    good = labels >= 0
    fr = np.full(3, np.nan)
    fneg = math.nan
    if good.any():
        fr = np.array([np.mean(labels[good] == c) for c in (TT, TR, TU)])
        fneg = float(np.mean(negative[good]))
    switches = int(np.sum(np.diff(labels) != 0)) if n > 1 else 0
    reg, dur, cens = dwell_runs(labels, length)
    return Intermittency(length, labels, negative, fr, fneg, switches, reg, dur, cens)
