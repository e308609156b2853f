"""Observers (docs/physics.md section 4): equatorial section, contour observables, regime rule, spectra, period.

Each test names the statement it checks; tolerances come from the error estimate written beside them.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import sph_harm_y

from harmonicvesicle import analysis as an
from harmonicvesicle.analysis import legacy_burg as lb
from harmonicvesicle.observe import section as ob
from harmonicvesicle.reduced import regimes as rg

R0 = 1.0


def _all_modes(q_max):
    return np.array([(l, m) for l in range(2, q_max + 1) for m in range(-l, l + 1)], dtype=np.int64)


def _real_y(l, m, theta, phi):
    y = sph_harm_y(l, abs(m), theta, phi)
    return math.sqrt(2) * y.real if m > 0 else (math.sqrt(2) * y.imag if m < 0 else y.real)


def _ellipse(a, b, tilt, phi):
    """Polar radius about the centre of an ellipse with semi-axes a (at angle tilt) and b."""
    return a * b / np.sqrt((b * np.cos(phi - tilt)) ** 2 + (a * np.sin(phi - tilt)) ** 2)


def _sphere_quadrature(n_theta, n_phi):
    x, w = np.polynomial.legendre.leggauss(n_theta)
    th = np.arccos(x)
    ph = ob.uniform_phi(n_phi)
    T, P = np.meshgrid(th, ph, indexing="ij")
    W = np.repeat(w, n_phi) * 2 * np.pi / n_phi
    return T.ravel(), P.ravel(), W


# ------------------------------------------------------------ 3D -> section
def test_equatorial_section_matches_scipy_sph_harm_y():
    """The section z = 0 of a shape built from the real CS harmonics is r(pi/2, phi) evaluated directly
    with scipy's sph_harm_y (every mode up to l = 7, odd and out-of-plane ones included). Both sides
    are sums of O(1) terms in double precision: 1e-13."""
    modes = _all_modes(7)
    rng = np.random.default_rng(3)
    u = 0.05 * rng.standard_normal((4, modes.shape[0]))
    phi = np.linspace(0, 2 * np.pi, 37)
    u00 = ob.volume_u00(modes, u)
    direct = np.array([[1 + u00[s] + sum(u[s, i] * _real_y(l, m, np.pi / 2, p) for i, (l, m) in enumerate(modes))
                        for p in phi] for s in range(4)])
    r0 = 7.5e-6
    assert np.allclose(ob.equatorial_radius(modes, u, phi, r0), r0 * direct, rtol=0, atol=1e-13 * r0)
    # the harmonics themselves, including the zeros of the l + m odd ones
    Y = ob.equatorial_harmonics(modes, phi)
    ref = np.array([[_real_y(l, m, np.pi / 2, p) for (l, m) in modes] for p in phi])
    assert np.abs(Y - ref).max() < 1e-13


def test_u00_gives_exact_volume():
    """u_00 solves (1/3) int (1 + u_00 + psi)^3 dOmega = 4 pi/3 exactly: an independent, finer
    Gauss x trapezoid quadrature (exact for the cubic polynomial) returns 4 pi/3 to rounding, even
    for 10 % deformations."""
    modes = _all_modes(6)
    rng = np.random.default_rng(5)
    u = 0.1 * rng.standard_normal((3, modes.shape[0]))
    u00 = ob.volume_u00(modes, u)
    T, P, W = _sphere_quadrature(20, 40)
    Y = np.array([_real_y(l, m, T, P) for (l, m) in modes]).T
    vol = ((1 + u00[:, None] + u @ Y.T) ** 3 @ W) / 3
    assert np.allclose(vol, 4 * np.pi / 3, rtol=0, atol=1e-13)


def test_u00_against_quadratic_expansion():
    """u_00 = -sum a^2/(4 pi) + O(a^3); the cubic-order remainder is -S3/(12 pi) (S3 = int psi^3), and the
    next one is O(a^5) (derived: delta_2 = delta_1 S3/(12 pi) with delta_1 = -S2/(4pi) - S3/(12pi)).
    Checked at eps = 1e-2, 3e-3 with tolerance 2 eps^5 S2 |S3|/(48 pi^2) + rounding 1e-16."""
    modes = _all_modes(5)
    rng = np.random.default_rng(11)
    a_hat = rng.standard_normal(modes.shape[0])
    T, P, W = _sphere_quadrature(16, 31)
    Y = np.array([_real_y(l, m, T, P) for (l, m) in modes]).T
    s2 = float(a_hat @ a_hat)
    s3 = float((Y @ a_hat) ** 3 @ W)
    for eps in (1e-2, 3e-3):
        u00 = float(ob.volume_u00(modes, eps * a_hat))
        quad = -eps ** 2 * s2 / (4 * np.pi)
        assert abs(u00 - quad) <= abs(s3) / (12 * np.pi) * eps ** 3 * (1 + eps)          # O(a^3)
        tol = 2 * eps ** 5 * s2 * abs(s3) / (48 * np.pi ** 2) + 1e-16
        assert abs(u00 - quad + eps ** 3 * s3 / (12 * np.pi)) <= tol


def test_section_map_is_the_exact_linear_map():
    """r_q (two-sided, about the 3D origin) of the sampled section equals r0 sum_i M_qi a_i for q >= 1 and
    r0 (1 + u_00 + sum_i M_0i a_i) at q = 0: the section is a trigonometric polynomial of degree l_max, so
    the FFT on 32 > 2 l_max points is exact to rounding (1e-14)."""
    modes = _all_modes(6)
    rng = np.random.default_rng(2)
    u = 0.05 * rng.standard_normal((5, modes.shape[0]))
    r0 = 2.0
    r = ob.equatorial_radius(modes, u, ob.uniform_phi(32), r0)
    rq = np.fft.rfft(r, axis=-1)[:, :9] / 32
    M = ob.section_map(modes, 8)
    pred = r0 * u @ M.T
    pred[:, 0] += r0 * (1 + ob.volume_u00(modes, u))
    assert np.abs(rq - pred).max() < 1e-14 * r0


def test_in_plane_l2_modes_orientation():
    """Orientation convention: a_{2,2} > 0 (Y_22 ~ cos 2phi) is elongated along x, theta = 0; a_{2,-2} > 0
    (sin 2phi) along the extensional axis of simple shear, theta = +pi/4 (exact by symmetry)."""
    modes = _all_modes(2)
    u = np.zeros((2, 5))
    u[0, 4] = 0.1   # (2, 2)
    u[1, 0] = 0.1   # (2, -2)
    o = ob.section_observables(modes, u, R0, 4)
    assert o.theta == pytest.approx([0.0, np.pi / 4], abs=1e-13)


# ------------------------------------------------------- contour observables
@pytest.mark.parametrize("tilt", [-1.5, -0.7, 0.0, 0.3, math.pi / 4, 1.2, 1.55])
def test_ellipse_gives_its_tilt(tilt):
    """The inertia ellipse of an ellipse is itself: theta = tilt in [-pi/2, pi/2]. The trapezoidal moments
    of this analytic contour converge geometrically (ratio (a-b)/(a+b) = 0.24 per harmonic): at N = 256
    only rounding is left (1e-12)."""
    phi = ob.uniform_phi(256)
    o = ob.contour_observables(_ellipse(1.3, 0.8, tilt, phi), 8)
    assert o.theta == pytest.approx(tilt, abs=1e-12)
    assert np.abs(o.centroid).max() < 1e-14
    assert o.area == pytest.approx(np.pi * 1.3 * 0.8, rel=1e-13)


@pytest.mark.parametrize("delta", [0.01, 0.03])
def test_small_eccentricity_ellipse_is_pure_A2(delta):
    """An ellipse a = R(1+d), b = R(1-d) has (two-sided convention, derived from the binomial series of
    r = R (1-d^2)/sqrt(1+d^2) (1 - beta cos 2phi)^(-1/2), beta = 2d/(1+d^2))
        A_2 = R (d/2 - 5 d^3/16) + O(d^5)        = (a-b)/4 to first order
        A_4 = R (3 d^2/8 - 7 d^4/32) + O(d^6),   A_6 = 5 R d^3/16 + O(d^5)
        A_0 = R (1 - 3 d^2/4 - 7 d^4/64) + O(d^6), odd A_q = 0 (symmetry).
    The next-order coefficients are sums of binomial-series terms, below 1 in size: tolerance R d^(next)."""
    phi = ob.uniform_phi(128)
    R, d = 3.0, delta
    A = ob.contour_observables(_ellipse(R * (1 + d), R * (1 - d), 0.4, phi), 8).amplitudes
    assert abs(A[2] - R * (d / 2 - 5 * d ** 3 / 16)) < R * d ** 5
    assert abs(A[4] - R * (3 * d ** 2 / 8 - 7 * d ** 4 / 32)) < R * d ** 6
    assert abs(A[6] - 5 * R * d ** 3 / 16) < R * d ** 5
    assert abs(A[0] - R * (1 - 3 * d ** 2 / 4 - 7 * d ** 4 / 64)) < R * d ** 6
    assert A[[1, 3, 5, 7]].max() < 1e-14 * R
    assert A[2] == pytest.approx(R * d / 2, rel=d ** 2)   # "pure A_2": the rest is second order


def test_shifted_contour_has_same_Aq_about_centroid():
    """A_q are measured about the area centroid, so a contour translated off the origin (by 0.25 R, -0.15 R)
    gives the same A_q, area and theta, and its centroid moves by the translation. The translated contour
    is re-expressed about the origin by an independent root finder (brentq per sample); its r(phi) is
    analytic, not band-limited, with coefficients decaying geometrically: at N = 256 only rounding is left
    (1e-12 R)."""
    phi = ob.uniform_phi(256)

    def rho(p):
        return R0 * (1 + 0.15 * np.cos(2 * (p - 0.3)) + 0.06 * np.cos(3 * p) + 0.03 * np.sin(5 * p))

    dx, dy = 0.25 * R0, -0.15 * R0

    def shifted(t):
        def f(s):
            return np.angle(np.exp(1j * (np.arctan2(rho(s) * np.sin(s) + dy, rho(s) * np.cos(s) + dx) - t)))
        s = brentq(f, t - 1.2, t + 1.2, xtol=1e-15)
        return np.hypot(rho(s) * np.cos(s) + dx, rho(s) * np.sin(s) + dy)

    o1 = ob.contour_observables(rho(phi), 16)
    o2 = ob.contour_observables(np.array([shifted(t) for t in phi]), 16)
    assert np.abs(o1.amplitudes - o2.amplitudes).max() < 1e-12 * R0
    assert o2.centroid - o1.centroid == pytest.approx([dx, dy], abs=1e-12 * R0)
    assert o2.theta == pytest.approx(o1.theta, abs=1e-12)
    assert o2.area == pytest.approx(o1.area, rel=1e-12)
    # the re-sampled radius about the centroid lies on the contour: both give the same curve
    assert np.abs(o1.radius - o2.radius).max() < 1e-12 * R0


def test_resampling_converges_geometrically_for_non_band_limited_contour():
    """Stated accuracy of the re-sampling about the centroid: an ellipse (1.3 x 0.8) translated by
    (0.3, 0.2) is analytic but not band-limited about the origin; A_q (q <= 15), centroid and theta
    converge geometrically in N to the centred ellipse's values (from N = 1024): error below 1e-4 at
    N = 32, 1e-9 at N = 64, rounding (1e-14) at N = 128."""
    a, b, dx, dy = 1.3, 0.8, 0.3, 0.2
    ref = ob.contour_observables(_ellipse(a, b, 0.0, ob.uniform_phi(1024)), 15).amplitudes

    def shifted(t):
        def f(s):
            x, y = _ellipse(a, b, 0.0, s) * np.cos(s) + dx, _ellipse(a, b, 0.0, s) * np.sin(s) + dy
            return np.angle(np.exp(1j * (np.arctan2(y, x) - t)))
        s = brentq(f, t - 1.5, t + 1.5, xtol=1e-15)
        return np.hypot(_ellipse(a, b, 0.0, s) * np.cos(s) + dx, _ellipse(a, b, 0.0, s) * np.sin(s) + dy)

    for N, tol in ((32, 1e-4), (64, 1e-9), (128, 1e-14)):
        o = ob.contour_observables(np.array([shifted(t) for t in ob.uniform_phi(N)]), 15)
        assert np.abs(o.amplitudes - ref).max() < tol, N
        assert np.abs(o.centroid - [dx, dy]).max() < tol and abs(o.theta) < tol, N


def test_trilobed_contour_gives_A3():
    """R (1 + e cos 3(phi - phi0)) is 3-fold symmetric, so its centroid is its centre, and it is
    band-limited: A_3 = R e/2 exactly (two-sided), all other A_q (q > 0) vanish to rounding."""
    phi = ob.uniform_phi(64)
    R, e = 2.0, 0.12
    A = ob.contour_observables(R * (1 + e * np.cos(3 * (phi - 0.2))), 12).amplitudes
    assert A[3] == pytest.approx(R * e / 2, rel=1e-13)
    assert A[0] == pytest.approx(R, rel=1e-14)
    assert np.delete(A, [0, 3]).max() < 1e-14 * R


def test_contour_observables_keep_leading_axes_and_validate():
    """Vectorised over (realisation, time) axes; q_obs beyond the resolvable band is refused by name."""
    phi = ob.uniform_phi(64)
    r = np.broadcast_to(_ellipse(1.2, 0.9, 0.3, phi), (2, 3, 64))
    o = ob.contour_observables(r, 5)
    assert o.amplitudes.shape == (2, 3, 6) and o.theta.shape == (2, 3) and o.centroid.shape == (2, 3, 2)
    with pytest.raises(ValueError, match="q_obs"):
        ob.contour_observables(r, 32)


def test_tumbling_l2_shape_gives_rotating_theta_and_TU():
    """Chain modes -> section -> theta -> regime: the in-plane l = 2 shape rotated by psi
    (a_{2,2} = e cos 2psi, a_{2,-2} = e sin 2psi, i.e. cos 2(phi - psi)) has theta = psi wrapped into
    [-pi/2, pi/2] (exact by symmetry), a rotation-invariant A_2 and, rotating steadily, the TU code."""
    modes = _all_modes(2)
    psi = np.linspace(0, 3 * np.pi, 301)
    u = np.zeros((psi.size, 5))
    u[:, 4] = 0.1 * np.cos(2 * psi)
    u[:, 0] = 0.1 * np.sin(2 * psi)
    o = ob.section_observables(modes, u, R0, 4)
    wrapped = (psi + np.pi / 2) % np.pi - np.pi / 2
    diff = (o.theta - wrapped + np.pi / 2) % np.pi - np.pi / 2      # +-pi/2 are the same axis
    assert np.abs(diff).max() < 1e-12
    assert np.ptp(o.amplitudes[:, 2]) < 1e-14
    assert ob.regime_from_inclination(o.theta) == ob.TU


def test_nan_contour_gives_nan_not_an_error():
    """A diverged state (NaN modes) yields NaN observables and does not stop the other states."""
    modes = _all_modes(3)
    u = np.zeros((2, modes.shape[0]))
    u[0, 0] = np.nan
    u[1, 3] = 0.05
    o = ob.section_observables(modes, u, R0, 6)
    assert np.all(np.isnan(o.amplitudes[0])) and np.isnan(o.theta[0])
    assert np.all(np.isfinite(o.amplitudes[1])) and np.isfinite(o.theta[1])


# ------------------------------------------------------------------ regimes
def test_regime_rule_on_synthetic_inclinations():
    """docs/physics.md section 4: rms > pi/5 -> TU; else mean > rms -> TT; else TR, rms = standard deviation.
    A steady tilt with small noise is TT; an oscillation about a small mean is TR; a rotating major axis
    (theta wrapped into [-pi/2, pi/2], std pi/sqrt(12) = 0.91 > pi/5) is TU; NaN or one sample: -1."""
    rng = np.random.default_rng(0)
    t = np.linspace(0, 50, 2001)
    tt = 0.5 + 0.02 * rng.standard_normal(t.size)
    tr = 0.1 + 0.4 * np.sin(0.7 * t)                       # std 0.28 < pi/5, mean 0.1 < std
    tu = (-0.9 * t + np.pi / 2) % np.pi - np.pi / 2
    neg = np.full(t.size, -0.2)                            # steady negative tilt: not TT by the rule
    assert ob.regime_from_inclination(tt) == ob.TT == 0
    assert ob.regime_from_inclination(tr) == ob.TR == 1
    assert ob.regime_from_inclination(tu) == ob.TU == 2
    assert ob.regime_from_inclination(neg) == ob.TR
    bad = tt.copy()
    bad[5] = np.nan
    assert ob.regime_from_inclination(bad) == ob.UNDETERMINED == -1
    assert ob.regime_from_inclination([0.3]) == ob.UNDETERMINED
    stacked = np.stack([tt, tr, tu])
    assert ob.regime_from_inclination(stacked).tolist() == [0, 1, 2]
    assert ob.regime_from_inclination(stacked.T, axis=0).tolist() == [0, 1, 2]


def test_regime_rule_agrees_with_reduced_models_rule():
    """The same integer codes and the same decision as harmonicvesicle.reduced.regimes.empirical_regime."""
    rng = np.random.default_rng(1)
    assert (ob.UNDETERMINED, ob.TT, ob.TR, ob.TU) == (rg.UNDETERMINED, rg.TT, rg.TR, rg.TU)
    base = rng.standard_normal(200)
    base = (base - base.mean()) / base.std()
    for _ in range(50):
        mean, rms = rng.uniform(-1, 1), rng.uniform(0, 1.2)
        th = mean + rms * base
        assert ob.regime_from_inclination(th) == rg.empirical_regime(float(th.mean()), float(th.std()))


# ------------------------------------------------------------------ spectra
def test_stretch_spectra_and_thermal_forms():
    """<A_q> and a_q^2 = <(A_q - <A_q>)^2> along the time axis; eps(q) is r0^2 times the equilibrium mode
    variance; its large-q form differs by a relative 2/q + O(1/q^2); sigma_bar = 0.77 S sqrt(Delta)."""
    rng = np.random.default_rng(4)
    A = 1.0 + 0.1 * rng.standard_normal((3, 500, 6))
    mean, fl = an.stretch_spectra(A)
    assert mean.shape == (3, 6) and np.allclose(mean, A.mean(axis=1)) and np.allclose(fl, A.var(axis=1))
    q = np.arange(2, 9)
    modes = np.array([(l, 0) for l in q])
    r0, kT, kappa, sb = 1e-5, 4e-21, 1e-19, 12.0
    assert np.allclose(an.thermal_spectrum(q, r0, kT, kappa, sb),
                       r0 ** 2 * an.equilibrium_mode_variances(modes, kT, kappa, sb), rtol=1e-15)
    qb = np.array([1000.0, 4000.0])
    ratio = an.thermal_spectrum(qb, r0, kT, kappa, sb) / an.thermal_spectrum_large_q(qb, r0, kT, kappa, sb)
    assert np.all(np.abs(ratio - 1 + 2 / qb) < 10 / qb ** 2)
    assert an.large_S_tension(114.11, 0.64) == pytest.approx(0.77 * 114.11 * 0.8)


def test_projected_section_spectrum_against_monte_carlo():
    """The variance of the section's r_q (about the centroid, as contour_observables measures) from
    independent Gaussian modes with equilibrium variances kT/(kappa (l-1)(l+2)[l(l+1)+sigma_bar]) equals the
    linear projection r0^2 sum_l K_lq^2 v_l (q >= 2) and vanishes at linear order for q = 1. Monte Carlo
    with 3000 shapes (all modes up to l = 6, odd and out-of-plane included): tolerance 5 sample standard
    errors plus the second-order correction, relative O(a^2) with a^2 ~ 1e-4 (bounded by 0.01)."""
    modes = _all_modes(6)
    v = an.equilibrium_mode_variances(modes, kT=2e-3, kappa=1.0, sigma_bar=10.0)
    rng = np.random.default_rng(7)
    n = 3000
    u = rng.standard_normal((n, modes.shape[0])) * np.sqrt(v)
    o = ob.section_observables(modes, u, R0, 8)
    pred = an.projected_section_spectrum(modes, v, R0, 8)
    p2 = np.abs(o.coefficients) ** 2
    mc = p2.mean(axis=0)
    se = p2.std(axis=0) / math.sqrt(n)
    for q in range(2, 7):
        assert abs(mc[q] - pred[q]) <= 5 * se[q] + 0.01 * pred[q], q
    # q = 1 (removed by the centroid) and q > l_max = 6 (no mode projects there): second order only,
    # <|r_q|^2> ~ a^4 ~ 1e-4 of the first-order values
    assert pred[1] == 0 and np.all(pred[7:] == 0)
    assert mc[1] < 0.01 * pred[2] and np.all(mc[7:] < 0.01 * pred[6])
    # q = 0: the variance of the mean radius (m = 0 modes of even l; u_00 adds only second order)
    d0 = (o.coefficients[:, 0].real - o.coefficients[:, 0].real.mean()) ** 2
    assert abs(d0.mean() - pred[0]) <= 5 * d0.std() / math.sqrt(n) + 0.01 * pred[0]
    # about the 3D origin q = 1 is first order and matches the projection "origin"
    r = ob.equatorial_radius(modes, u, ob.uniform_phi(32), R0)
    p_origin = np.abs(np.fft.rfft(r, axis=-1)[:, :9] / 32) ** 2
    pred_o = an.projected_section_spectrum(modes, v, R0, 8, about="origin")
    for q in range(1, 7):
        se_o = p_origin[:, q].std() / math.sqrt(n)
        assert abs(p_origin[:, q].mean() - pred_o[q]) <= 5 * se_o, q
    assert np.allclose(an.equilibrium_section_spectrum(modes, R0, 2e-3, 1.0, 10.0, 8), pred, rtol=1e-15)
    # full covariance form, diagonal case, gives the same
    assert np.allclose(an.projected_section_spectrum(modes, np.diag(v), R0, 8), pred, rtol=1e-12)


# ------------------------------------------------------------------ periods
def test_burg_period_of_noisy_sinusoid():
    """Burg's dominant frequency of a noisy sinusoid (8 periods, 60 samples per period, noise std 0.5 of
    the amplitude), and the significance-tested oscillation_period, are within a quarter of the Rayleigh
    resolution 1/T_stretch of the true frequency, for every seed; and Burg on a long oversampled stretch
    (decimation path, n = 6000)."""
    dt = 0.1
    for seed in range(8):
        rng = np.random.default_rng(seed)
        f0 = 1 / (60 * dt)
        t = np.arange(480) * dt
        x = 2.0 + np.sin(2 * np.pi * f0 * t + seed) + 0.5 * rng.standard_normal(t.size)
        assert abs(lb.dominant_frequency(x, dt) - f0) < 0.25 / (t.size * dt)
        assert abs(1 / an.oscillation_period(x, dt, ob.TR) - f0) < 0.25 / (t.size * dt)
    rng = np.random.default_rng(9)
    t = np.arange(6000) * dt
    f0 = 1 / 100.0
    x = np.cos(2 * np.pi * f0 * t) + 0.3 * rng.standard_normal(t.size)
    assert abs(lb.dominant_frequency(x, dt) - f0) < 0.25 / (t.size * dt)


def test_burg_sign_convention_on_ar2():
    """statsmodels' burg returns rho with x_t = sum rho_i x_{t-i}: on a simulated AR(2)
    x_t = 1.5 x_{t-1} - 0.9 x_{t-2} + e_t the spectrum peaks where |1 - rho_1 z^-1 - rho_2 z^-2| is
    smallest, cos(w) = -rho_1 (1 - rho_2)/(4 rho_2) (w = 0.6566 rad per sample). The opposite sign would
    put it at pi - w. Coefficient errors ~ 1/sqrt(n) = 0.005 move the peak by less than 0.02 rad."""
    rng = np.random.default_rng(12)
    n = 40000
    e = rng.standard_normal(n)
    x = np.zeros(n)
    for i in range(2, n):
        x[i] = 1.5 * x[i - 1] - 0.9 * x[i - 2] + e[i]
    f, psd, order, D = lb.burg_spectrum(x, 1.0, order=2, max_samples=n)
    assert order == 2 and D == 1
    w_peak = 2 * np.pi * f[np.argmax(psd)]
    assert abs(w_peak - math.acos(-1.5 * 1.9 / (4 * -0.9))) < 0.02


def test_period_halved_in_tumbling():
    """In TU A_2 peaks twice per revolution: oscillation_period returns twice the A_2 period (one revolution),
    from the significance-tested spectral peak (spectral_peak), which lies within a quarter Rayleigh
    resolution of the true A_2 frequency, as Burg's highest peak does on this clean signal."""
    rng = np.random.default_rng(3)
    dt, T_rev = 0.05, 4.0
    t = np.arange(800) * dt                              # 10 revolutions
    a2 = 0.3 + 0.05 * np.cos(4 * np.pi * t / T_rev) + 0.01 * rng.standard_normal(t.size)
    tol = 0.25 / (t.size * dt)                           # quarter Rayleigh resolution in frequency
    assert abs(lb.dominant_frequency(a2, dt) - 2 / T_rev) < tol
    pk = an.spectral_peak(a2, dt)
    assert pk.significant and pk.reason == "measured" and pk.p_value < 1e-10
    assert abs(pk.frequency - 2 / T_rev) < tol
    assert an.oscillation_period(a2, dt, ob.TU) == pytest.approx(2 / pk.frequency)
    assert an.oscillation_period(a2, dt, ob.TR) == pytest.approx(1 / pk.frequency)


