"""Measured vesicles: the fixed-area law of a small truncation as a flicker-spectroscopy model.

Stage: measured. A vesicle described by N real modes u_lm (l = 2..l_max, every m) with the quadratic energy and
area of docs/physics.md section 3,

    F/kT = (kappa_hat/2) sum_lm (l-1)(l+2) l(l+1) u_lm^2,     A/r0^2 - 4 pi = sum_lm (l-1)(l+2)/2 u_lm^2,

(kappa_hat = kappa/kT) and the area held exactly at Delta has the law delta(A/r0^2 - 4 pi - Delta) exp(-F/kT):
Gaussian modes conditioned on a quadratic form, not the Gaussian law of one tension. docs/flicker.md derives its
exact second moments as one integral over the tension along the vertical line through the saddle:

    <u_lm^2> = int w(s) v_l(s) ds / int w(s) ds,     s = c + i omega,
    w(s) = exp(kappa_hat Delta s) prod_l (l(l+1) + s)^(-n_l/2),    v_l(s) = 1 / (kappa_hat (l-1)(l+2)(l(l+1) + s)),

n_l the modes of degree l, c the saddle (sum_l n_l/(2 (l(l+1) + c)) = kappa_hat Delta); the law's mean tension
(the Lagrange multiplier's mean, kT d ln Z/d Delta in units of kT/r0^2 / kappa_hat) is int w s / int w. The
projection onto the equatorial section is flicker.py's (:func:`~harmonicvesicle.measured.flicker.equatorial_weights`),
so :func:`fixed_area_spectrum` replaces :func:`~harmonicvesicle.measured.flicker.model_spectrum` and
:func:`fit_flicker_fixed_area` fits kappa and Delta with :func:`~harmonicvesicle.measured.flicker.fit_flicker`'s error
model. Imports errors and the measured package's flicker module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.measured.flicker import (Camera, FlickerFit, FlickerSpectrum, equatorial_weights,
                                              exposure_factor, fit_range, relaxation_time)

FIXED_AREA_EXPOSURE_CORRECTION = ("fixed-area law: the tension integral of each Gaussian law's variance times "
                                  "E(tau_e/tau_l(s)) = 2 (x - 1 + exp(-x))/x^2, x = tau_e/tau_l(s), tau_l(s) along "
                                  "the line at the fitted kappa (the mean tension is the instantaneous law's)")
QUADRATURE_POINTS = 801              # trapezoid nodes in t, omega = W sinh(t) (docs/flicker.md: 1e-12 converged)


@dataclass(frozen=True)
class FixedAreaMoments:
    """The exact second moments of the quadratic fixed-area law (per real mode of each degree)."""

    degrees: np.ndarray                  # l = 2..l_max
    variance: np.ndarray                 # <u_lm^2> per real mode of degree l
    gaussian_variance: np.ndarray        # the Gaussian law's at the saddle tension, same l
    saddle_tension: float                # sigma_bar at the saddle point c
    mean_tension: float                  # sigma_bar's mean: the Lagrange multiplier's, kT d ln Z/d Delta


def modes_per_degree(l_max: int, odd_modes: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(l = 2..l_max, n_l): 2l + 1 real modes per degree (with ``odd_modes=False``, the modes even under
    z -> -z, l + m even: l + 1 per degree)."""
    if not (isinstance(l_max, (int, np.integer)) and 2 <= l_max <= 200):
        raise ParameterError("--modes-l-max", l_max, "an integer 2 .. 200")
    l = np.arange(2, int(l_max) + 1)
    return l, (2 * l + 1 if odd_modes else l + 1).astype(np.float64)


def saddle_tension(l, n_l, kappa_delta: float) -> float:
    """c > -6 with sum_l n_l / (2 (l(l+1) + c)) = kappa_hat Delta (the left side falls from +inf to 0)."""
    from scipy.optimize import brentq

    L = l * (l + 1.0)
    g = lambda c: float(np.sum(n_l / (2.0 * (L + c)))) - kappa_delta   # noqa: E731
    lo = -L[0] + 1e-12 * L[0]
    hi = max(1.0, float(np.sum(n_l)) / (2.0 * kappa_delta))
    while g(hi) > 0:
        hi *= 2.0
    return brentq(g, lo, hi, xtol=1e-14, rtol=1e-15, maxiter=500)


