"""One stretch of constant flow: its analysis window in a segment and its summary (regime, mean and rms
of theta, period, spectra, steady-negative flag, intermittency), as the experiments report it.

Owns: :func:`segment_window` (the records of a segment that its statistics use; the one window rule of
the run's analysis and of the report) and :func:`summarize_stretch` (the one per-stretch summary of the
run's analysis, the measured vesicles, the report and the studies).
Stage: analysis. Imports errors, observe (the regime rule and its codes) and the analysis modules
spectra, periods and intermittency; numpy.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from harmonicvesicle.analysis.intermittency import Intermittency, intermittency
from harmonicvesicle.analysis.periods import _REASON_CODE, PEAK_ALPHA, stretch_period
from harmonicvesicle.analysis.spectra import stretch_spectra
from harmonicvesicle.errors import ParameterError
from harmonicvesicle.observe import TR, regime_from_inclination

__all__ = ["segment_window", "StretchSummary", "summarize_stretch"]


# ------------------------------------------------------------------ the analysis window of a segment
def segment_window(t: np.ndarray, start_s: float, end_s: float, skip_fraction: float) -> np.ndarray:
    """The records of one segment that its statistics use: after ``skip_fraction`` of it, to its end.

    ``t`` the record times (s), the segment [start_s, end_s]; a boolean mask of ``t`` (times within
    1e-9 s of a bound are taken as on it). The window of the run's analysis, of the measured vesicles
    and of the report.
    """
    skip = start_s + skip_fraction * (end_s - start_s)
    return (t > skip + 1e-9) & (t <= end_s + 1e-9)


# ------------------------------------------------------------------ one stretch
class StretchSummary(NamedTuple):
    """What the experiments report for one stretch of constant flow (one realisation)."""

    regime: int                       # -1 undetermined, 0 TT, 1 TR, 2 TU (the rule over the whole stretch)
    theta_mean: float
    theta_rms: float                  # standard deviation about the mean
    period: float                     # NaN with a reason (period_reason)
    mean_spectrum: np.ndarray         # <A_q>, q = 0..q_obs
    fluctuation_spectrum: np.ndarray  # <(A_q - <A_q>)^2>
    period_spread: float = math.nan   # spread of the revolutions (TU)
    period_method: int = 0            # PERIOD_METHODS code
    period_reason: int = 0            # PERIOD_REASONS code
    period_winding: float = math.nan  # from the winding of theta, whatever the regime
    period_spectral: float = math.nan  # from the significant spectral peak (halved frequency in TU)
    period_p_value: float = math.nan
    axis_turns: float = math.nan      # net turns of the axis by pi
    steady_negative: bool = False     # TR by the rule, mean < -rms and no significant oscillation
    windows: Intermittency | None = None


def summarize_stretch(theta, amplitudes, dt: float, *, window: float | None = None,
                      alpha: float = PEAK_ALPHA) -> StretchSummary:
    """Regime, mean/rms of theta, period (:func:`stretch_period`), spectra, the steady-negative flag and,
    with ``window``, the intermittency (:func:`intermittency`) of a stretch: the one per-stretch summary
    of the run's analysis, the report and the studies.

    ``theta`` (n_time,), ``amplitudes`` (n_time, q_obs+1) with q_obs >= 2, sampled at interval dt.
    Steady negative inclination: the rule says TR, mean(theta) < -rms(theta) (the mirror image of TT)
    and neither theta nor A_2 has a significant spectral peak (a small trembling about a negative mean
    is TR, not steady).
    """
    th = np.asarray(theta, dtype=np.float64)
    A = np.asarray(amplitudes, dtype=np.float64)
    if th.ndim != 1 or A.ndim != 2 or A.shape[0] != th.size or A.shape[1] < 3:
        raise ParameterError("amplitudes", A.shape, f"shape ({th.size}, q_obs+1) with q_obs >= 2")
    regime = regime_from_inclination(th)
    mean, fluct = stretch_spectra(A, axis=0)
    m = float(th.mean()) if th.size else math.nan
    r = float(th.std()) if th.size else math.nan
    sp = stretch_period(th, A[:, 2], dt, regime, alpha=alpha)
    negative = bool(regime == TR and m < -r and not math.isfinite(sp.spectral))
    if negative:
        sp = sp._replace(period=math.nan, spread=math.nan, method=0, reason=_REASON_CODE["steady"])
    win = intermittency(th, dt, window) if window is not None and math.isfinite(window) else None
    return StretchSummary(regime=regime, theta_mean=m, theta_rms=r, period=sp.period, mean_spectrum=mean,
                          fluctuation_spectrum=fluct, period_spread=sp.spread, period_method=sp.method,
                          period_reason=sp.reason, period_winding=sp.winding.period, period_spectral=sp.spectral,
                          period_p_value=sp.p_value, axis_turns=sp.winding.turns, steady_negative=negative,
                          windows=win)
