"""The period of a recorded stretch, as the experiments define it, with how it was obtained.

Owns: Thomson's multitaper spectrum of a stretch and the test of its peak against the local red-noise
floor, the winding of theta (revolutions of the major axis), the period rule of a stretch
(:func:`stretch_period`) and the CF codes of its method and reason (PERIOD_METHODS, PERIOD_REASONS).
Stage: analysis. Imports observe (the regime codes), numpy and scipy (lazily).

* Periods (:func:`stretch_period`): in TU one revolution of the major axis (2 pi, the experiments'
  halved A_2 frequency) from the winding of theta (:func:`winding_period`: 2 x duration / turns, with
  the spread of the individual revolutions); in TR 1/f of the most significant peak of the multitaper
  spectra of theta and A_2, tested against the local red-noise floor (:func:`spectral_peak`: AR(1) +
  white background, local median, chi-square threshold with a false-alarm probability, 1 % by
  default, calibrated on surrogates); NaN with a reason (steady, no significant peak, fewer than one
  revolution, too short, not finite). Burg's highest peak (the legacy
  :mod:`harmonicvesicle.analysis.legacy_burg`, which needs statsmodels) is kept for comparison only:
  with no test against the floor, the red thermal noise of A_2 can win (studies/analysis_scan.py: up
  to 58 times the winding period in TU at S = 3, for 3 of 16 realisations).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from harmonicvesicle.observe import TT, TU, UNDETERMINED

__all__ = ["PEAK_NW", "PEAK_ALPHA", "multitaper_spectrum", "SpectralPeak", "spectral_peak", "oscillation_period",
           "unwrap_inclination", "WindingPeriod", "pi_passage_times", "winding_period", "PERIOD_REASONS",
           "PERIOD_METHODS", "StretchPeriod", "stretch_period"]


# ------------------------------------------------- periods with a significance test
#: the peak test: multitaper time-bandwidth NW (K = 2 NW - 1 tapers), false-alarm probability, the local
#: floor's half-width and excluded core (in units of the half-bandwidth W = NW/T), and the effective
#: number of independent tests per 2W of searched band (calibrated on surrogates, see spectral_peak)
PEAK_NW = 2.0
PEAK_ALPHA = 0.01
PEAK_FLOOR_HALF_WIDTH_W = 10
PEAK_FLOOR_CORE_W = 2
PEAK_TESTS_PER_BAND = 2.0
PEAK_MIN_SAMPLES = 32

_GH_X, _GH_W = np.polynomial.hermite_e.hermegauss(32)
_GH_W = _GH_W / _GH_W.sum()


def multitaper_spectrum(x, dt: float, nw: float = PEAK_NW, pad: int = 1):
    """Thomson's multitaper spectrum of a linearly detrended stretch: (f, S, nu, W).

    K = 2 NW - 1 Slepian tapers (scipy.signal.windows.dpss); S(f) = dt mean_k |FFT(v_k x)|^2 (two-sided
    density) on the grid f = j/(nfft dt), nfft the larger of the next power of two >= pad n and 2 n/NW (so
    that the grid is at least twice as fine as the half-bandwidth W = NW/(n dt)). For a stationary
    Gaussian process S(f) ~ S_true(f) chi2_nu/nu with nu = 2K, independent at frequencies 2W apart.
    """
    from scipy.signal import detrend
    from scipy.signal.windows import dpss

    y = detrend(np.asarray(x, dtype=np.float64), type="linear")
    n = y.size
    k = max(1, int(round(2 * nw)) - 1)
    tapers = np.atleast_2d(dpss(n, nw, k))
    nfft = max(1 << int(math.ceil(math.log2(max(2, pad * n)))), int(math.ceil(2 * n / nw)))
    Y = np.fft.rfft(tapers * y[None, :], n=nfft, axis=-1)
    return np.fft.rfftfreq(nfft, dt), dt * np.mean(np.abs(Y) ** 2, axis=0), 2 * k, nw / (n * dt)


class SpectralPeak(NamedTuple):
    """The most significant spectral peak of a stretch (:func:`spectral_peak`)."""

    frequency: float        # cycles per unit of dt; NaN when not significant
    peak_frequency: float   # frequency of the highest peak-to-floor ratio (reported even when not significant)
    ratio: float            # S(f) / local red-noise floor at the peak
    p_value: float          # probability that noise alone gives a ratio this high anywhere in the band
    significant: bool
    reason: str             # "measured", "no_significant_peak", "too_short", "flat", "not_finite"
    half_bandwidth: float   # W = NW/T: the frequency resolution
    n_tests: float          # effective number of independent frequencies searched


def _red_background(f, S, nu, dt, y_var, y_r1):
    """Robust fit of the AR(1)-plus-white spectrum a/(1 + rho^2 - 2 rho cos 2 pi f dt) + b to log S."""
    from scipy.optimize import least_squares
    from scipy.special import digamma, expit

    bias = float(digamma(nu / 2) - math.log(nu / 2))   # E log(chi2_nu/nu)
    cw = np.cos(2 * np.pi * f * dt)
    use = f >= f[1] * 2
    target = np.log(np.maximum(S[use], 1e-300)) - bias

    def log_model(p, c):
        a, rho, b = math.exp(min(p[0], 700.0)), min(float(expit(p[1])), 1.0 - 1e-9), math.exp(min(p[2], 700.0))
        # 1 + rho^2 - 2 rho c, written without the cancellation near rho = 1, c = 1
        return np.log(a / ((1.0 - rho) ** 2 + 2.0 * rho * (1.0 - c)) + b)

    r1 = min(max(y_r1, 0.0), 0.99)
    scale = max(y_var * dt, 1e-300)
    p0 = [math.log(scale * (1 - r1 ** 2)), math.log((r1 + 1e-3) / (1 - r1 + 1e-3)), math.log(scale * 1e-2)]
    try:
        sol = least_squares(lambda p: log_model(p, cw[use]) - target, p0, loss="soft_l1", f_scale=1.0)
        return np.exp(log_model(sol.x, cw))
    except (ValueError, FloatingPointError):
        return np.full_like(S, float(np.median(S)) / 0.9)


def spectral_peak(x, dt: float, *, alpha: float = PEAK_ALPHA, nw: float = PEAK_NW, f_min: float | None = None,
                  f_max: float | None = None) -> SpectralPeak:
    """The dominant oscillation of a stretch x(t), tested against the local red-noise floor of its spectrum.

    Method (after Mann & Lees 1996, "robust red noise" for multitaper spectra):

    1. Thomson multitaper spectrum S(f) of the linearly detrended stretch (:func:`multitaper_spectrum`,
       NW = 2, K = 3 tapers: nu = 6 degrees of freedom, resolution W = NW/T);
    2. red-noise background B(f): the spectrum of an AR(1) process plus white noise,
       a/(1 + rho^2 - 2 rho cos 2 pi f dt) + b, fitted to log S (bias of log chi2_nu corrected) with a
       robust (soft-l1) loss, so that a peak does not pull it;
    3. local floor: the running median of the whitened S/B over +-10 W, the +-2 W core around each
       frequency left out, divided by the median of chi2_nu/nu (this absorbs what the AR(1) form misses);
    4. at each frequency of the band [max(2 W, f_min), min(f_Nyquist - W, f_max)] (at least two
       resolution cells: four cycles in the stretch) the ratio R = S/floor; under the null hypothesis
       (no line, smooth coloured noise) R ~ chi2_nu/nu times the floor's own estimation error (the median
       of N independent cells: log-normal with the asymptotic variance of a sample median, integrated by
       Gauss-Hermite quadrature), giving a per-frequency tail probability q of the largest R;
    5. the global p-value 1 - (1 - q)^M with M = 2 (band / 2W) effective independent tests: the factor 2
       counts the grid maximum over a continuum of frequencies; it was calibrated on surrogates (white
       noise, AR(1) with rho = 0.5..0.98, AR(1) plus white noise; n = 200..4000, 600 surrogates each):
       false-alarm rates 0.2-2.3 % at alpha = 1 % and 3-10 % at 5 %; a continuum with two corners
       (AR(2), roots 0.97 and 0.6) reaches 1.5-3 % at alpha = 1 % for n >= 500 (8 % at n = 200).
       ``tests/unit/analysis/test_analysis.py`` re-checks the rate on white and red surrogates.

    The peak is significant when p < ``alpha``; its frequency is then refined on the first taper's
    periodogram (zero-padded 8 times) within +-W of the grid maximum, by a parabola through log power.
    Honest failures (``significant`` False, ``frequency`` NaN, a ``reason``): non-finite data, fewer
    than 32 samples or an empty band ("too_short"), a flat stretch ("flat"), no significant peak.
    ``f`` is in cycles per unit of dt.
    """
    from scipy.stats import chi2

    x = np.asarray(x, dtype=np.float64)
    nan = math.nan

    def fail(reason, fp=nan, ratio=nan, p=nan, W=nan, M=nan):
        return SpectralPeak(nan, fp, ratio, p, False, reason, W, M)

    if x.ndim != 1 or not np.all(np.isfinite(x)):
        return fail("not_finite")
    if x.size < PEAK_MIN_SAMPLES:
        return fail("too_short")
    from scipy.signal import detrend
    y = detrend(x, type="linear")
    scale = float(np.max(np.abs(x)))
    if scale == 0.0 or not float(np.std(y)) > 1e-9 * scale:
        return fail("flat")
    f, S, nu, W = multitaper_spectrum(x, dt, nw)
    lo = max(2 * W, f_min or 0.0)
    hi = min(f[-1] - W, f_max if f_max is not None else math.inf)
    band = np.nonzero((f >= lo) & (f <= hi))[0]
    if band.size < 2 or hi - lo < 2 * W:
        return fail("too_short", W=W)
    B = _red_background(f, S, nu, dt, float(np.var(y)), float(np.dot(y[1:], y[:-1]) / np.dot(y, y)))
    w = S / B
    cells = W / f[1]                                           # grid points per W
    h = int(round(PEAK_FLOOR_HALF_WIDTH_W * cells))
    core = int(math.ceil(PEAK_FLOOR_CORE_W * cells))
    foot = np.ones(2 * h + 1, dtype=bool)
    foot[h - core:h + core + 1] = False
    from scipy.ndimage import median_filter

    m_nu = float(chi2.median(nu))
    floor = median_filter(w, footprint=foot, mode="mirror") / (m_nu / nu)
    R = w / floor
    k = int(band[np.argmax(R[band])])
    n_ind = foot.sum() / (2 * cells)                           # independent cells in the floor's window
    sd = 1.0 / (2.0 * math.sqrt(n_ind) * float(chi2.pdf(m_nu, nu)) * m_nu)   # relative sd of the median
    q = float(np.sum(_GH_W * chi2.sf(nu * R[k] * np.exp(_GH_X * sd - 0.5 * sd * sd), nu)))
    M = float(PEAK_TESTS_PER_BAND * (hi - lo) / (2 * W))
    p = float(-math.expm1(M * math.log1p(-q))) if q < 1.0 else 1.0
    if not p < alpha:
        return SpectralPeak(nan, float(f[k]), float(R[k]), p, False, "no_significant_peak", W, M)
    return SpectralPeak(_refine_frequency(y, dt, f[k], W), float(f[k]), float(R[k]), p, True, "measured", W, M)


def _refine_frequency(y, dt, f0, W):
    """The maximum of the first Slepian taper's periodogram (zero-padded 8 times) within +-W of f0."""
    from scipy.signal.windows import dpss

    n = y.size
    nfft = 1 << int(math.ceil(math.log2(8 * n)))
    P = np.abs(np.fft.rfft(dpss(n, PEAK_NW) * y, n=nfft)) ** 2
    f = np.fft.rfftfreq(nfft, dt)
    idx = np.nonzero(np.abs(f - f0) <= W)[0]
    if idx.size == 0:
        return float(f0)
    k = int(idx[np.argmax(P[idx])])
    fk = f[k]
    if 0 < k < f.size - 1 and P[k - 1] > 0 and P[k + 1] > 0:
        lm, l0, lp = np.log(P[k - 1]), np.log(P[k]), np.log(P[k + 1])
        den = lm - 2.0 * l0 + lp
        if den < 0.0:
            fk = f[k] + 0.5 * (lm - lp) / den * (f[1] - f[0])
    return float(fk)


