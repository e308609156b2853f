"""LEGACY: the old period rule, Burg's highest autoregressive peak, kept for comparison only.

With no test against the noise floor, the red thermal noise of A_2 can take the highest peak
(studies/analysis_scan.py: up to 58 times the winding period in TU at S = 3, for 3 of 16
realisations); the run's periods come from :func:`harmonicvesicle.analysis.stretch_period`.
This module is imported only where the comparison is made (studies/analysis_scan.py, the tests), never
by the package: it needs statsmodels (``pip install 'harmonicvesicle[legacy]'``), which is not a core
dependency; without it :func:`burg_spectrum` raises an ImportError that says so.
Stage: analysis. Imports errors, numpy, scipy and statsmodels (lazily).
"""

from __future__ import annotations

import math

import numpy as np

from harmonicvesicle.errors import ParameterError

__all__ = ["burg_spectrum", "dominant_frequency"]

STATSMODELS_MISSING = ("the legacy Burg period rule (harmonicvesicle.analysis.legacy_burg) needs statsmodels: "
                       "pip install 'harmonicvesicle[legacy]'")


def _burg():
    """statsmodels' burg, or an ImportError that names the extra to install."""
    try:
        from statsmodels.regression.linear_model import burg
    except ImportError as e:
        raise ImportError(STATSMODELS_MISSING) from e
    return burg


def burg_spectrum(x, dt: float, order: int | None = None, n_freq: int = 16384, max_samples: int = 1024):
    """Burg autoregressive spectrum of a stretch x(t) sampled at interval dt.

    x is linearly detrended; if longer than ``max_samples`` it is low-pass filtered and decimated
    (scipy.signal.decimate, zero-phase FIR) by D = ceil(n/max_samples). AR order: ``order`` or
    n_fit // 3 (high orders are needed on oversampled noisy data: low orders fit the white noise and
    peak at f = 0). statsmodels' burg returns rho with x_t = sum_i rho_i x_{t-i} + e_t, so the AR
    polynomial is a = [1, -rho_1, ..., -rho_p] and the spectrum sigma2 dt' / |a(e^{i 2 pi f dt'})|^2
    (dt' = D dt) on n_freq frequencies in [0, 1/(2 dt')) (scipy.signal.freqz).

    Returns (f, psd, order, D); f in cycles per unit of dt.
    """
    from scipy.signal import decimate, detrend, freqz
    burg = _burg()
    y = detrend(np.asarray(x, dtype=np.float64), type="linear")
    D = 1
    if y.size > max_samples:
        D = -(-y.size // max_samples)
        y = decimate(y, D, ftype="fir", zero_phase=True)
    p = max(2, y.size // 3) if order is None else int(order)
    if not 1 <= p < y.size:
        raise ParameterError("order", p, f"1 <= order < {y.size} (points fitted)")
    rho, sigma2 = burg(y, order=p, demean=True)
    f, h = freqz([1.0], np.r_[1.0, -np.asarray(rho)], worN=n_freq, fs=1.0 / (D * dt))
    return f, float(sigma2) * D * dt * np.abs(h) ** 2, p, D


def dominant_frequency(x, dt: float, order: int | None = None, flat_rtol: float = 1e-9) -> float:
    """Frequency (cycles per unit time) of the highest peak (f > 0) of the Burg spectrum of x, or NaN.

    Honest failure (NaN): non-finite data, fewer than 8 points, a flat stretch (std after detrending
    <= flat_rtol max|x|), a spectrum that peaks at f = 0, or a peak below one cycle per stretch
    (1/(n dt)). The peak is refined by a parabola through log psd at the three nearest frequencies.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 8 or not np.all(np.isfinite(x)):
        return math.nan
    from scipy.signal import detrend
    scale = float(np.max(np.abs(x)))
    if scale == 0.0 or not float(np.std(detrend(x, type="linear"))) > flat_rtol * scale:
        return math.nan
    f, psd, _, _ = burg_spectrum(x, dt, order)
    if not np.all(np.isfinite(psd)):
        return math.nan
    k = int(np.argmax(psd))
    if k == 0:
        return math.nan
    fk = f[k]
    if 0 < k < f.size - 1:
        lm, l0, lp = np.log(psd[k - 1]), np.log(psd[k]), np.log(psd[k + 1])
        den = lm - 2.0 * l0 + lp
        if den < 0.0:
            fk = f[k] + 0.5 * (lm - lp) / den * (f[1] - f[0])
    if fk < 1.0 / (x.size * dt):
        return math.nan
    return float(fk)
