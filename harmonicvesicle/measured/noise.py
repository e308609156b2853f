"""Measured vesicles: the contour-noise floor (its prediction from the pixel noise, its estimate from a spectrum).

Stage: measured. Owns :func:`predicted_noise_floor`, :func:`contour_length_factor` and
:func:`estimate_noise_floor`. Imports numpy and scipy only.

The contour-noise floor. White pixel noise of standard deviation sigma (in units of the local
background), smoothed by the Gaussian of width s (px), moves the contour along its normal by
delta = dn/g (g the slope of the smoothed field across the edge, per px); along the contour delta has
the correlation sigma^2/(4 pi s^2 g^2) exp(-ds^2/(4 s^2)). The two-sided coefficient r_q of a contour
of radius R (px) therefore gets the variance

    V_q = p^2 sigma^2 I / (8 pi^(5/2) s g^2) exp(-(q s/R)^2)     [um^2, p the pixel size]

with I the integral of ds/rho^2 along the contour (2 pi/R for a circle of radius R), independent of the shape's own r_q, so ``<A_q^2>`` measured = ``<A_q^2>`` true + V_q. The analysis
records the prediction from the measured pixel noise and edge slope (``contour_noise_floor_predicted``)
and an estimate from the spectrum alone (:func:`estimate_noise_floor`: a q^-beta tail, beta >= 3, plus
the floor's shape fitted to ``<A_q^2>`` at q >= max(6, q_obs/2), ``contour_noise_floor``).
"""

from __future__ import annotations

import math

import numpy as np

NOISE_FLOOR_Q_MIN = 6                          # the floor is fitted to <A_q^2> at q >= this


def contour_length_factor(radius, pixel_size_um: float) -> float:
    """I = (closed integral of ds / rho^2) [1/px] of contours sampled as radius rho(phi_j) [um] about their
    centroid (rows: frames; the mean over the finite rows): 2 pi/R for a circle of radius R px, larger for a
    deformed one (the noise of a longer contour, seen from the centroid)."""
    rho = np.atleast_2d(np.asarray(radius, dtype=float)) / pixel_size_um
    rho = rho[np.all(np.isfinite(rho), axis=1)]
    if rho.shape[0] == 0:
        return math.nan
    m = rho.shape[1]
    k = np.fft.rfftfreq(m, 1.0 / m)
    d = np.fft.irfft(1j * k * np.fft.rfft(rho, axis=1), m, axis=1)
    return float(np.mean(np.sum(np.sqrt(rho ** 2 + d ** 2) / rho ** 2, axis=1) * (2 * np.pi / m)))


def predicted_noise_floor(q, *, pixel_noise, edge_slope, smoothing_px, radius_px, pixel_size_um,
                          length_factor=None):
    """V_q [um^2] (module docstring): the variance of the two-sided r_q that white pixel noise of standard
    deviation ``pixel_noise`` (flat-field units) gives a contour cut at an edge of slope ``edge_slope`` (per
    px) after Gaussian smoothing of ``smoothing_px``, for a contour of mean radius ``radius_px``:

        V_q = p^2 sigma^2 I / (8 pi^(5/2) s g^2) exp(-(q s/R)^2),   I = closed integral of ds/rho^2

    (:func:`contour_length_factor`; I = 2 pi/R for a circle, the default). The noise moves the contour by
    dn/g along its normal, correlated as exp(-ds^2/(4 s^2)) along it; r_q = (1/2 pi) closed integral of
    dr e^{-i q phi} dphi with dr dphi = dn ds/rho."""
    q = np.asarray(q, dtype=float)
    s, R = float(smoothing_px), float(radius_px)
    I = 2 * math.pi / R if length_factor is None else float(length_factor)
    return (pixel_size_um ** 2 * pixel_noise ** 2 * I / (8 * math.pi ** 2.5 * s * edge_slope ** 2)
            * np.exp(-(q * s / R) ** 2))


TAIL_EXPONENTS = np.arange(3.0, 10.01, 0.5)      # the tail a q^-beta: beta = 3 (thermal, projected) or steeper


def estimate_noise_floor(q, mean_square, *, shape=None, q_min: int | None = None):
    """The contour-noise floor from a measured spectrum alone: ``<A_q^2>`` = a q^-beta + b w(q) fitted at
    q >= q_min (default: the upper half of the measured q, at least NOISE_FLOOR_Q_MIN), w the floor's shape
    (exp(-(q s/R)^2), flat if None). a, b >= 0 by non-negative least squares on relative residuals, beta
    the best of 3 .. 10: the thermal tail of the section spectrum falls as q^-3 at large q
    (observe.projected_section_spectrum), faster where the optics or a truncated model cut it; a noise
    floor does not fall. Returns (b [um^2, the floor at q = 0 of its shape], its standard error, a, beta)."""
    from scipy.optimize import nnls

    q = np.asarray(q, dtype=float)
    y = np.asarray(mean_square, dtype=float)
    w = np.ones_like(q) if shape is None else np.asarray(shape, dtype=float)
    if q_min is None:
        q_min = max(NOISE_FLOOR_Q_MIN, int(np.nanmax(q)) // 2)
    sel = (q >= q_min) & np.isfinite(y) & (y > 0)
    if sel.sum() < 4:
        return math.nan, math.nan, math.nan, math.nan
    best = None
    for beta in TAIL_EXPONENTS:
        Amat = np.stack([(q[sel] / q_min) ** -beta, w[sel]], axis=1) / y[sel, None]
        coef, rn = nnls(Amat, np.ones(sel.sum()))
        if best is None or rn < best[0] - 1e-12:
            best = (rn, beta, coef, Amat)
    rn, beta, coef, Amat = best
    a, b = float(coef[0]) * q_min ** beta, float(coef[1])
    dof = max(1, sel.sum() - 3)
    s2 = rn ** 2 / dof
    try:
        cols = Amat if coef[0] > 0 else Amat[:, 1:]
        cov = s2 * np.linalg.inv(cols.T @ cols)
        err = float(math.sqrt(max(cov[-1, -1], 0.0)))
    except np.linalg.LinAlgError:
        err = math.nan
    return b, err, a, float(beta)

