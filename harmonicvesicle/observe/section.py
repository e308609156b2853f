"""Observers: what the microscope sees of a simulated vesicle (docs/physics.md section 4).

Stage: observers (modes -> equatorial contour -> theta, A_q; regime; spectra;
period). Reads mode amplitudes only, never integrator internals; plain
functions, numpy (one numba kernel for the re-sampling about the centroid).

Conventions
-----------
* Shape ``r(theta, phi) = r0 [1 + u_00 + sum_{l>=2} sum_m a_lm Y_lm]`` with the
  real orthonormal Condon-Shortley harmonics of ``codegen/basis.py``
  (``Y_{l,m} = sqrt2 Re Y_l^m``, ``Y_{l,-m} = sqrt2 Im Y_l^m``); states are
  arrays ``(..., n_modes)`` ordered as the kernel's ``mode_table()``.
* ``u_00`` is the exact root of ``(1/3) int (1 + u_00 + psi)^3 dOmega = 4 pi/3``,
  i.e. ``c^3 + 3 c S2/(4 pi) + S3/(4 pi) = 1`` with ``c = 1 + u_00``,
  ``S2 = int psi^2 = sum a^2`` and ``S3 = int psi^3`` (Gauss-Legendre x
  uniform-phi quadrature, exact for the polynomial psi^3); the cubic is
  monotone, Newton from the right converges monotonically to rounding.
* Equatorial section ``r(pi/2, phi)``: ``Y_lm(pi/2, phi)`` in closed form from
  ``P_l^m(0) = (-1)^((l+m)/2) (l+m-1)!!/(l-m)!!`` (l+m even, else 0).
* Contour Fourier coefficients are TWO-SIDED:
  ``r(phi') = sum_{q=-inf..inf} r_q e^{i q phi'}``, ``r_q = (1/M) sum_j r_j e^{-i q phi'_j}``,
  ``A_q = |r_q|`` (length units). So ``A_0`` is the mean radius and a contour
  ``R + eps cos(q phi')`` has ``A_q = eps/2``; an ellipse of semi-axes
  ``a > b`` has ``A_2 = (a - b)/4 (1 + O(((a-b)/(a+b))^2))``.
* ``theta`` is the major-axis angle (from x towards the extensional axis,
  counter-clockwise about z) of the ellipse with the same second moments of
  area as the section, ``0.5 atan2(2 J_xy, J_xx - J_yy)`` in (-pi/2, pi/2].
* Regime rule: ``rms`` is the standard deviation about the mean (ddof = 0),
  as in :mod:`harmonicvesicle.reduced.regimes`; codes -1 undetermined, 0 TT,
  1 TR, 2 TU.
* Periods (:func:`stretch_period`): in TU one revolution of the major axis (2 pi, the experiments'
  halved A_2 frequency) from the winding of theta (:func:`winding_period`: 2 x duration / turns, with
  the spread of the individual revolutions); in TR 1/f of the most significant peak of the multitaper
  spectra of theta and A_2, tested against the local red-noise floor (:func:`spectral_peak`: AR(1) +
  white background, local median, chi-square threshold with a false-alarm probability, 1 % by
  default, calibrated on surrogates); NaN with a reason (steady, no significant peak, fewer than one
  revolution, too short, not finite). Burg's highest peak (:func:`burg_spectrum`,
  :func:`dominant_frequency`) is kept for comparison only: with no test against the floor, the red
  thermal noise of A_2 can win (studies/analysis_scan.py: up to 58 times the winding period in TU at
  S = 3, for 3 of 16 realisations).
* Intermittency (:func:`intermittency`): the regime rule on consecutive windows (in a run
  ``run.regime_window_periods`` flow periods), fractions of time, switches, dwell times.
* Projection of the 3D spectrum: ``r_q = r0 sum_l K_lq c_lq`` (K_lq =
  N_lq P_l^q(0), c_lq the complex mode), so independent modes give
  ``<|r_q|^2> = r0^2 sum_l K_lq^2 (<a_{l,q}^2> + <a_{l,-q}^2>)/2``; compare it
  with ``<A_q^2>`` (two-sided, as measured), not with ``eps(q)`` alone.

Accuracy of the contour observables (``contour_observables``): the area,
centroid and second moments are trapezoidal sums over the N uniform samples,
exact for a band-limited contour of band K when N > 4K + 2 (the equatorial
section of a truncation of degree q_max has K = q_max) and geometrically
convergent for any analytic contour. The radius about the centroid is
obtained by solving, for each target angle phi', the intersection of the ray
from the centroid with the trigonometric interpolant of the samples (Newton,
to 1e-14 rad): exact to rounding for band-limited contours with K < N/2, else
the trigonometric-interpolation error. The A_q about the centroid are the FFT
of that re-sampled radius; it is not band-limited, but its coefficients decay
geometrically, so the aliasing error at q <= q_obs is of the size of its
coefficients near M - q_obs (negligible for M >= 4 q_obs on smooth shapes).
Measured on a 1.3 x 0.8 ellipse shifted by (0.3, 0.2), not band-limited about
the origin: max error of A_q (q <= 15) 2e-6 at N = 32, 4e-12 at N = 64,
rounding at N = 128 (tests/test_observe.py). Cost: about 40 us per state and
64-point contour at q_max = 6 (numba, one core; the interpolant is evaluated on the
band actually present, q_max terms, and the quadrature grids are cached).
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import NamedTuple

import numpy as np
from numba import njit

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.observe.regimes import TR, TT, TU, UNDETERMINED

__all__ = [
    "UNDETERMINED", "TT", "TR", "TU",
    "uniform_phi", "volume_u00", "equatorial_factor", "equatorial_harmonics", "equatorial_radius",
    "ContourObservables", "contour_observables", "section_observables",
    "regime_from_inclination", "stretch_spectra",
    "large_S_tension", "thermal_spectrum", "thermal_spectrum_large_q", "equilibrium_mode_variances",
    "section_map", "projected_section_spectrum", "equilibrium_section_spectrum",
    "burg_spectrum", "dominant_frequency", "oscillation_period", "StretchSummary", "summarize_stretch",
    "multitaper_spectrum", "SpectralPeak", "spectral_peak", "unwrap_inclination", "WindingPeriod", "winding_period",
    "PERIOD_REASONS", "PERIOD_METHODS", "StretchPeriod", "stretch_period", "Intermittency", "regime_windows",
    "dwell_runs", "intermittency",
]


# ------------------------------------------------------------------ helpers
def _modes(modes_lm) -> np.ndarray:
    m = np.asarray(modes_lm, dtype=np.int64)
    if m.ndim != 2 or m.shape[1] != 2:
        raise ParameterError("modes_lm", getattr(m, "shape", None), "an (n, 2) array of (l, m)")
    if m.shape[0] and (np.any(m[:, 0] < 2) or np.any(np.abs(m[:, 1]) > m[:, 0])):
        raise ParameterError("modes_lm", m.tolist(), "degrees l >= 2 and |m| <= l")
    return m


def _states(modes, u) -> np.ndarray:
    u = np.asarray(u, dtype=np.float64)
    if u.shape[-1:] != (modes.shape[0],):
        raise ParameterError("u", u.shape, f"an array of shape (..., {modes.shape[0]}) (one entry per mode)")
    return u


def uniform_phi(n: int) -> np.ndarray:
    """The n uniform sample angles 2 pi k / n, k = 0..n-1, of a contour."""
    return 2.0 * np.pi * np.arange(n) / n


def _double_factorial(n: int) -> int:
    return math.prod(range(n, 0, -2)) if n > 0 else 1


def equatorial_factor(l: int, m: int) -> float:
    """K_lm = N_lm P_l^|m|(0): Y_l^m(pi/2, phi) = K_lm e^{i m phi} (Condon-Shortley, orthonormal).

    K_lm^2 = (2l+1)/(4 pi) (l-m-1)!! (l+m-1)!! / ((l+m)!! (l-m)!!) for l+m even, K_lm = 0 for l+m odd,
    with sign (-1)^((l+m)/2).
    """
    m = abs(m)
    if (l + m) % 2:
        return 0.0
    ratio = Fraction(_double_factorial(l - m - 1) * _double_factorial(l + m - 1),
                     _double_factorial(l + m) * _double_factorial(l - m))
    sign = -1.0 if ((l + m) // 2) % 2 else 1.0
    return sign * math.sqrt((2 * l + 1) / (4.0 * math.pi) * float(ratio))


def equatorial_harmonics(modes_lm, phi) -> np.ndarray:
    """Y_lm(pi/2, phi) of the real harmonics, shape (n_phi, n_modes).

    m > 0: sqrt2 K_lm cos(m phi); m < 0: sqrt2 K_l|m| sin(|m| phi); m = 0: K_l0.
    """
    modes = _modes(modes_lm)
    phi = np.atleast_1d(np.asarray(phi, dtype=np.float64))
    out = np.empty((phi.size, modes.shape[0]))
    for i, (l, m) in enumerate(modes):
        k = equatorial_factor(int(l), int(m))
        if m > 0:
            out[:, i] = math.sqrt(2.0) * k * np.cos(m * phi)
        elif m < 0:
            out[:, i] = math.sqrt(2.0) * k * np.sin(-m * phi)
        else:
            out[:, i] = k
    return out


def _real_harmonics_grid(modes, theta, phi) -> np.ndarray:
    """Real Y_lm on the tensor grid (theta_i, phi_j), flattened: shape (n_theta * n_phi, n_modes)."""
    from harmonicvesicle.model import real_harmonics

    T, P = np.meshgrid(theta, phi, indexing="ij")
    return real_harmonics(modes, T.ravel(), P.ravel())


_GRID_CACHE: dict = {}


def _cubic_grid(modes):
    """(Y on the cubic quadrature grid, weights) of a mode table, cached (the run observes every chunk)."""
    key = modes.tobytes()
    hit = _GRID_CACHE.get(key)
    if hit is None:
        theta, phi, w = _cubic_quadrature(int(modes[:, 0].max()))
        hit = (_real_harmonics_grid(modes, theta, phi), w)
        if len(_GRID_CACHE) > 32:
            _GRID_CACHE.clear()
        _GRID_CACHE[key] = hit
    return hit


def _cubic_quadrature(l_max: int):
    """Nodes (theta, phi) and weights exact for polynomials of degree <= 3 l_max on the sphere."""
    n_theta = (3 * l_max) // 2 + 1          # Gauss-Legendre: exact to degree 2 n - 1 >= 3 l_max in cos theta
    n_phi = 3 * l_max + 1                   # trapezoid: exact for e^{i k phi}, |k| < n_phi
    x, w = np.polynomial.legendre.leggauss(n_theta)
    theta = np.arccos(x)
    weights = np.repeat(w, n_phi) * (2.0 * np.pi / n_phi)
    return theta, uniform_phi(n_phi), weights


def volume_u00(modes_lm, u) -> np.ndarray:
    """u_00 from exact volume conservation (1/3) int (1 + u_00 + psi)^3 dOmega = 4 pi/3, shape (...).

    With delta = u_00: delta^3 + 3 delta^2 + (3 + p) delta + (p + s) = 0, p = 3 S2/(4 pi), s = S3/(4 pi).
    The left side is increasing and convex for delta > -1; Newton from delta0 = -(p + s)/(3 + p)
    (where it is delta0^2 (delta0 + 3) >= 0) descends monotonically to the root. Expansion:
    u_00 = -S2/(4 pi) - S3/(12 pi) + O(a^4).
    """
    modes = _modes(modes_lm)
    u = _states(modes, u)
    if modes.shape[0] == 0:
        return np.zeros(u.shape[:-1])
    Y, w = _cubic_grid(modes)
    lead = u.shape[:-1]
    u = u.reshape(-1, modes.shape[0])    # one 2-d product (a stacked matmul is many times slower)
    # einsum, not matmul: these products are small, and a threaded BLAS on a busy machine makes them 5-20
    # times slower (the observation of every sample of a run goes through here)
    psi = np.einsum("ij,kj->ik", u, Y)
    s3 = np.einsum("ik,k->i", psi * psi * psi, w)      # (not psi ** 3: the power is 60 times slower)
    s2 = np.sum(u * u, axis=-1)
    p = 3.0 * s2 / (4.0 * np.pi)
    s = s3 / (4.0 * np.pi)
    d = -(p + s) / (3.0 + p)
    for _ in range(60):
        f = d * d * (d + 3.0) + (3.0 + p) * d + (p + s)
        fp = 3.0 * (1.0 + d) ** 2 + p
        step = f / fp
        d = d - step
        if np.all(np.abs(step) <= 4e-16 * (1.0 + np.abs(d))):
            break
    return d.reshape(lead)


def equatorial_radius(modes_lm, u, phi, r0: float = 1.0) -> np.ndarray:
    """The section z = 0: r(pi/2, phi) = r0 [1 + u_00 + sum a_lm Y_lm(pi/2, phi)], shape (..., n_phi).

    ``u`` has shape (..., n_modes) (any leading axes: realisations, times), ``phi`` the sample angles
    (radius measured from the 3D origin); u_00 from exact volume conservation (:func:`volume_u00`).
    """
    modes = _modes(modes_lm)
    u = _states(modes, u)
    Y = equatorial_harmonics(modes, phi)
    u00 = volume_u00(modes, u)
    flat = np.einsum("ij,kj->ik", u.reshape(-1, modes.shape[0]), Y)
    return r0 * (1.0 + u00[..., None] + flat.reshape(u.shape[:-1] + (Y.shape[0],)))


# ------------------------------------------------------- contour observables
class ContourObservables(NamedTuple):
    """Observables of closed star-shaped contours (leading axes of the input kept).

    area (...,), centroid (..., 2) (x, y from the contour's origin), phi (M,) angles about the
    centroid, radius (..., M) r(phi') about the centroid, coefficients (..., q_obs+1) complex two-sided
    r_q about the centroid, amplitudes (..., q_obs+1) A_q = |r_q|, theta (...,) inertia-ellipse tilt.
    """

    area: np.ndarray
    centroid: np.ndarray
    phi: np.ndarray
    radius: np.ndarray
    coefficients: np.ndarray
    amplitudes: np.ndarray
    theta: np.ndarray


@njit(cache=True)
def _interp(c, n, phi, kmax):
    """Trigonometric interpolant of n real samples (c = rfft / n, terms k <= kmax) and its derivative at phi."""
    nh = n // 2
    kstop = nh - 1 if n % 2 == 0 else nh
    if kmax < kstop:
        kstop = kmax
    z = complex(math.cos(phi), math.sin(phi))
    zk = complex(1.0, 0.0)
    r = c[0].real
    dr = 0.0
    for k in range(1, kstop + 1):
        zk = zk * z
        t = c[k] * zk
        r += 2.0 * t.real
        dr -= 2.0 * k * t.imag
    if n % 2 == 0 and kmax >= nh:
        r += c[nh].real * math.cos(nh * phi)
        dr -= c[nh].real * nh * math.sin(nh * phi)
    return r, dr


@njit(cache=True)
def _resample_about(coef, n, xc, yc, phi_t, out, tol, max_iter, kmax):
    """out[b, k] = distance from (xc, yc) to the contour along the ray at angle phi_t[k] (NaN if not found)."""
    twopi = 2.0 * math.pi
    for b in range(coef.shape[0]):
        c = coef[b]
        for k in range(phi_t.size):
            target = phi_t[k]
            r, dr = _interp(c, n, target, kmax)
            s0 = xc[b] * math.sin(target) - yc[b] * math.cos(target)
            x = s0 / r if r > 0.0 else 0.0
            phi = target - math.asin(x) if abs(x) < 1.0 else target
            ok = False
            for _ in range(max_iter):
                r, dr = _interp(c, n, phi, kmax)
                cp, sp = math.cos(phi), math.sin(phi)
                dx = r * cp - xc[b]
                dy = r * sp - yc[b]
                h = math.atan2(dy, dx) - target
                h -= twopi * math.floor(h / twopi + 0.5)
                d2 = dx * dx + dy * dy
                slope = (dx * (dr * sp + r * cp) - dy * (dr * cp - r * sp)) / d2 if d2 > 0.0 else 0.0
                if not slope > 0.0:
                    break
                step = h / slope
                if abs(step) > 0.5:
                    step = 0.5 if step > 0 else -0.5
                phi -= step
                if abs(step) < tol:
                    ok = True
                    break
            if ok:
                r, dr = _interp(c, n, phi, kmax)
                dx = r * math.cos(phi) - xc[b]
                dy = r * math.sin(phi) - yc[b]
                out[b, k] = math.sqrt(dx * dx + dy * dy)
            else:
                out[b, k] = math.nan


def contour_observables(r_phi, q_obs: int, n_out: int | None = None) -> ContourObservables:
    """Centroid, radius about the centroid, A_q (q = 0..q_obs) and inertia tilt theta of contours.

    ``r_phi`` (..., N): radius of a closed star-shaped contour sampled at phi_j = 2 pi j/N about its
    origin. The radius about the area centroid is re-sampled at ``n_out`` (default N) uniform angles
    phi'; A_q = |r_q| of the two-sided series r(phi') = sum_q r_q e^{i q phi'} (see the module
    docstring for conventions and accuracy). Contours not star-shaped about the centroid give NaN.
    """
    r = np.asarray(r_phi, dtype=np.float64)
    if r.ndim < 1 or r.shape[-1] < 8:
        raise ParameterError("r_phi", r.shape, "an array (..., N) with N >= 8 samples per contour")
    n = r.shape[-1]
    m_out = n if n_out is None else int(n_out)
    if not 0 <= int(q_obs) < m_out / 2:
        raise ParameterError("q_obs", q_obs, f"0 <= q_obs < n_out/2 = {m_out / 2}")
    q_obs = int(q_obs)
    lead = r.shape[:-1]
    rf = r.reshape(-1, n)
    phi = uniform_phi(n)
    c, s = np.cos(phi), np.sin(phi)
    w = 2.0 * np.pi / n
    r2 = rf * rf
    r3, r4 = r2 * rf, r2 * r2
    area = 0.5 * w * r2.sum(axis=-1)
    xc = (w / 3.0) * np.einsum("ij,j->i", r3, c) / area
    yc = (w / 3.0) * np.einsum("ij,j->i", r3, s) / area
    jxx = 0.25 * w * np.einsum("ij,j->i", r4, c * c) - area * xc * xc
    jyy = 0.25 * w * np.einsum("ij,j->i", r4, s * s) - area * yc * yc
    jxy = 0.25 * w * np.einsum("ij,j->i", r4, c * s) - area * xc * yc
    theta = 0.5 * np.arctan2(2.0 * jxy, jxx - jyy)
    coef = np.ascontiguousarray(np.fft.rfft(rf, axis=-1) / n)
    # the band actually present: terms below 1e-15 of the mean radius in every contour are rounding
    # (a section of a degree-q_max truncation has band q_max; beyond it the FFT leaves ~2e-16), so the
    # interpolant skips them (a change below 1e-14 of the radius; 5 times fewer terms at q_max = 6)
    mag = np.abs(coef)
    big = np.nonzero(np.any(mag > 1e-15 * np.maximum(mag[:, :1], 1e-300), axis=0))[0]
    kmax = int(big[-1]) if big.size else 0
    phi_t = uniform_phi(m_out)
    rho = np.empty((rf.shape[0], m_out))
    _resample_about(coef, n, np.ascontiguousarray(xc), np.ascontiguousarray(yc), phi_t, rho, 1e-14, 60, kmax)
    rq = np.fft.rfft(rho, axis=-1)[:, : q_obs + 1] / m_out
    return ContourObservables(
        area=area.reshape(lead), centroid=np.stack([xc, yc], axis=-1).reshape(lead + (2,)), phi=phi_t,
        radius=rho.reshape(lead + (m_out,)), coefficients=rq.reshape(lead + (q_obs + 1,)),
        amplitudes=np.abs(rq).reshape(lead + (q_obs + 1,)), theta=theta.reshape(lead))


def section_observables(modes_lm, u, r0: float, q_obs: int, n_phi: int | None = None) -> ContourObservables:
    """:func:`contour_observables` of the equatorial sections of states u (..., n_modes).

    Default n_phi: the smallest power of two >= max(64, 4 l_max + 3, 4 q_obs), so that the moments
    are exact (band l_max) and the re-sampled radius is well resolved at q_obs.
    """
    modes = _modes(modes_lm)
    if n_phi is None:
        l_max = int(modes[:, 0].max()) if modes.shape[0] else 2
        need = max(64, 4 * l_max + 3, 4 * int(q_obs))
        n_phi = 1 << (need - 1).bit_length()
    return contour_observables(equatorial_radius(modes, u, uniform_phi(n_phi), r0), q_obs)


# ------------------------------------------------------------------ regimes
def regime_from_inclination(theta, axis: int = -1):
    """The experiments' rule on a stretch of theta(t) (docs/physics.md section 4).

    rms(theta) > pi/5 -> TU (2); else mean(theta) > rms(theta) -> TT (0); else TR (1). rms is the
    standard deviation about the mean (ddof = 0; the root-mean-square of theta itself would make
    every steady state TR). theta is taken as measured, in [-pi/2, pi/2], without unwrapping (as in the
    experiments: a rotating major axis then has std pi/sqrt(12) > pi/5). Fewer than two samples or any
    non-finite value: UNDETERMINED (-1).
    Reduces along ``axis``; returns an int for a 1-d stretch, else an int8 array.
    """
    th = np.asarray(theta, dtype=np.float64)
    th = np.moveaxis(th, axis, -1)
    out = np.full(th.shape[:-1], UNDETERMINED, dtype=np.int8)
    if th.shape[-1] >= 2:
        mean = th.mean(axis=-1)
        rms = th.std(axis=-1)
        good = np.all(np.isfinite(th), axis=-1)
        out[good & (rms > np.pi / 5.0)] = TU
        out[good & (rms <= np.pi / 5.0) & (mean > rms)] = TT
        out[good & (rms <= np.pi / 5.0) & ~(mean > rms)] = TR
    return int(out) if out.ndim == 0 else out


# ------------------------------------------------------------------ spectra
def stretch_spectra(amplitudes, axis: int = -2):
    """Mean spectrum <A_q> and fluctuation spectrum a_q^2 = <(A_q - <A_q>)^2> over a stretch.

    ``amplitudes``: A_q(t), by default shaped (..., time, q) (the time axis is ``axis``); averages are
    plain time averages (ddof = 0). Returns (mean, fluctuation), each (..., q).
    """
    a = np.asarray(amplitudes, dtype=np.float64)
    mean = a.mean(axis=axis)
    fluct = np.mean((a - np.expand_dims(mean, axis)) ** 2, axis=axis)
    return mean, fluct


def large_S_tension(S, excess_area):
    """sigma_bar = sigma r0^2/kappa = 0.77 S sqrt(Delta), the experiments' large-S estimate."""
    return 0.77 * np.asarray(S, dtype=np.float64) * np.sqrt(np.asarray(excess_area, dtype=np.float64))


def thermal_spectrum(q, r0: float, kT: float, kappa: float, sigma_bar):
    """eps(q) = r0^2 kT / (kappa (q-1)(q+2)[q(q+1) + sigma_bar]) (length^2; q >= 2)."""
    q = np.asarray(q, dtype=np.float64)
    return r0 ** 2 * kT / (kappa * (q - 1.0) * (q + 2.0) * (q * (q + 1.0) + sigma_bar))


def thermal_spectrum_large_q(q, r0: float, kT: float, kappa: float, sigma_bar):
    """Large-q form r0^2 kT / (sigma r0^2 q^2 + kappa q^4) = r0^2 kT / (kappa (sigma_bar q^2 + q^4))."""
    q = np.asarray(q, dtype=np.float64)
    return r0 ** 2 * kT / (kappa * (sigma_bar * q ** 2 + q ** 4))


def equilibrium_mode_variances(modes_lm, kT: float, kappa: float, sigma_bar: float) -> np.ndarray:
    """<a_lm^2> = kT / (kappa (l-1)(l+2)[l(l+1) + sigma_bar]) per mode (dimensionless, shape (n,))."""
    l = _modes(modes_lm)[:, 0].astype(np.float64)
    return kT / (kappa * (l - 1.0) * (l + 2.0) * (l * (l + 1.0) + sigma_bar))


def section_map(modes_lm, q_obs: int) -> np.ndarray:
    """Linear map from the modes to the section's two-sided Fourier coefficients, (q_obs+1, n) complex.

    r(pi/2, phi) = r0 [1 + u_00 + sum_i a_i Y_i(pi/2, phi)] and Y_l^q(pi/2, phi) = K_lq e^{i q phi} give,
    about the 3D origin, r_q = r0 sum_i M_qi a_i (+ r0 (1 + u_00) at q = 0) with

        m = 0:          M_{0,(l,0)}  = K_l0
        m = q > 0:      M_{q,(l,q)}  = K_lq / sqrt2
        m = -q < 0:     M_{q,(l,-q)} = -i K_lq / sqrt2

    i.e. r_q = r0 sum_l K_lq c_lq with c_lq = (a_{l,q} - i a_{l,-q})/sqrt2 the complex mode. Only
    l + |m| even (z-symmetric) modes enter.
    """
    modes = _modes(modes_lm)
    out = np.zeros((int(q_obs) + 1, modes.shape[0]), dtype=np.complex128)
    for i, (l, m) in enumerate(modes):
        q = abs(int(m))
        if q > q_obs:
            continue
        k = equatorial_factor(int(l), q)
        out[q, i] = k if m == 0 else (k / math.sqrt(2.0) if m > 0 else -1j * k / math.sqrt(2.0))
    return out


def projected_section_spectrum(modes_lm, mode_variances, r0: float, q_obs: int,
                               about: str = "centroid") -> np.ndarray:
    """Variance <|r_q - <r_q>|^2> of the section's two-sided coefficients from the 3D mode spectrum.

    ``mode_variances``: per-mode variances <a_i^2> (shape (n,), independent modes, e.g.
    :func:`equilibrium_mode_variances`) or a full covariance (n, n). Linear in the modes
    (:func:`section_map`): <|r_q|^2> = r0^2 sum_ij M_qi conj(M_qj) C_ij; independent modes give
    r0^2 sum_l K_lq^2 (<a_{l,q}^2> + <a_{l,-q}^2>)/2 for q > 0. ``about="origin"``: coefficients about
    the 3D origin. ``about="centroid"`` (what contour_observables measures): the same for q != 1, and
    0 at q = 1 -- the shift to the area centroid removes the q = 1 part exactly at linear order and
    changes the others only at second order in the amplitudes. For a circular Gaussian r_q (q >= 1)
    A_q = |r_q| is Rayleigh: <A_q^2> = <|r_q|^2>, var(A_q) = (1 - pi/4) <|r_q|^2>; for a large mean
    amplitude (A_2 in TT) var(A_q) ~ <|r_q|^2>/2. At large q the projection decays as q^-3, not q^-4.
    """
    if about not in ("centroid", "origin"):
        raise ParameterError("about", about, "'centroid' or 'origin'")
    M = section_map(modes_lm, q_obs)
    C = np.asarray(mode_variances, dtype=np.float64)
    n = M.shape[1]
    if C.shape == (n,):
        out = (np.abs(M) ** 2) @ C
    elif C.shape == (n, n):
        out = np.einsum("qi,ij,qj->q", M, C, M.conj()).real
    else:
        raise ParameterError("mode_variances", C.shape, f"shape ({n},) or ({n}, {n})")
    out = r0 ** 2 * out
    if about == "centroid" and q_obs >= 1:
        out[1] = 0.0
    return out


def equilibrium_section_spectrum(modes_lm, r0: float, kT: float, kappa: float, sigma_bar: float, q_obs: int,
                                 about: str = "centroid") -> np.ndarray:
    """:func:`projected_section_spectrum` of the equilibrium mode variances (independent modes) of the
    truncation ``modes_lm``; pass a table to higher l for the untruncated membrane (the sum over l
    converges as l^-4 K_lq^2)."""
    return projected_section_spectrum(modes_lm, equilibrium_mode_variances(modes_lm, kT, kappa, sigma_bar),
                                      r0, q_obs, about)


# ------------------------------------------------------------------ periods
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
    from statsmodels.regression.linear_model import burg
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
       ``tests/test_analysis.py`` re-checks the rate on white and red surrogates.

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
                  4: "too_short", 5: "not_finite"}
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
      ("too_few_revolutions") below one full revolution;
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
        if wind.reason == "measured":
            return StretchPeriod(wind.period, wind.spread, 1, 0, wind, spectral, sm, p_used)
        return StretchPeriod(math.nan, math.nan, 0, _REASON_CODE["too_few_revolutions"], wind, spectral, sm, p_used)
    if regime == TT or steady_negative:
        return StretchPeriod(math.nan, math.nan, 0, _REASON_CODE["steady"], wind, spectral, sm, p_used)
    if chosen is None:
        reason = _REASON_CODE["too_short"] if short else _REASON_CODE["no_significant_peak"]
        return StretchPeriod(math.nan, math.nan, 0, reason, wind, spectral, sm, p_used)
    return StretchPeriod(spectral, math.nan, sm, 0, wind, spectral, sm, p_used)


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