def oscillation_period(a2, dt: float, regime: int | None = None, *, alpha: float = PEAK_ALPHA) -> float:
    """Period of the oscillation of A_2(t) over a stretch: 1/f, or 2/f in TU (A_2 peaks twice per
    revolution, so one period is one revolution), f the significant peak of :func:`spectral_peak`;
    NaN where no peak is significant. (The run's periods come from :func:`stretch_period`, which in
    TU uses the winding of theta instead.)"""
    pk = spectral_peak(a2, dt, alpha=alpha)
    if not pk.significant:
        return math.nan
    return (2.0 if regime == TU else 1.0) / pk.frequency


# ------------------------------------------------------------ winding of theta
def unwrap_inclination(theta) -> np.ndarray:
    """theta(t) made continuous: the major axis is the same after a turn by pi, so jumps of theta by about
    +-pi between samples are removed (numpy.unwrap with period pi). Needs samples closer than a quarter
    turn of the axis (|change| < pi/2 between samples)."""
    return np.unwrap(np.asarray(theta, dtype=np.float64), period=np.pi)


class WindingPeriod(NamedTuple):
    """Rotation of the major axis over a stretch (:func:`winding_period`)."""

    period: float       # one revolution (2 pi of the axis; the experiments' TU period); NaN if < 1 revolution
    spread: float       # standard deviation of the individual revolutions (NaN if fewer than 2)
    turns: float        # net turns of the axis by pi over the stretch (the number of wraps of theta)
    direction: int      # sign of the rotation (-1: theta decreasing, the tumbling of this code's convention)
    revolutions: int    # complete revolutions (turns // 2)
    reason: str         # "measured", "too_few_revolutions", "not_finite"