def test_burg_honest_failure():
    """No oscillation, no period: a flat stretch (exactly constant, or constant up to rounding), a pure
    linear drift, too few points, or NaN in the data all give NaN, not a number."""
    dt = 0.1
    assert math.isnan(lb.dominant_frequency(np.full(500, 0.3), dt))
    assert math.isnan(lb.dominant_frequency(0.3 + 1e-17 * (np.arange(500) % 3), dt))
    assert math.isnan(lb.dominant_frequency(0.3 + 0.01 * np.arange(500), dt))
    assert math.isnan(lb.dominant_frequency(np.sin(np.arange(6)), dt))
    x = np.sin(np.arange(500) * 0.3)
    x[10] = np.nan
    assert math.isnan(an.oscillation_period(x, dt, ob.TU))


def test_summarize_stretch_of_a_trembling_signal():
    """One stretch: theta oscillating about a small mean is TR; the period is the A_2 period (not halved
    outside TU, within a quarter Rayleigh resolution); spectra are the time mean and variance."""
    dt, T = 0.1, 12.0
    t = np.arange(1200) * dt
    rng = np.random.default_rng(8)
    theta = 0.05 + 0.3 * np.sin(2 * np.pi * t / T)
    A = np.empty((t.size, 5))
    A[:, 0] = 1.0
    A[:, 1] = 0.0
    A[:, 2] = 0.2 + 0.05 * np.cos(2 * np.pi * t / T) + 0.005 * rng.standard_normal(t.size)
    A[:, 3:] = 0.02
    s = an.summarize_stretch(theta, A, dt)
    assert s.regime == ob.TR
    assert abs(1 / s.period - 1 / T) < 0.25 / (t.size * dt)
    assert s.theta_rms == pytest.approx(0.3 / math.sqrt(2), rel=1e-3)
    assert np.allclose(s.mean_spectrum, A.mean(axis=0)) and np.allclose(s.fluctuation_spectrum, A.var(axis=0))
