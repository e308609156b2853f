"""Flicker spectroscopy against the law itself: contours made from random modes of known kappa and sigma_bar.

The oracle: real orthonormal modes u_lm (Condon-Shortley, docs/physics.md section 3), each an independent
Gaussian of variance kT / (kappa (l-1)(l+2)(l(l+1) + sigma_bar)), and the equatorial contour computed from them
by brute force (scipy's complex harmonics at theta = pi/2, made real as in docs/physics.md), never through the
module's projection weights K_lq^2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special

from harmonicvesicle.measured.flicker import (Camera, equatorial_weights, exposure_factor, fit_flicker,
                                              fluctuation_spectrum, integrated_autocorrelation, mode_variance,
                                              model_spectrum)

N_PHI = 256


def real_harmonics_on_equator(l_max: int, n_phi: int = N_PHI):
    """(l of each mode, Y_lm(pi/2, phi_j) (n_phi, n_modes)) for every l = 2..l_max, m = -l..l, by scipy."""
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    ls, cols = [], []
    for l in range(2, l_max + 1):
        for m in range(-l, l + 1):
            y = special.sph_harm_y(l, abs(m), np.pi / 2, phi)
            cols.append(y.real if m == 0 else math.sqrt(2) * (y.real if m > 0 else y.imag))
            ls.append(l)
    return np.array(ls), np.stack(cols, axis=1)


def law_contours(kappa, sigma_bar, l_max, frames, seed, r0=10.0):
    """Radius rows (frames, N_PHI) [um] of vesicles drawn from the law (independent frames)."""
    ls, B = real_harmonics_on_equator(l_max)
    sd = np.sqrt(mode_variance(ls, kappa, sigma_bar))
    u = np.random.default_rng(seed).standard_normal((frames, ls.size)) * sd
    return r0 * (1.0 + u @ B.T)


def test_projection_weights_equal_the_brute_force_projection_of_every_mode():
    """<|c_q|^2> = sum_l K_lq^2 <|u_l|^2>: the module's weights against the FFT of each real harmonic on the
    equator (scipy), summed with the law's variances, q = 2..24, l_max = 60. Both are exact sums of the same
    terms, so they agree to rounding (1e-12 relative)."""
    l_max = 60
    ls, B = real_harmonics_on_equator(l_max)
    F = np.fft.rfft(B, axis=0) / N_PHI                     # two-sided coefficient of each mode's contour
    var = mode_variance(ls, 25.0, 30.0)
    brute = (np.abs(F) ** 2) @ var
    for q in range(2, 25):
        l, w = equatorial_weights(q, l_max)
        assert np.all((l + q) % 2 == 0) and l[0] == q
        ours = float(np.sum(w * mode_variance(l, 25.0, 30.0)))
        assert ours == pytest.approx(brute[q], rel=1e-12), q
        assert float(model_spectrum([q], 25.0, 30.0, l_max)[0]) == pytest.approx(brute[q], rel=1e-12)


@pytest.mark.parametrize("sigma_bar", [0.0, 30.0, 300.0])
def test_the_fit_recovers_kappa_and_sigma_bar_of_contours_drawn_from_the_law(sigma_bar):
    """3000 independent law contours (kappa = 20 kT, l_max = 40) fitted on q = 2..20 with l_max = 40: kappa and
    sigma_bar within 3.5 of their stated standard errors (|z| > 3.5 by chance: 5e-4 per value, 6 values), and
    the reduced chi-square within 4 of its standard deviation sqrt(2/dof) of 1 (the errors are the actual scatter).
    The errors stated are themselves checked: the relative error of each <|c_q|^2> is about sqrt(1/3000)."""
    kappa, l_max = 20.0, 40
    r = law_contours(kappa, sigma_bar, l_max, frames=3000, seed=int(sigma_bar) + 1)
    spec = fluctuation_spectrum(r, frame_interval_s=1.0, q_hi=24)
    rel = spec.variance_error[2:21] / spec.variance[2:21]
    assert np.all(np.abs(rel * math.sqrt(3000) - 1.0) < 0.25)
    fit = fit_flicker(spec, q_min=2, q_max=20, l_max=l_max)
    z_k = (fit.kappa_kT - kappa) / fit.kappa_error
    z_s = (fit.sigma_bar - sigma_bar) / fit.sigma_bar_error
    print(f"sigma_bar {sigma_bar}: kappa {fit.kappa_kT:.3f} +- {fit.kappa_error:.3f} (z {z_k:+.2f}), sigma_bar "
          f"{fit.sigma_bar:.2f} +- {fit.sigma_bar_error:.2f} (z {z_s:+.2f}), chi2/dof {fit.reduced_chi_square:.2f}")
    assert abs(z_k) < 3.5 and abs(z_s) < 3.5
    assert abs(fit.reduced_chi_square - 1.0) < 4 * math.sqrt(2.0 / fit.dof)


def test_the_autocorrelation_time_of_an_ar1_series_is_measured():
    """An AR(1) series x_t = a x_{t-1} + noise has tau_int = (1 + a)/(1 - a) (= 9 at a = 0.8); over 200 000
    samples Sokal's estimate has a relative standard error of sqrt(2 (2W + 1)/n) ~ 2.5 % (W ~ 45): within 10 %."""
    rng = np.random.default_rng(7)
    a, n = 0.8, 200_000
    e = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = e[0] / math.sqrt(1 - a * a)
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    assert integrated_autocorrelation(x) == pytest.approx(9.0, rel=0.1)
    x[::7] = np.nan                                           # gaps: pairs with a missing frame are left out
    assert integrated_autocorrelation(x) == pytest.approx(9.0, rel=0.1)


def test_the_exposure_factor_is_the_variance_of_an_averaged_exponentially_correlated_variable():
    """The factor against the double integral (1/tau_e^2) int int exp(-|t - t'|/tau) dt dt' by quadrature, at
    tau_e/tau from 1e-6 to 100 (1e-9 relative), and its limits 1 and 2 tau/tau_e."""
    from scipy import integrate

    for x in (1e-6, 1e-3, 0.1, 1.0, 3.0, 30.0, 100.0):
        quad = integrate.quad(lambda s: 2 * (1 - s) * math.exp(-s * x), 0, 1, epsabs=0, epsrel=1e-13, limit=200)[0]
        assert float(exposure_factor(x, 1.0)) == pytest.approx(quad, rel=1e-9)
    assert float(exposure_factor(1e4, 1.0)) == pytest.approx(2e-4, rel=1e-3)
    assert float(exposure_factor(0.0, 1.0)) == 1.0
    assert Camera(exposure_s=0.01, viscosity_mPa_s=1.0).viscosity_contrast == 1.0
