"""Measured vesicles: flicker spectroscopy (bending rigidity and tension from the equatorial fluctuations).

Stage: measured. Owns the fluctuation spectrum of the equatorial contour about its time mean
(:func:`fluctuation_spectrum`, :func:`records_spectrum`), the model of that spectrum for a quasi-spherical
vesicle projected onto the equator (:func:`equatorial_weights`, :func:`model_spectrum`), the camera's
integration-time correction (:func:`exposure_factor`, :func:`relaxation_time`), the fit of kappa and sigma_bar
(:func:`fit_flicker`) and ``harmonicvesicle flicker`` (:func:`flicker_input`, the netCDF file). Imports errors,
observe (the equatorial factors), io (the atomic write) and the measured package's own modules.

Conventions (docs/flicker.md derives them):

* ``c_q(t) = (1/N) sum_j (r(phi_j, t)/R - 1) exp(-i q phi_j)``, two-sided (``r/R - 1 = sum_q c_q e^{i q phi}``,
  q from -inf to inf), r the radius about the contour's area centroid, R the mean radius over frames and angles;
  ``A_q = R |c_q|`` is the flow analysis's amplitude. The measured spectrum is ``<|c_q - <c_q>|^2>``.
* Model (the energy of docs/physics.md section 3, F = (kappa/2) sum (l-1)(l+2)[l(l+1) + sigma_bar] |u_lm|^2):
  ``<|u_lm|^2> = kT / (kappa (l-1)(l+2)(l(l+1) + sigma_bar))`` per real orthonormal mode, and
  ``<|c_q|^2> = sum_{l = q..l_max, l + q even} K_lq^2 <|u_lq|^2>``, ``K_lq = N_lq P_l^q(0)``.
* Exposure tau_e: each l term times ``2 (tau_l/tau_e)^2 (tau_e/tau_l - 1 + exp(-tau_e/tau_l))``,
  ``tau_l = eta R^3 / (kappa Gamma_l(lambda) (l-1)(l+2)(l(l+1) + sigma_bar))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.observe import equatorial_factor

BOLTZMANN_J_PER_K = 1.380649e-23
SOKAL_WINDOW = 5.0                   # the autocorrelation sum stops at the first lag W >= 5 tau_int(W)
FLOOR_FRACTION = 0.1                 # q is fitted only where the noise floor is below this part of the signal
FLOOR_RELATIVE_ERROR = {"predicted": 0.1, "estimated": 0.3, "none": 0.0}
SPECTRUM_Q_MAX = 64                  # the spectrum is kept up to this q (or N/2 - 1)


# ------------------------------------------------------------------ the measured spectrum
@dataclass
class FlickerSpectrum:
    """The fluctuation spectrum of the equatorial contour, per q = 0..q_hi (dimensionless, c_q units)."""

    q: np.ndarray
    variance: np.ndarray                 # <|c_q - <c_q>|^2>, the mean-subtraction bias corrected
    variance_error: np.ndarray           # its standard error from the independent samples
    autocorrelation_frames: np.ndarray   # integrated autocorrelation time of |c_q - <c_q>|^2 [frames]
    independent_samples: np.ndarray      # finite frames / tau_int
    mean_radius_um: float
    frames: int                          # finite frames used
    frame_interval_s: float
    noise_floor: np.ndarray = None       # variance of c_q from the contour noise (0 where unknown)
    noise_floor_error: np.ndarray = None
    noise_floor_kind: str = "none"       # "predicted" (pixel noise), "estimated" (spectrum), "none"
    blur_transfer: np.ndarray = None     # T_q the variance (and the floor) was divided by squared (1: none)
    radius_kind: str = "contour"         # what R normalises c_q: "contour" (its mean) or "membrane" (records_spectrum)
    contour_radius_um: float = math.nan  # the contour's mean radius where R is the membrane's

    def __post_init__(self):
        if self.noise_floor is None:
            self.noise_floor = np.zeros_like(self.variance)
        if self.noise_floor_error is None:
            self.noise_floor_error = np.zeros_like(self.variance)
        if self.blur_transfer is None:
            self.blur_transfer = np.ones_like(self.variance)


def fourier_coefficients(radius):
    """(c (frames, N//2 + 1) complex, R): ``c_q = (1/N) sum_j (r_j/R - 1) e^{-i q phi_j}`` of the radius rows
    (frames, N) sampled at phi_j = 2 pi j/N; R the mean of the finite rows; rows with a NaN give NaN."""
    r = np.atleast_2d(np.asarray(radius, dtype=np.float64))
    good = np.all(np.isfinite(r), axis=1)
    if good.sum() < 2:
        raise ParameterError("radius", int(good.sum()), "at least 2 frames with a finite contour")
    R = float(np.mean(r[good]))
    c = np.full((r.shape[0], r.shape[1] // 2 + 1), np.nan + 0j)
    c[good] = np.fft.rfft(r[good] / R - 1.0, axis=1) / r.shape[1]
    return c, R


def _masked_autocorrelation(x: np.ndarray) -> np.ndarray:
    """rho(k), k = 0..n-1, of a real series with NaN gaps: the mean product over the pairs both finite."""
    ok = np.isfinite(x)
    y = np.where(ok, x - np.mean(x[ok]), 0.0)
    m = ok.astype(np.float64)
    n = x.size
    size = 1 << (2 * n - 1).bit_length()
    fy, fm = np.fft.rfft(y, size), np.fft.rfft(m, size)
    num = np.fft.irfft(fy * fy.conj(), size)[:n]
    cnt = np.rint(np.fft.irfft(fm * fm.conj(), size)[:n])
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(cnt > 0, num / np.maximum(cnt, 1), 0.0)
    return g / g[0] if g[0] > 0 else np.zeros(n)


def integrated_autocorrelation(x, window: float = SOKAL_WINDOW) -> float:
    """tau_int = 1 + 2 sum_{k=1..W} rho(k) [samples] of a real series (NaN gaps allowed), W the first lag with
    W >= window tau_int(W) (Sokal's automatic window). 1 for independent samples; the variance of the mean of
    n samples is var(x) tau_int/n. Also accepts a 2-D array (series, time) of equally long series: their
    autocorrelations are averaged."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    rho = np.mean([_masked_autocorrelation(row) for row in x], axis=0)
    tau = 1.0 + 2.0 * np.cumsum(rho[1:])
    lags = np.arange(1, rho.size)
    stop = np.nonzero(lags >= window * tau)[0]
    return float(max(tau[stop[0]] if stop.size else tau[-1], 1e-3))


def fluctuation_spectrum(radius, frame_interval_s: float = 1.0, q_hi: int | None = None) -> FlickerSpectrum:
    """<|c_q - <c_q>|^2> and its standard error, q = 0..q_hi, from radius rows (frames, N) about the centroid.

    The standard error is sqrt(var(x) tau_x / n) with x = |c_q - <c_q>|^2, n the finite frames and tau_x its
    integrated autocorrelation time, measured (:func:`integrated_autocorrelation`). The time mean <c_q> takes
    out tau_c/n of the variance (tau_c the integrated autocorrelation of c_q itself); the result is divided
    by 1 - tau_c/n (n/(n - 1) for independent samples)."""
    c, R = fourier_coefficients(radius)
    good = np.all(np.isfinite(c), axis=1)
    n = int(good.sum())
    q_hi = min(c.shape[1] - 2, SPECTRUM_Q_MAX) if q_hi is None else int(q_hi)
    if not 2 <= q_hi <= c.shape[1] - 2:
        raise ParameterError("q_hi", q_hi, f"2 .. {c.shape[1] - 2} (N/2 - 1 for N = {radius.shape[-1]} angles)")
    q = np.arange(q_hi + 1)
    var, err, tau, nind = (np.zeros(q.size) for _ in range(4))
    for k in q[1:]:
        d = c[:, k] - np.mean(c[good, k])
        x = np.abs(d) ** 2
        tau_x = integrated_autocorrelation(x)
        tau_c = integrated_autocorrelation(np.stack([d.real, d.imag]))
        shrink = max(1.0 - tau_c / n, 0.5)
        var[k] = np.nanmean(x) / shrink
        err[k] = math.sqrt(np.nanvar(x) * tau_x / n) / shrink
        tau[k], nind[k] = tau_x, n / tau_x
    return FlickerSpectrum(q=q, variance=var, variance_error=err, autocorrelation_frames=tau,
                           independent_samples=nind, mean_radius_um=R, frames=n,
                           frame_interval_s=float(frame_interval_s))


def records_spectrum(rec, q_hi: int | None = None, noise_floor: str = "auto",
                     radius: str = "contour") -> FlickerSpectrum:
    """:func:`fluctuation_spectrum` of a :class:`~harmonicvesicle.measured.records.MeasuredRecords` (its finite
    frames) with the contour-noise floor in c_q units: ``noise_floor="auto"`` predicts it from the pixel noise and
    edge slope for frames (:func:`~harmonicvesicle.measured.noise.predicted_noise_floor`) and estimates it from
    the spectrum for contour files (:func:`~harmonicvesicle.measured.noise.estimate_noise_floor`); "none": 0.
    ``radius="membrane"`` (frames only) normalises c_q = r_q/R by the membrane's radius instead of the contour's
    mean (:func:`membrane_radius_um`): the variance, its error and the floor times (R_contour/R_membrane)^2."""
    from harmonicvesicle.measured.noise import contour_length_factor, estimate_noise_floor, predicted_noise_floor

    if radius not in ("contour", "membrane"):
        raise ParameterError("--radius", radius, "'contour' or 'membrane'")
    radius_rows = np.where(rec.missing[:, None], np.nan, rec.radius)
    spec = fluctuation_spectrum(radius_rows, rec.frame_interval_s, q_hi)
    kind = noise_floor
    if kind == "auto":
        kind = "predicted" if rec.kind == "frames" and rec.pixel_size_um else "estimated"
    R, q = spec.mean_radius_um, spec.q
    floor = np.zeros(q.size)
    if kind == "predicted":
        nz, sl = rec.noise[np.isfinite(rec.noise)], rec.slope[np.isfinite(rec.slope)]
        if nz.size and sl.size:
            good = np.all(np.isfinite(radius_rows), axis=1)
            floor = predicted_noise_floor(
                q, pixel_noise=float(np.median(nz)), edge_slope=float(np.mean(sl)),
                smoothing_px=float(rec.settings.get("smoothing_px", 1.0)), radius_px=R / rec.pixel_size_um,
                pixel_size_um=rec.pixel_size_um,
                length_factor=contour_length_factor(radius_rows[good], rec.pixel_size_um)) / R ** 2
        else:
            kind = "estimated"
    if kind == "estimated":
        b, _, _, _ = estimate_noise_floor(q[2:], spec.variance[2:])
        floor = np.full(q.size, b if math.isfinite(b) else 0.0)
    elif kind not in ("predicted", "none"):
        raise ParameterError("noise_floor", noise_floor, "'auto', 'predicted', 'estimated' or 'none'")
    floor[:2] = 0.0
    spec.noise_floor, spec.noise_floor_kind = floor, kind
    spec.noise_floor_error = FLOOR_RELATIVE_ERROR[kind] * floor
    _correct_blur(spec, rec)
    if radius == "membrane":
        Rm = membrane_radius_um(rec, R)
        f = (R / Rm) ** 2
        spec.variance, spec.variance_error = spec.variance * f, spec.variance_error * f
        spec.noise_floor, spec.noise_floor_error = spec.noise_floor * f, spec.noise_floor_error * f
        spec.mean_radius_um, spec.contour_radius_um, spec.radius_kind = Rm, R, "membrane"
    return spec


def membrane_radius_um(rec, contour_radius_um: float) -> float:
    """The membrane's mean radius [um] of frames: the contour's (the half-contrast level set of the smoothed field)
    plus the edge fit's step offset (``edge_step_offset_px``: where the fitted step lies outside the contour in the
    unsmoothed field) plus s^2/(2R), s the fitted edge width (the step of the unsmoothed field is that much inside
    the membrane: a curved edge's blur, :mod:`harmonicvesicle.measured.blur`). Right where the membrane is the step
    of the fitted profile (a dark interior, as ``render`` and the drawn frames are); for a real phase-contrast image
    the membrane's place in the profile is not known. A one-line error for a contour file or without the fit."""
    px = rec.pixel_size_um
    off = rec.psf.get("edge_step_offset_px", math.nan) if rec.kind == "frames" else math.nan
    s = rec.psf.get("edge_sigma_px", math.nan) if rec.kind == "frames" else math.nan
    if not (px and math.isfinite(off) and math.isfinite(s)):
        raise ParameterError("--radius", "membrane", None,
                             "--radius membrane needs frames whose edge profile was fitted (the step offset); "
                             "a contour file has none")
    R_px = contour_radius_um / px
    return contour_radius_um + (off + s * s / (2.0 * R_px)) * px


def _correct_blur(spec: FlickerSpectrum, rec) -> None:
    """Frames whose PSF is known (fitted to the edge profile or given, ``rec.psf``): the variance, its error and the
    noise floor divided by T_q^2 (:func:`harmonicvesicle.measured.blur.blur_transfer`, the PSF and the analysis's
    smoothing); the pixel noise is not blurred by the optics, so the floor divides with the spectrum."""
    from harmonicvesicle.measured.blur import blur_transfer

    psf = rec.psf.get("sigma_px", math.nan) if rec.kind == "frames" else math.nan
    if not (math.isfinite(psf) and rec.pixel_size_um):
        return
    s = math.hypot(psf, float(rec.settings.get("smoothing_px", 1.0)))
    T2 = blur_transfer(spec.q, spec.mean_radius_um / rec.pixel_size_um, s) ** 2
    spec.variance, spec.variance_error = spec.variance / T2, spec.variance_error / T2
    spec.noise_floor, spec.noise_floor_error = spec.noise_floor / T2, spec.noise_floor_error / T2
    spec.blur_transfer = np.sqrt(T2)


# ------------------------------------------------------------------ the model
def equatorial_weights(q: int, l_max: int):
    """(l, K_lq^2) for l = q..l_max with l + q even: <|c_q|^2> = sum_l K_lq^2 <|u_l|^2> for independent real
    orthonormal modes of equal variance within a degree (the two real modes (l, q), (l, -q) give the complex
    c_lq = (a_lq - i a_l,-q)/sqrt2 with <|c_lq|^2> = <a_lq^2>, and r_q/r0 = sum_l K_lq c_lq)."""
    l = np.arange(int(q), int(l_max) + 1)
    l = l[(l + int(q)) % 2 == 0]
    return l, np.array([equatorial_factor(int(x), int(q)) ** 2 for x in l])


def mode_variance(l, kappa_kT: float, sigma_bar: float):
    """<|u_lm|^2> = kT / (kappa (l-1)(l+2)(l(l+1) + sigma_bar)) (kappa in kT)."""
    l = np.asarray(l, dtype=np.float64)
    return 1.0 / (kappa_kT * (l - 1.0) * (l + 2.0) * (l * (l + 1.0) + sigma_bar))


def mobility(l, viscosity_contrast: float):
    """Gamma_l(lambda) = l(l+1) / (lambda (2 l^3 + 3 l^2 - 5) + 2 l^3 + 3 l^2 + 4) (docs/physics.md section 3)."""
    l = np.asarray(l, dtype=np.float64)
    return l * (l + 1.0) / (viscosity_contrast * (2 * l ** 3 + 3 * l ** 2 - 5) + 2 * l ** 3 + 3 * l ** 2 + 4)


@dataclass(frozen=True)
class Camera:
    """What the integration-time correction needs: the exposure [s] and the medium (viscosity [mPa s], contrast
    lambda, temperature [K]); the radius comes from the spectrum."""

    exposure_s: float
    viscosity_mPa_s: float
    viscosity_contrast: float = 1.0
    temperature_K: float = 295.0


def relaxation_time(l, kappa_kT: float, sigma_bar: float, radius_um: float, camera: Camera):
    """tau_l [s] = eta R^3 / (kappa Gamma_l(lambda) (l-1)(l+2)(l(l+1) + sigma_bar)): the leading-order rate of
    mode l (mobility times the energy's stiffness, with the tension)."""
    l = np.asarray(l, dtype=np.float64)
    kappa_J = kappa_kT * BOLTZMANN_J_PER_K * camera.temperature_K
    t_kappa = camera.viscosity_mPa_s * 1e-3 * (radius_um * 1e-6) ** 3 / kappa_J
    return t_kappa / (mobility(l, camera.viscosity_contrast) * (l - 1.0) * (l + 2.0) * (l * (l + 1.0) + sigma_bar))


def exposure_factor(exposure_s, tau_s):
    """Variance of an exponentially correlated variable averaged over the exposure, per its variance:
    2 (tau/tau_e)^2 (tau_e/tau - 1 + exp(-tau_e/tau)); 1 at tau_e = 0, 2 tau/tau_e for tau_e >> tau. Complex tau
    (the fixed-area law's tension integral) gives the function's analytic continuation."""
    kind = np.complex128 if np.iscomplexobj(tau_s) else np.float64
    x = np.asarray(exposure_s, dtype=np.float64) / np.asarray(tau_s, dtype=kind)
    small = np.abs(x) < 1e-4
    xs = np.where(small, 1.0, x)
    exact = 2.0 * (np.expm1(-xs) + xs) / xs ** 2
    return np.where(small, 1.0 - x / 3.0 + x ** 2 / 12.0, exact)


def model_spectrum(q, kappa_kT: float, sigma_bar: float, l_max: int, camera: Camera | None = None,
                   radius_um: float | None = None):
    """<|c_q|^2> of the model at each q (>= 2): sum over l = q..l_max of K_lq^2 <|u_l|^2>, each term times the
    exposure factor of tau_l when ``camera`` is given (then ``radius_um`` is needed)."""
    out = []
    for k in np.atleast_1d(q):
        l, w = equatorial_weights(int(k), l_max)
        term = w * mode_variance(l, kappa_kT, sigma_bar)
        if camera is not None and camera.exposure_s > 0:
            term = term * exposure_factor(camera.exposure_s, relaxation_time(l, kappa_kT, sigma_bar, radius_um,
                                                                            camera))
        out.append(term.sum())
    return np.array(out)


# ------------------------------------------------------------------ the fit
GAUSSIAN_EXPOSURE_CORRECTION = ("Gaussian law of one tension: each l term of the projected sum times "
                                "E(tau_e/tau_l) = 2 (x - 1 + exp(-x))/x^2, x = tau_e/tau_l, tau_l at the fitted "
                                "kappa and sigma_bar")


@dataclass
class FlickerFit:
    """kappa [kT] and sigma_bar = sigma R^2/kappa by weighted least squares on q_min..q_max (see fit_flicker)."""

    kappa_kT: float
    kappa_error: float
    sigma_bar: float
    sigma_bar_error: float
    covariance: np.ndarray
    chi_square: float
    dof: int
    p_value: float
    q: np.ndarray
    measured: np.ndarray
    error: np.ndarray
    model: np.ndarray
    l_max: int
    q_max_requested: int
    camera: Camera | None = None
    notes: list = field(default_factory=list)
    exposure_correction: str = "none"     # how the model was averaged over the camera's exposure (the file's attribute)

    @property
    def reduced_chi_square(self) -> float:
        return self.chi_square / self.dof if self.dof > 0 else math.nan

    @property
    def correlation(self) -> float:
        return float(self.covariance[0, 1] / math.sqrt(self.covariance[0, 0] * self.covariance[1, 1]))


def fit_range(spec: FlickerSpectrum, q_min: int, q_max: int) -> np.ndarray:
    """q_min .. the last q <= q_max before the first q where the noise floor reaches FLOOR_FRACTION of the signal
    (or the signal is not positive): the q the fit uses."""
    if not (isinstance(q_min, (int, np.integer)) and q_min >= 2):
        raise ParameterError("--q-min", q_min, "an integer >= 2")
    top = int(spec.q[-1])
    if not (isinstance(q_max, (int, np.integer)) and q_min + 1 <= q_max <= top):
        raise ParameterError("--q-max", q_max, f"an integer {q_min + 1} .. {top} (--q-min + 1 .. the spectrum's q)")
    q = []
    for k in range(q_min, q_max + 1):
        if not (spec.variance[k] > 0 and spec.noise_floor[k] <= FLOOR_FRACTION * spec.variance[k]):
            break
        q.append(k)
    if len(q) < 3:
        raise ParameterError("--q-min", q_min, None,
                             f"fewer than 3 modes from q = {q_min} lie above the noise floor ({spec.noise_floor_kind}"
                             f" floor above {FLOOR_FRACTION:g} of the signal from q = {q_min + len(q)}): lower --q-min")
    return np.array(q)


def _start(q, y, w, l_max):
    """kappa, sigma_bar to start from: for each sigma_bar of a grid the best 1/kappa is linear (weighted LS)."""
    best = None
    for sb in np.concatenate([np.linspace(-5.9, 10, 33), np.geomspace(11, 1e5, 40)]):
        g = model_spectrum(q, 1.0, sb, l_max)
        inv = float(np.sum(w * y * g) / np.sum(w * g * g))
        if inv <= 0:
            continue
        chi = float(np.sum(w * (y - inv * g) ** 2))
        if best is None or chi < best[0]:
            best = (chi, 1.0 / inv, sb)
    return best[1], best[2]


def fit_flicker(spec: FlickerSpectrum, *, q_min: int = 5, q_max: int = 20, l_max: int = 100,
                camera: Camera | None = None) -> FlickerFit:
    """Fit kappa [kT] and sigma_bar to the spectrum minus its noise floor at the q of :func:`fit_range`, weighted
    by 1/(standard error^2 + floor error^2), the standard error the measured relative error times the model (the
    data's own value would give low points more weight: +0.34 standard errors of kappa over 30 samples of 600
    frames, see docs/flicker.md), iterated twice from data weights: least squares on (ln kappa, sigma_bar), covariance (J^T W J)^-1 at
    the optimum (not scaled by the reduced chi-square, which is returned with its p-value), the model summed
    over l <= l_max with the exposure correction of ``camera``. sigma_bar > -6 (mode l = 2 stable)."""
    from scipy.optimize import least_squares
    from scipy.stats import chi2

    if not (isinstance(l_max, (int, np.integer)) and l_max >= q_max):
        raise ParameterError("--l-max", l_max, f"an integer >= --q-max = {q_max}")
    q = fit_range(spec, q_min, q_max)
    y = spec.variance[q] - spec.noise_floor[q]
    err = np.sqrt(spec.variance_error[q] ** 2 + spec.noise_floor_error[q] ** 2)
    R = spec.mean_radius_um
    k0, sb0 = _start(q, y, 1.0 / err ** 2, l_max)

    def resid(p):
        return (model_spectrum(q, math.exp(p[0]), p[1], l_max, camera, R) - y) / err

    lo = -6.0 + 1e-9
    rel = spec.variance_error[q] / spec.variance[q]
    p0 = [math.log(k0), max(sb0, lo + 1e-6)]
    for _ in range(2):          # weights from the data, then from the model (a data weight favours low values)
        res = least_squares(resid, p0, bounds=([-np.inf, lo], [np.inf, np.inf]), x_scale=[1.0, max(1.0, abs(sb0))],
                            xtol=1e-12, ftol=1e-12, gtol=1e-12)
        p0 = res.x
        err = np.sqrt((rel * model_spectrum(q, math.exp(p0[0]), p0[1], l_max, camera, R)) ** 2
                      + spec.noise_floor_error[q] ** 2)
    res = least_squares(resid, p0, bounds=([-np.inf, lo], [np.inf, np.inf]), x_scale=[1.0, max(1.0, abs(sb0))],
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    J = res.jac
    kappa = math.exp(res.x[0])
    notes = []
    try:
        cov_p = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov_p = np.full((2, 2), np.nan)
        notes.append("the fit's curvature matrix is singular: kappa and sigma_bar are not separately determined")
    D = np.diag([kappa, 1.0])                       # d(kappa)/d(ln kappa) = kappa
    cov = D @ cov_p @ D
    chi = float(np.sum(res.fun ** 2))
    dof = q.size - 2
    pval = float(chi2.sf(chi, dof)) if dof > 0 else math.nan
    return FlickerFit(kappa_kT=kappa, kappa_error=float(math.sqrt(cov[0, 0])), sigma_bar=float(res.x[1]),
                      sigma_bar_error=float(math.sqrt(cov[1, 1])), covariance=cov, chi_square=chi, dof=dof,
                      p_value=pval, q=q, measured=y, error=err, model=model_spectrum(q, kappa, res.x[1], l_max,
                                                                                       camera, R),
                      l_max=int(l_max), q_max_requested=int(q_max), camera=camera, notes=notes,
                      exposure_correction=(GAUSSIAN_EXPOSURE_CORRECTION if camera is not None and camera.exposure_s > 0
                                           else "none"))


# ------------------------------------------------------------------ harmonicvesicle flicker
def _check_inputs(q_min, q_max, l_max, camera: Camera | None, frame_interval_s):
    """The command's numbers, before anything is read (one-line ParameterError naming the option)."""
    if not (isinstance(q_min, int) and q_min >= 2):
        raise ParameterError("--q-min", q_min, "an integer >= 2")
    if not (isinstance(q_max, int) and q_min + 2 <= q_max <= SPECTRUM_Q_MAX):
        raise ParameterError("--q-max", q_max, f"an integer --q-min + 2 .. {SPECTRUM_Q_MAX}")
    if not (isinstance(l_max, int) and q_max <= l_max <= 2000):
        raise ParameterError("--l-max", l_max, "an integer --q-max .. 2000")
    if camera is None:
        return
    for name, value, lo in (("--exposure", camera.exposure_s, 0.0), ("--viscosity", camera.viscosity_mPa_s, None),
                            ("--viscosity-contrast", camera.viscosity_contrast, None),
                            ("--temperature", camera.temperature_K, None)):
        ok = value is not None and math.isfinite(value) and (value >= lo if lo is not None else value > 0)
        if not ok:
            raise ParameterError(name, value, "a number >= 0 [s]" if lo is not None else "a number > 0")
    if frame_interval_s is not None and camera.exposure_s > frame_interval_s:
        raise ParameterError("--exposure", camera.exposure_s, f"0 .. the frame interval {frame_interval_s:g} s")


def _read_records(p: Path, pixel_size_um, frame_interval_s):
    """Frames or a contour file -> MeasuredRecords, as ``harmonicvesicle analyse`` reads them."""
    import warnings

    from harmonicvesicle.measured.contours import analyse_contours
    from harmonicvesicle.measured.frames import analyse_frames
    from harmonicvesicle.measured.settings import DetectionSettings
    from harmonicvesicle.measured.sources import open_frames

    settings = DetectionSettings()
    if p.is_file() and p.suffix.lower() in (".csv", ".txt", ".nc", ".nc4", ".cdf", ".netcdf"):
        return analyse_contours(p, pixel_size_um=pixel_size_um, frame_interval_s=frame_interval_s,
                                n_phi=settings.n_phi)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyse_frames(open_frames(p), pixel_size_um=pixel_size_um, frame_interval_s=frame_interval_s,
                              settings=settings)


def flicker_dataset(spec: FlickerSpectrum, fit: FlickerFit, *, source: str = "", temperature_K: float = 295.0,
                    q_min: int = 5):
    """The spectrum, the fit, its uncertainties and the inputs as an xarray Dataset (CF-1.10 units)."""
    import xarray as xr

    from harmonicvesicle import __version__

    R = spec.mean_radius_um
    kT = BOLTZMANN_J_PER_K * temperature_K
    cam = fit.camera
    sigma = fit.sigma_bar * fit.kappa_kT * kT / (R * 1e-6) ** 2
    sigma_err = abs(sigma) * math.hypot(fit.kappa_error / fit.kappa_kT,
                                        fit.sigma_bar_error / fit.sigma_bar) if fit.sigma_bar else math.nan

    def v(dims, values, units, long_name, **more):
        return xr.Variable(dims, values, {"units": units, "long_name": long_name, **more})

    cq = "c_q = (1/N) sum_j (r(phi_j)/R - 1) exp(-i q phi_j), two-sided, r about the area centroid"
    ds = xr.Dataset({
        "flicker_variance": v("q", spec.variance, "1", "variance of c_q about its time mean, <|c_q - <c_q>|^2>",
                              comment=cq + "; corrected for the time mean's share (divided by 1 - tau_c/n)"),
        "flicker_variance_error": v("q", spec.variance_error, "1", "standard error of flicker_variance",
                                    comment="sqrt(var(x) tau_int/n), x = |c_q - <c_q>|^2"),
        "autocorrelation_time": v("q", spec.autocorrelation_frames, "1",
                                  "integrated autocorrelation time of |c_q - <c_q>|^2 in frames"),
        "independent_samples": v("q", spec.independent_samples, "1", "finite frames / autocorrelation_time"),
        "noise_floor": v("q", spec.noise_floor, "1", "contour-noise variance of c_q",
                         comment=f"{spec.noise_floor_kind}; subtracted before the fit"),
        "noise_floor_error": v("q", spec.noise_floor_error, "1", "uncertainty of noise_floor"),
        "blur_transfer": v("q", spec.blur_transfer, "1", "T_q = I_q(z)/I_1(z) of the blur (PSF and smoothing): "
                           "flicker_variance and noise_floor are divided by T_q^2 (1: not corrected)"),
        "fit_measured": v("q_fit", fit.measured, "1", "fitted spectrum: flicker_variance - noise_floor"),
        "fit_error": v("q_fit", fit.error, "1", "weight of the fit: the combined standard error"),
        "fit_model": v("q_fit", fit.model, "1", "the fitted model spectrum",
                       comment="sum over l = q..l_max (l + q even) of K_lq^2 <|u_l|^2> times the exposure factor"),
        "kappa": v((), fit.kappa_kT, "1", "bending rigidity in units of kT"),
        "kappa_error": v((), fit.kappa_error, "1", "standard error of kappa, in units of kT"),
        "kappa_J": v((), fit.kappa_kT * kT, "J", "bending rigidity"),
        "sigma_bar": v((), fit.sigma_bar, "1", "reduced tension sigma R^2 / kappa"),
        "sigma_bar_error": v((), fit.sigma_bar_error, "1", "standard error of sigma_bar"),
        "tension": v((), sigma, "N m-1", "membrane tension sigma = sigma_bar kappa / R^2"),
        "tension_error": v((), sigma_err, "N m-1", "standard error of tension (correlation neglected)"),
        "fit_covariance": v(("parameter", "parameter2"), fit.covariance, "1",
                            "covariance of (kappa [kT], sigma_bar)"),
        "chi_square": v((), fit.chi_square, "1", "chi-square of the fit"),
        "reduced_chi_square": v((), fit.reduced_chi_square, "1", "chi-square per degree of freedom"),
        "p_value": v((), fit.p_value, "1", "probability of a larger chi-square if the model holds"),
        "mean_radius": v((), R, "um", ("mean radius R of the contour over frames and angles" if
                                        spec.radius_kind == "contour" else "the membrane's mean radius R: the "
                                        "contour's plus the edge fit's step offset and s^2/(2R)")),
    }, coords={"q": v("q", spec.q, "1", "contour harmonic"),
               "q_fit": v("q_fit", fit.q, "1", "contour harmonics of the fit"),
               "parameter": v("parameter", np.array(["kappa", "sigma_bar"]), "1", "fitted parameter"),
               "parameter2": v("parameter2", np.array(["kappa", "sigma_bar"]), "1", "fitted parameter")})
    ds.attrs.update({
        "Conventions": "CF-1.10", "source": "harmonicvesicle flicker", "harmonicvesicle_version": __version__,
        "input": source, "frames": int(spec.frames), "frame_interval_s": spec.frame_interval_s,
        "exposure_s": cam.exposure_s if cam else 0.0, "exposure_corrected": int(bool(cam and cam.exposure_s > 0)),
        "exposure_correction": fit.exposure_correction if cam and cam.exposure_s > 0 else "none",
        "temperature_K": temperature_K, "viscosity_mPa_s": cam.viscosity_mPa_s if cam else math.nan,
        "viscosity_contrast": cam.viscosity_contrast if cam else math.nan,
        "q_min": int(q_min), "q_max_requested": fit.q_max_requested, "q_max_fitted": int(fit.q[-1]),
        "l_max": fit.l_max, "noise_floor_kind": spec.noise_floor_kind,
        "blur_corrected": int(bool(np.any(spec.blur_transfer != 1.0))), "radius_normalisation": spec.radius_kind,
        "notes": "; ".join(fit.notes)})
    if spec.radius_kind == "membrane":
        ds.attrs["contour_mean_radius_um"] = spec.contour_radius_um
    return ds


def flicker_input(path, out_path, *, pixel_size_um=None, frame_interval_s=None, exposure_s: float = 0.0,
                  temperature_K: float = 295.0, viscosity_mPa_s=None, viscosity_contrast: float = 1.0,
                  q_min: int = 5, q_max: int = 20, l_max: int = 100, overwrite: bool = False, fit_function=None,
                  radius: str = "contour"):
    """``harmonicvesicle flicker``: frames or a contour file -> the spectrum and the fit, written atomically to
    ``out_path`` (an existing file only with ``overwrite``, replaced once the new one is complete). Returns
    (path, spectrum, fit). ``fit_function`` (called as :func:`fit_flicker` is; default fit_flicker) replaces the
    model, e.g. the fixed-area law of ``--modes-l-max`` (flicker_fixed_area.fixed_area_fitter). ``radius``: what
    normalises c_q (:func:`records_spectrum`: "contour", the default, or "membrane")."""
    import os

    from harmonicvesicle.io import atomic_write

    out = Path(out_path)
    if out.exists() and not overwrite:
        raise ParameterError("-o", str(out), None, f"{out} exists; pass --overwrite to replace it")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir() or not os.access(parent, os.W_OK) or out.is_dir():
        raise ParameterError("-o", str(out), None, f"cannot write {out}: not a writable file path")
    camera = None
    if exposure_s:
        if viscosity_mPa_s is None:
            raise ParameterError("--viscosity", None, None, "--exposure needs --viscosity (outer medium, mPa s)")
        camera = Camera(float(exposure_s), float(viscosity_mPa_s), float(viscosity_contrast), float(temperature_K))
    _check_inputs(q_min, q_max, l_max, camera, frame_interval_s)
    if radius not in ("contour", "membrane"):
        raise ParameterError("--radius", radius, "'contour' or 'membrane'")
    if not (temperature_K is not None and math.isfinite(temperature_K) and temperature_K > 0):
        raise ParameterError("--temperature", temperature_K, "a temperature in K > 0")
    p = Path(path)
    if not p.exists():
        raise ParameterError("INPUT", str(p), None, f"no such file or folder: {p}")
    rec = _read_records(p, pixel_size_um, frame_interval_s)
    _check_inputs(q_min, q_max, l_max, camera, rec.frame_interval_s)
    spec = records_spectrum(rec, q_hi=min(SPECTRUM_Q_MAX, rec.radius.shape[1] // 2 - 1), radius=radius)
    fit = (fit_function or fit_flicker)(spec, q_min=q_min, q_max=q_max, l_max=l_max, camera=camera)
    ds = flicker_dataset(spec, fit, source=p.name, temperature_K=float(temperature_K), q_min=q_min)
    atomic_write(out, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    return out, spec, fit