def pi_passage_times(psi, dt: float) -> np.ndarray:
    """First times at which psi (sampled every dt from 0) reaches pi, 2 pi, ... (linear between samples)."""
    psi = np.asarray(psi, dtype=np.float64)
    levels = math.pi * np.arange(1, int(float(np.max(psi)) // math.pi) + 1)
    out = []
    start = 0
    for L in levels:
        idx = np.nonzero(psi[start:] >= L)[0]
        if idx.size == 0:
            break
        i = start + int(idx[0])
        t = i * dt
        if i > 0 and psi[i] > psi[i - 1]:
            t -= dt * (psi[i] - L) / (psi[i] - psi[i - 1])
        out.append(t)
        start = i
    return np.asarray(out)


def winding_period(theta, dt: float) -> WindingPeriod:
    """Time per revolution of the major axis from the winding of theta(t), either sense of rotation.

    The unwrapped angle phi (:func:`unwrap_inclination`) turns by ``turns`` = |phi_end - phi_0|/pi over
    the stretch of duration D = (n - 1) dt (a turn by pi is one wrap of the measured theta). One
    revolution is two turns (2 pi of the axis), as the experiments count it (their halved A_2 frequency),
    so the period is 2 D/turns: the mean time per revolution over the stretch, pauses included
    (:func:`intermittency` says how much of the time is spent tumbling). It needs turns >= 2 (one
    revolution), else NaN ("too_few_revolutions"). The spread is the standard deviation (ddof 1) of the
    individual revolutions: with psi = sign (phi - phi_0) (sign the sense of the net rotation), t_k the
    first time psi reaches k pi (linear interpolation between samples), the durations t_{k+2} - t_k of
    consecutive non-overlapping revolutions (NaN if fewer than 2).
    """
    th = np.asarray(theta, dtype=np.float64)
    if th.ndim != 1 or th.size < 2 or not np.all(np.isfinite(th)):
        return WindingPeriod(math.nan, math.nan, math.nan, 0, 0, "not_finite")
    phi = unwrap_inclination(th)
    net = float(phi[-1] - phi[0])
    direction = 1 if net > 0 else (-1 if net < 0 else 0)
    turns = abs(net) / math.pi
    psi = (direction or 1) * (phi - phi[0])
    if turns < 2.0:
        return WindingPeriod(math.nan, math.nan, turns, direction, int(turns // 2), "too_few_revolutions")
    c = pi_passage_times(psi, dt)
    full = c[2::2] - c[:-2:2]
    spread = float(np.std(full, ddof=1)) if full.size >= 2 else math.nan
    period = 2.0 * (th.size - 1) * dt / turns
    return WindingPeriod(float(period), spread, turns, direction, int(turns // 2), "measured")


# ------------------------------------------------------------ the period of a stretch
#: why a period is what it is: CF flag codes of the run's period_reason and period_method
PERIOD_REASONS = {0: "measured", 1: "steady", 2: "no_significant_peak", 3: "too_few_revolutions",
                  4: "too_short", 5: "not_finite", 6: "irregular_winding"}
PERIOD_METHODS = {0: "none", 1: "theta_winding", 2: "spectrum_theta", 3: "spectrum_A2"}
_REASON_CODE = {v: k for k, v in PERIOD_REASONS.items()}


class StretchPeriod(NamedTuple):
    """The period of a stretch and how it was obtained (:func:`stretch_period`)."""

    period: float           # s (unit of dt); NaN with a reason
    spread: float           # spread of the individual revolutions (TU), else NaN
    method: int             # PERIOD_METHODS code
    reason: int             # PERIOD_REASONS code
    winding: WindingPeriod
    spectral: float         # period from the significant spectral peak (halved frequency in TU), NaN if none
    spectral_method: int    # which signal gave it (2 theta, 3 A_2; 0 none)
    p_value: float          # of the spectral peak used (or the best one tested)


def stretch_period(theta, a2, dt: float, regime: int, *, alpha: float = PEAK_ALPHA,
                   steady_negative: bool = False) -> StretchPeriod:
    """The period as the experiments define it, with how it was obtained.

    * TU: one revolution of the major axis, from the winding of theta (:func:`winding_period`; the
      experiments' halved A_2 frequency is the same quantity), with the spread of the revolutions; NaN
      ("too_few_revolutions") below one full revolution, and NaN ("irregular_winding") where neither theta
      nor A_2 has a significant spectral peak: the same test as a TR period, so that an axis that winds by
      rotational diffusion (a flickering vesicle at rest, oriented at random) is not given a period;
    * TR: the period of the oscillation, 1/f of the significant spectral peak (:func:`spectral_peak`) of
      theta or of A_2, whichever is more significant (theta's when A_2's peak is its second harmonic,
      i.e. theta has a significant peak within 2 W of half A_2's frequency); NaN
      ("no_significant_peak") where neither has one;
    * TT, and a steady negative inclination: no motion, NaN ("steady").

    Whatever the regime, ``winding`` and ``spectral`` (significant peak, halved frequency in TU) are
    returned too, so that the two estimates can be compared.
    """
    th = np.asarray(theta, dtype=np.float64)
    a = np.asarray(a2, dtype=np.float64)
    wind = winding_period(th, dt)
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(a))) or regime == UNDETERMINED:
        return StretchPeriod(math.nan, math.nan, 0, _REASON_CODE["not_finite"], wind, math.nan, 0, math.nan)
    pt, pa = spectral_peak(th, dt, alpha=alpha), spectral_peak(a, dt, alpha=alpha)
    factor = 2.0 if regime == TU else 1.0
    chosen, sm = None, 0
    if pt.significant and pa.significant:
        if pa.p_value < pt.p_value and abs(pt.frequency - 0.5 * pa.frequency) > 2 * pa.half_bandwidth:
            chosen, sm = pa, 3
        else:
            chosen, sm = pt, 2
    elif pt.significant:
        chosen, sm = pt, 2
    elif pa.significant:
        chosen, sm = pa, 3
    spectral = factor / chosen.frequency if chosen is not None else math.nan
    p_used = chosen.p_value if chosen is not None else float(np.nanmin([pt.p_value, pa.p_value, 1.0]))
    short = pt.reason == "too_short" and pa.reason == "too_short"
    if regime == TU:
        if wind.reason == "measured" and chosen is None:       # winds, but no regular rotation: no period
            return StretchPeriod(math.nan, math.nan, 0, _REASON_CODE["irregular_winding"], wind, spectral, sm,
                                 p_used)
        if wind.reason == "measured":
            return StretchPeriod(wind.period, wind.spread, 1, 0, wind, spectral, sm, p_used)
        return StretchPeriod(math.nan, math.nan, 0, _REASON_CODE["too_few_revolutions"], wind, spectral, sm, p_used)
    if regime == TT or steady_negative:
        return StretchPeriod(math.nan, math.nan, 0, _REASON_CODE["steady"], wind, spectral, sm, p_used)
    if chosen is None:
        reason = _REASON_CODE["too_short"] if short else _REASON_CODE["no_significant_peak"]
        return StretchPeriod(math.nan, math.nan, 0, reason, wind, spectral, sm, p_used)
    return StretchPeriod(spectral, math.nan, sm, 0, wind, spectral, sm, p_used)