def _tension_weights(l, n_l, kappa_delta: float):
    """(nodes s (complex), weights w(s) ds on the upper half line, saddle c): Z = (1/pi) Re sum w, normalised
    so that the saddle's integrand is 1. omega = W sinh(t), W the saddle's Gaussian width, t to where the
    integrand's modulus (which falls as omega^(-N/2)) is below 1e-17 of its peak."""
    L = l * (l + 1.0)
    c = saddle_tension(l, n_l, kappa_delta)
    width = 1.0 / math.sqrt(float(np.sum(n_l / (2.0 * (L + c) ** 2))))
    N = float(np.sum(n_l))
    # |w(c + i omega)|/w(c) <= (1 + (omega/(L_max + c))^2)^(-N/4): below 1e-17 at omega_top
    omega_top = (L[-1] + c) * math.sqrt(10.0 ** (68.0 / N) - 1.0) + 40.0 * width
    t = np.linspace(0.0, math.asinh(omega_top / width), QUADRATURE_POINTS)
    omega = width * np.sinh(t)
    s = c + 1j * omega
    logw = kappa_delta * (s - c) - 0.5 * np.sum(n_l[:, None] * (np.log(L[:, None] + s[None, :])
                                                                 - np.log(L[:, None] + c)), axis=0)
    dt = t[1] - t[0]
    trap = np.full(t.size, dt)
    trap[0] = trap[-1] = 0.5 * dt
    return s, np.exp(logw) * width * np.cosh(t) * trap, c


def fixed_area_moments(kappa_kT: float, excess_area: float, l_max: int, odd_modes: bool = True,
                       camera: Camera | None = None, radius_um: float | None = None) -> FixedAreaMoments:
    """<u_lm^2> of delta(A - 4 pi - Delta) exp(-F/kT) for the quadratic energy and area (module docstring), per
    real mode of each degree l = 2..l_max, with the Gaussian law's variance at the saddle tension and the law's
    mean tension sigma_bar. Exact but for the quadrature (1e-12, docs/flicker.md).

    With ``camera`` (a nonzero exposure; ``radius_um`` then needed) the variance is that of the mode averaged over
    the exposure, by the tension integral with each Gaussian law's exposure factor inside it:
    int w(s) v_l(s) E(tau_e/tau_l(s)) ds / int w ds, tau_l(s) flicker's leading-order relaxation time at tension s
    (complex along the line; E continued analytically). An approximation, not exact: the constrained dynamics is
    not a mixture of Ornstein-Uhlenbeck processes of fixed tension (docs/flicker.md measures it against runs)."""
    if not (math.isfinite(kappa_kT) and kappa_kT > 0):
        raise ParameterError("kappa_kT", kappa_kT, "a number > 0")
    if not (math.isfinite(excess_area) and excess_area > 0):
        raise ParameterError("excess_area", excess_area, "a number > 0")
    l, n_l = modes_per_degree(l_max, odd_modes)
    s, w, c = _tension_weights(l, n_l, kappa_kT * excess_area)
    Z = float(np.sum(w).real)
    k = (l - 1.0) * (l + 2.0)
    inv = 1.0 / (l[:, None] * (l[:, None] + 1.0) + s[None, :])
    if camera is not None and camera.exposure_s > 0:
        if not (radius_um is not None and math.isfinite(radius_um) and radius_um > 0):
            raise ParameterError("radius_um", radius_um, "a radius in um > 0 (the exposure correction needs it)")
        inv = inv * exposure_factor(camera.exposure_s, relaxation_time(l[:, None], kappa_kT, s[None, :], radius_um,
                                                                       camera))
    var = (inv @ w).real / (Z * kappa_kT * k)
    return FixedAreaMoments(degrees=l, variance=var, gaussian_variance=1.0 / (kappa_kT * k * (l * (l + 1.0) + c)),
                            saddle_tension=float(c), mean_tension=float(np.sum(w * s).real / Z))


