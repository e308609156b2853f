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
* Period: Burg AR spectrum of ``A_2(t)`` (linearly detrended; decimated with
  a zero-phase FIR anti-alias filter to at most ``max_samples`` points), AR
  order ``n // 3`` by default (``n`` the number of points fitted). Low orders
  fail on oversampled noisy data: the white noise then dominates and the AR
  spectrum peaks at f = 0. In TU the A_2 frequency is halved. NaN (honest
  failure) for flat, too short or non-finite stretches, a peak at f = 0, or a
  peak below one cycle per stretch.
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
rounding at N = 128 (tests/test_observe.py). Cost: about 50 us per 64-point
contour (numba; 24000 sections of a q_max = 6 state in 1.5 s on 2 cores).
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import NamedTuple

import numpy as np
from numba import njit

from .errors import ParameterError
from .regimes import TR, TT, TU, UNDETERMINED

__all__ = [
    "UNDETERMINED", "TT", "TR", "TU",
    "uniform_phi", "volume_u00", "equatorial_factor", "equatorial_harmonics", "equatorial_radius",
    "ContourObservables", "contour_observables", "section_observables",
    "regime_from_inclination", "stretch_spectra",
    "large_S_tension", "thermal_spectrum", "thermal_spectrum_large_q", "equilibrium_mode_variances",
    "section_map", "projected_section_spectrum", "equilibrium_section_spectrum",
    "burg_spectrum", "dominant_frequency", "oscillation_period", "StretchSummary", "summarize_stretch",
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
    from .spectral import real_harmonics

    T, P = np.meshgrid(theta, phi, indexing="ij")
    return real_harmonics(modes, T.ravel(), P.ravel())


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
    theta, phi, w = _cubic_quadrature(int(modes[:, 0].max()))
    Y = _real_harmonics_grid(modes, theta, phi)
    psi = u @ Y.T
    s3 = (psi ** 3) @ w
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
    return d


def equatorial_radius(modes_lm, u, phi, r0: float = 1.0) -> np.ndarray:
    """The section z = 0: r(pi/2, phi) = r0 [1 + u_00 + sum a_lm Y_lm(pi/2, phi)], shape (..., n_phi).

    ``u`` has shape (..., n_modes) (any leading axes: realisations, times), ``phi`` the sample angles
    (radius measured from the 3D origin); u_00 from exact volume conservation (:func:`volume_u00`).
    """
    modes = _modes(modes_lm)
    u = _states(modes, u)
    Y = equatorial_harmonics(modes, phi)
    u00 = volume_u00(modes, u)
    return r0 * (1.0 + u00[..., None] + u @ Y.T)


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
def _interp(c, n, phi):
    """Trigonometric interpolant of n real samples (c = rfft / n) and its derivative at phi."""
    nh = n // 2
    kmax = nh - 1 if n % 2 == 0 else nh
    z = complex(math.cos(phi), math.sin(phi))
    zk = complex(1.0, 0.0)
    r = c[0].real
    dr = 0.0
    for k in range(1, kmax + 1):
        zk = zk * z
        t = c[k] * zk
        r += 2.0 * t.real
        dr -= 2.0 * k * t.imag
    if n % 2 == 0:
        r += c[nh].real * math.cos(nh * phi)
        dr -= c[nh].real * nh * math.sin(nh * phi)
    return r, dr


@njit(cache=True)
def _resample_about(coef, n, xc, yc, phi_t, out, tol, max_iter):
    """out[b, k] = distance from (xc, yc) to the contour along the ray at angle phi_t[k] (NaN if not found)."""
    twopi = 2.0 * math.pi
    for b in range(coef.shape[0]):
        c = coef[b]
        for k in range(phi_t.size):
            target = phi_t[k]
            r, dr = _interp(c, n, target)
            s0 = xc[b] * math.sin(target) - yc[b] * math.cos(target)
            x = s0 / r if r > 0.0 else 0.0
            phi = target - math.asin(x) if abs(x) < 1.0 else target
            ok = False
            for _ in range(max_iter):
                r, dr = _interp(c, n, phi)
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
                r, dr = _interp(c, n, phi)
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
    r2, r3, r4 = rf ** 2, rf ** 3, rf ** 4
    area = 0.5 * w * r2.sum(axis=-1)
    xc = (w / 3.0) * (r3 @ c) / area
    yc = (w / 3.0) * (r3 @ s) / area
    jxx = 0.25 * w * (r4 @ (c * c)) - area * xc * xc
    jyy = 0.25 * w * (r4 @ (s * s)) - area * yc * yc
    jxy = 0.25 * w * (r4 @ (c * s)) - area * xc * yc
    theta = 0.5 * np.arctan2(2.0 * jxy, jxx - jyy)
    coef = np.ascontiguousarray(np.fft.rfft(rf, axis=-1) / n)
    phi_t = uniform_phi(m_out)
    rho = np.empty((rf.shape[0], m_out))
    _resample_about(coef, n, np.ascontiguousarray(xc), np.ascontiguousarray(yc), phi_t, rho, 1e-14, 60)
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


def oscillation_period(a2, dt: float, regime: int | None = None, order: int | None = None) -> float:
    """Period of the motion from A_2(t) over a stretch: 1/f_dom, or 2/f_dom in TU (A_2 peaks twice per
    revolution, so one period is one revolution). NaN where :func:`dominant_frequency` fails. In TT
    A_2 is steady up to noise and the number measures the noise, not a motion."""
    f = dominant_frequency(a2, dt, order)
    if not math.isfinite(f):
        return math.nan
    return (2.0 if regime == TU else 1.0) / f


# ------------------------------------------------------------------ one stretch
class StretchSummary(NamedTuple):
    """What the experiments report for one stretch of constant flow (one realisation)."""

    regime: int                       # -1 undetermined, 0 TT, 1 TR, 2 TU
    theta_mean: float
    theta_rms: float                  # standard deviation about the mean
    period: float                     # NaN where Burg's method finds no oscillation
    mean_spectrum: np.ndarray         # <A_q>, q = 0..q_obs
    fluctuation_spectrum: np.ndarray  # <(A_q - <A_q>)^2>


def summarize_stretch(theta, amplitudes, dt: float, order: int | None = None) -> StretchSummary:
    """Regime, mean/rms of theta, period (Burg on A_2, halved frequency in TU; NaN in TT) and spectra of a
    stretch: the one per-stretch summary of the run's analysis, the report and the studies.

    ``theta`` (n_time,), ``amplitudes`` (n_time, q_obs+1) with q_obs >= 2, sampled at interval dt.
    """
    th = np.asarray(theta, dtype=np.float64)
    A = np.asarray(amplitudes, dtype=np.float64)
    if th.ndim != 1 or A.ndim != 2 or A.shape[0] != th.size or A.shape[1] < 3:
        raise ParameterError("amplitudes", A.shape, f"shape ({th.size}, q_obs+1) with q_obs >= 2")
    regime = regime_from_inclination(th)
    mean, fluct = stretch_spectra(A, axis=0)
    # in TT A_2 is steady up to noise: a Burg peak there would measure the noise, not a motion
    period = oscillation_period(A[:, 2], dt, regime, order) if regime in (TR, TU) else math.nan
    return StretchSummary(regime=regime, theta_mean=float(th.mean()) if th.size else math.nan,
                          theta_rms=float(th.std()) if th.size else math.nan, period=period,
                          mean_spectrum=mean, fluctuation_spectrum=fluct)
