"""The equatorial section of a shape and what a microscope measures of it (docs/physics.md section 4).

Owns: the section r(pi/2, phi) of a state (modes -> contour, u_00 from volume conservation), the contour
observables about the centroid (area, radius, the two-sided harmonics A_q, the inertia tilt theta), the
linear map from the modes to the section's coefficients, and the experiments' regime rule on theta.
Stage: observe. Reads mode amplitudes only, never integrator internals; imports errors, observe.regimes
and (lazily) model; plain functions, numpy (one numba kernel for the re-sampling about the centroid).
The statistics of a recorded stretch (spectra, periods, intermittency, the stretch summary) are the
analysis stage's (:mod:`harmonicvesicle.analysis`), which imports this module, never the reverse.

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
rounding at N = 128 (tests/unit/observe/test_observe.py). Cost: about 40 us per state and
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
    "as_mode_table", "uniform_phi", "volume_u00", "equatorial_factor", "equatorial_harmonics", "equatorial_radius",
    "ContourObservables", "contour_observables", "section_observables", "section_map",
    "regime_from_inclination",
]


# ------------------------------------------------------------------ helpers
def as_mode_table(modes_lm) -> np.ndarray:
    """A mode table ``modes_lm`` as an (n, 2) int64 array of (l, m), checked: l >= 2, |m| <= l."""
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
    modes = as_mode_table(modes_lm)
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
    modes = as_mode_table(modes_lm)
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
    modes = as_mode_table(modes_lm)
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
    modes = as_mode_table(modes_lm)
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


# ------------------------------------------------------------------ modes -> section coefficients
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
    modes = as_mode_table(modes_lm)
    out = np.zeros((int(q_obs) + 1, modes.shape[0]), dtype=np.complex128)
    for i, (l, m) in enumerate(modes):
        q = abs(int(m))
        if q > q_obs:
            continue
        k = equatorial_factor(int(l), q)
        out[q, i] = k if m == 0 else (k / math.sqrt(2.0) if m > 0 else -1j * k / math.sqrt(2.0))
    return out