def fixed_area_spectrum(q, kappa_kT: float, excess_area: float, l_max: int, odd_modes: bool = True,
                        camera: Camera | None = None, radius_um: float | None = None):
    """<|c_q|^2> at each q (2..l_max) of the fixed-area law: sum_l K_lq^2 <u_lq^2> over l = q..l_max, l + q even
    (flicker.py's projection; the law's variance is the same for every m of a degree); with ``camera``, averaged
    over its exposure (:func:`fixed_area_moments`)."""
    mom = fixed_area_moments(kappa_kT, excess_area, l_max, odd_modes, camera, radius_um)
    out = []
    for k in np.atleast_1d(q):
        l, wq = equatorial_weights(int(k), l_max)
        out.append(float(np.sum(wq * mom.variance[l - 2])))
    return np.array(out)


def ray_samples(kappa_kT: float, excess_area: float, l_max: int, odd_modes: bool = True, n: int = 100_000,
                seed: int = 0):
    """(u^2 (n, N), weights (n,), degree of each mode): exact weighted samples of the quadratic fixed-area law,
    independent of the tension integral. u = D t w, w = v/|v| with v standard normal (uniform on the sphere), D
    the Gaussian law's standard deviations at the saddle; the delta function integrated over t puts the state at
    t^2 = Delta/a2(w) with the weight a2^(-N/2) exp(-Delta f2(w)/a2(w)) (a2 = sum alpha_i D_i^2 w_i^2, the area,
    f2 = sum (b_i/2) D_i^2 w_i^2, the energy per kT, along the ray). E[g(u)] = sum weight g / sum weight."""
    l, n_l = modes_per_degree(l_max, odd_modes)
    deg = np.repeat(l, n_l.astype(int))
    mom = fixed_area_moments(kappa_kT, excess_area, l_max, odd_modes)
    D2 = mom.gaussian_variance[deg - 2]
    alpha = (deg - 1.0) * (deg + 2.0) / 2.0
    half_b = kappa_kT * alpha * deg * (deg + 1.0)
    v = np.random.default_rng(seed).standard_normal((int(n), deg.size))
    w2 = v ** 2 / np.sum(v ** 2, axis=1, keepdims=True) * D2
    a2, f2 = w2 @ alpha, w2 @ half_b
    logp = -0.5 * deg.size * np.log(a2) - excess_area * f2 / a2
    return (excess_area / a2)[:, None] * w2, np.exp(logp - logp.max()), deg


def recorded_tension(kappa_kT: float, excess_area: float, l_max: int, viscosity_contrast: float = 1.0,
                     odd_modes: bool = True, n: int = 100_000, seed: int = 0):
    """(mean, standard error) of the tension a run records at rest, sigma_bar: the dynamics' Lagrange multiplier
    with its Ito part (solvers/exponential.py), for the quadratic law. docs/flicker.md derives
    E[recorded] = mean_tension + (kT/kappa) E[w.H w / g^2], w = Gamma grad A, g = grad A . w, H the area's
    Hessian; for the quadratic area w.H w/g^2 = sum Gamma_l^2 alpha^3 u^2 / (2 (sum Gamma_l alpha^2 u^2)^2),
    alpha = (l-1)(l+2)/2, Gamma_l the leading-order mobility (flicker.mobility). The mean by
    :func:`ray_samples`, its standard error from 10 batches."""
    from harmonicvesicle.measured.flicker import mobility

    mom = fixed_area_moments(kappa_kT, excess_area, l_max, odd_modes)
    parts = []
    for k in range(10):
        u2, p, deg = ray_samples(kappa_kT, excess_area, l_max, odd_modes, n // 10, seed * 10 + k)
        G, alpha = mobility(deg, viscosity_contrast), (deg - 1.0) * (deg + 2.0) / 2.0
        x = (u2 @ (G ** 2 * alpha ** 3)) / (2.0 * (u2 @ (G * alpha ** 2)) ** 2)
        parts.append(float(p @ x / p.sum()) / kappa_kT)
    return mom.mean_tension + float(np.mean(parts)), float(np.std(parts, ddof=1) / math.sqrt(len(parts)))


@dataclass
class FixedAreaFit:
    """kappa [kT] and the excess area Delta of the fixed-area law fitted to a spectrum (fit_flicker_fixed_area);
    the tension is the law's mean (the Lagrange multiplier's), with the saddle's beside it."""

    kappa_kT: float
    kappa_error: float
    excess_area: float
    excess_area_error: float
    mean_tension: float
    mean_tension_error: float
    saddle_tension: float
    covariance: np.ndarray               # of (kappa [kT], Delta)
    chi_square: float
    dof: int
    p_value: float
    l_max: int                           # the law's modes: l = 2..l_max, all m (odd_modes) or l + m even
    odd_modes: bool
    q: np.ndarray                        # the fitted q, the spectrum minus its floor, its error, the model
    measured: np.ndarray
    error: np.ndarray
    model: np.ndarray
    notes: list = field(default_factory=list)
    tension_covariance: np.ndarray = None   # of (kappa [kT], mean_tension)
    camera: Camera | None = None         # the model averaged over its exposure (None: instantaneous)

    @property
    def reduced_chi_square(self) -> float:
        return self.chi_square / self.dof if self.dof > 0 else math.nan

    def as_flicker_fit(self, q_max_requested: int) -> FlickerFit:
        """The fit in flicker's form (``harmonicvesicle flicker --modes-l-max``): sigma_bar is the law's mean tension,
        the covariance that of (kappa, mean tension); Delta and the saddle go into the notes, and with a camera the
        exposure correction (the notes and ``exposure_correction``)."""
        c = self.tension_covariance
        note = (f"fixed-area law of the modes l = 2..{self.l_max} ({'all m' if self.odd_modes else 'l + m even'}): "
                f"Delta = {self.excess_area:.6g} +- {self.excess_area_error:.2g}; sigma_bar is the law's mean tension "
                f"(kT d ln Z/d Delta; saddle {self.saddle_tension:.6g})")
        exposed = self.camera is not None and self.camera.exposure_s > 0
        how = (f"the model averaged over the exposure {self.camera.exposure_s:g} s: {FIXED_AREA_EXPOSURE_CORRECTION}"
               if exposed else "none")
        return FlickerFit(kappa_kT=self.kappa_kT, kappa_error=self.kappa_error, sigma_bar=self.mean_tension,
                          sigma_bar_error=self.mean_tension_error, covariance=c, chi_square=self.chi_square,
                          dof=self.dof, p_value=self.p_value, q=self.q, measured=self.measured, error=self.error,
                          model=self.model, l_max=self.l_max, q_max_requested=int(q_max_requested),
                          camera=self.camera, notes=[note, *([how] if exposed else []), *self.notes],
                          exposure_correction=FIXED_AREA_EXPOSURE_CORRECTION if exposed else "none")


def fixed_area_fitter(modes_l_max: int, odd_modes: bool = True):
    """A fit function for :func:`~harmonicvesicle.measured.flicker.flicker_input` (``--modes-l-max``): the
    fixed-area fit of the modes l = 2..modes_l_max on q_min .. min(q_max, modes_l_max), in flicker's form. With
    a camera (``--exposure``, ``--viscosity``) the law's model is averaged over the exposure
    (fit_flicker_fixed_area's ``camera``; flicker_input passes the camera to the fit function only, the spectrum is
    the measured one, so the correction is applied once)."""
    modes_per_degree(modes_l_max, odd_modes)

    def fit(spec, *, q_min, q_max, l_max, camera):
        return fit_flicker_fixed_area(spec, l_max=modes_l_max, q_min=q_min, q_max=min(q_max, modes_l_max),
                                      odd_modes=odd_modes, camera=camera).as_flicker_fit(q_max)
    return fit


def _start(q, y, w, l_max, odd_modes):
    """kappa, Delta to start from: for each kappa_hat Delta of a grid (the spectrum is (1/kappa_hat) G(kappa_hat
    Delta)) the best 1/kappa is linear (weighted least squares)."""
    best = None
    for kd in np.geomspace(0.05, 1e4, 60):
        g = fixed_area_spectrum(q, 1.0, kd, l_max, odd_modes)
        inv = float(np.sum(w * y * g) / np.sum(w * g * g))
        chi = float(np.sum(w * (y - inv * g) ** 2))
        if inv > 0 and (best is None or chi < best[0]):
            best = (chi, 1.0 / inv, kd * inv)
    return best[1], best[2]


def fit_flicker_fixed_area(spec: FlickerSpectrum, *, l_max: int, q_min: int = 2, q_max: int | None = None,
                           odd_modes: bool = True, camera: Camera | None = None) -> FixedAreaFit:
    """Fit kappa [kT] and Delta of the fixed-area law of the modes l = 2..l_max (all of them present: a
    simulation's truncation) to the spectrum minus its noise floor at the q of
    :func:`~harmonicvesicle.measured.flicker.fit_range` (q_max defaults to l_max), with fit_flicker's error model:
    weights 1/(standard error^2 + floor error^2), the standard error the measured relative error times the model,
    iterated from the data's weights; least squares on (ln kappa, ln Delta), covariance (J^T W J)^-1 at the optimum
    (not scaled by the reduced chi-square). The mean tension's error by the delta method (its gradient in
    (ln kappa, ln Delta) by central differences). ``camera``: the model averaged over its exposure
    (:func:`fixed_area_moments`, the spectrum's mean radius in the relaxation times); the mean tension is the law's,
    of the instantaneous shape."""
    from scipy.optimize import least_squares
    from scipy.stats import chi2

    q_max = int(l_max) if q_max is None else q_max
    modes_per_degree(l_max, odd_modes)
    if not (isinstance(q_max, (int, np.integer)) and q_max <= l_max):
        raise ParameterError("--q-max", q_max, f"an integer <= --modes-l-max = {l_max}")
    q = fit_range(spec, q_min, q_max)
    y = spec.variance[q] - spec.noise_floor[q]
    rel = spec.variance_error[q] / spec.variance[q]
    err = np.sqrt(spec.variance_error[q] ** 2 + spec.noise_floor_error[q] ** 2)
    k0, d0 = _start(q, y, 1.0 / err ** 2, l_max, odd_modes)

    def model(p):
        return fixed_area_spectrum(q, math.exp(p[0]), math.exp(p[1]), l_max, odd_modes, camera, spec.mean_radius_um)

    p = np.array([math.log(k0), math.log(d0)])
    for _ in range(3):          # data weights, then twice the model's (as fit_flicker)
        res = least_squares(lambda x: (model(x) - y) / err, p, xtol=1e-12, ftol=1e-12, gtol=1e-12)
        p = res.x
        err = np.sqrt((rel * model(p)) ** 2 + spec.noise_floor_error[q] ** 2)
    res = least_squares(lambda x: (model(x) - y) / err, p, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    J, p = res.jac, res.x
    singular = not np.linalg.cond(J.T @ J) < 1e14
    notes = ["the fit's curvature matrix is singular: kappa and Delta are not separately determined"] if singular else []
    cov_p = np.full((2, 2), np.nan) if singular else np.linalg.inv(J.T @ J)
    kappa, delta = math.exp(p[0]), math.exp(p[1])
    D = np.diag([kappa, delta])
    mom = fixed_area_moments(kappa, delta, l_max, odd_modes)
    h = 1e-5
    grad = np.array([(fixed_area_moments(math.exp(p[0] + h * e[0]), math.exp(p[1] + h * e[1]), l_max,
                                         odd_modes).mean_tension
                      - fixed_area_moments(math.exp(p[0] - h * e[0]), math.exp(p[1] - h * e[1]), l_max,
                                           odd_modes).mean_tension) / (2 * h) for e in np.eye(2)])
    chi = float(np.sum(res.fun ** 2))
    dof = q.size - 2
    cov = D @ cov_p @ D
    T = np.array([[kappa, 0.0], grad])                  # d(kappa, mean tension)/d(ln kappa, ln Delta)
    return FixedAreaFit(kappa_kT=kappa, kappa_error=float(math.sqrt(cov[0, 0])), excess_area=delta,
                        excess_area_error=float(math.sqrt(cov[1, 1])), mean_tension=mom.mean_tension,
                        mean_tension_error=float(math.sqrt(grad @ cov_p @ grad)), saddle_tension=mom.saddle_tension,
                        covariance=cov, chi_square=chi, dof=dof,
                        p_value=float(chi2.sf(chi, dof)) if dof > 0 else math.nan, q=q, measured=y, error=err,
                        model=model(p), l_max=int(l_max), odd_modes=bool(odd_modes), notes=notes,
                        tension_covariance=T @ cov_p @ T.T, camera=camera)
