"""``render``'s 2-D point-spread function (harmonicvesicle.plots.render: the object, step and halo as a function of the
distance to the contour, convolved with a 2-D Gaussian of ``blur_px`` over the plane).

Oracles, none of them the renderer's own construction:

* a straight edge: the 1-D profile ``edge_profile`` (the step and the halo blurred by s across the edge, in closed
  form);
* a disc: the 2-D convolution of the same radial object by a radial integral, u(r) = int O(rho) (rho/s^2)
  exp(-(r^2 + rho^2)/(2 s^2)) I_0(r rho/s^2) d rho (quadrature to 1e-12, split at the step and the halo's crest);
* a perturbed circle r = R (1 + eps cos q phi): the first-order transfer of the same object's harmonic q through a
  2-D Gaussian of s, evaluated at the level set r* the contour detection finds: the delta layer of the step c and the
  halo's derivative, each ring blurred by exp(-(r*^2 + rho^2)/(2 s^2)) I_q(r* rho/s^2) rho/s^2, against the same
  integral at q = 1 (the translation, T_1 = 1).

Error budget of the frames (noise 0): the 16-bit rounding, at most 0.5 count of I0 (1 + g x/L) per pixel; the
renderer's own error, below 1e-5 of the background (the aliasing of its supersampled grid below exp(-12) of the
contrast and halo, 4.3e-6; the kernel cut at 5 sd, 1.1e-6; the sub-pixel pre-blur's third order in s0 k, measured
3.2e-6 at R = 8 px, 3.5e-7 from 20 px on).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.optimize import brentq
from scipy.special import i0e, ive

from harmonicvesicle.measured.blur import blur_transfer
from harmonicvesicle.measured.detection import detect_contour
from harmonicvesicle.measured.records import polar_radius
from harmonicvesicle.plots.render import BACKGROUND_COUNTS, RenderSettings, edge_profile, render_contours

PX = 0.2
RENDER_ERROR = 1e-5            # the renderer's own error bound (module docstring)
SMOOTHING_PX = 1.0             # the contour detection's Gaussian smoothing (DetectionSettings)


def _relative(frame, st: RenderSettings):
    """(P = frame / (I0 (1 + g x/L)) - 1, the rounding's bound on it) per pixel."""
    n = st.size_px
    c = (np.arange(n) + 0.5 - n / 2.0) * PX
    illum = 1.0 + st.illumination * np.broadcast_to(c[None, :], (n, n)) / (n * PX)
    return frame.astype(float) / (BACKGROUND_COUNTS * illum) - 1.0, 0.5 / (BACKGROUND_COUNTS * illum)


def _pixel_radius(st: RenderSettings, centre_um):
    """The distance [px] of every pixel centre from the contour's centre (the frame centre + centre_um)."""
    n = st.size_px
    c = (np.arange(n) + 0.5 - n / 2.0) * PX
    return np.hypot(c[None, :] - centre_um[0], -c[:, None] - centre_um[1]) / PX


def _object(rho, R, st: RenderSettings):
    """The radial object: -contrast inside R, the halo ring at R + halo_offset outside (px)."""
    return (-st.contrast if rho < R else 0.0) + st.halo * math.exp(
        -0.5 * ((rho - R - st.halo_offset_px) / st.halo_width_px) ** 2)


def _disc_blurred(r, R, st: RenderSettings):
    """The 2-D Gaussian convolution (sd blur_px) of the radial object at radius r [px]: the radial integral."""
    s = st.blur_px

    def f(rho):
        return _object(rho, R, st) * rho / s ** 2 * math.exp(-(r - rho) ** 2 / (2 * s * s)) * i0e(r * rho / s ** 2)

    hi = r + 12 * s
    cuts = [0.0] + sorted(x for x in (r - 12 * s, R, R + st.halo_offset_px) if 0.0 < x < hi) + [hi]
    return sum(integrate.quad(f, a, b, epsabs=1e-13, epsrel=1e-12, limit=200)[0] for a, b in zip(cuts[:-1], cuts[1:]))


@pytest.mark.parametrize("blur", [0.3, 1.0, 1.5, 2.5, 5.0])
def test_a_straight_edge_has_the_one_dimensional_profile(blur):
    """A circle of 1e5 px (its centre far outside the frame; the edge near the frame centre, at two sub-pixel
    positions) with an illumination gradient: every pixel is edge_profile(d + s^2/(2R)) (the curvature's first
    order, 1e-5 px) within the rounding plus 1e-5 (module docstring). Measured: at most 2.6e-5 against bounds of
    2.8e-5 + 1e-5; the unrounded profile within 2e-7."""
    st = RenderSettings(size_px=64, pixel_size_um=PX, noise=0.0, blur_px=blur, illumination=0.2)
    R = 1e5
    for offset in (0.037, -0.3):
        centre = (-(R * PX + offset * PX), 0.0)
        P, rounding = _relative(render_contours(np.full(512, R * PX), st, centre_um=centre), st)
        d = _pixel_radius(st, centre) - R
        err = np.abs(P - edge_profile(d + blur ** 2 / (2 * R), st))
        print(f"blur {blur}, edge at {offset:+.3f} px: max |P - edge_profile| {err.max():.2e}")
        assert np.all(err <= rounding + RENDER_ERROR)


@pytest.mark.parametrize("blur,R", [(1.0, 8.0), (1.5, 8.0), (1.5, 20.0), (1.5, 40.0), (2.5, 20.0)])
def test_a_disc_is_the_two_dimensional_convolution_and_its_edge_moves_inward_by_the_curvature_term(blur, R):
    """A disc of R px (centred off the pixel grid): every 5th pixel within 4 s + 4 px of the edge is the radial
    integral's 2-D convolution within the rounding plus 1e-5, so the frame's half-contrast radius is the
    convolution's within (that bound)/slope. The convolution's half-contrast radius lies inside the 1-D profile's
    (R + d0, d0 the root of edge_profile = -c/2) by the curvature term s^2/(2R), to within its second order
    s^2 (|d0| + s)/R^2 (the level set's radius differs from R by d0; the Rice expansion's next term is s^4/R^3).
    A blur along the normal (the 1-D profile of the distance) would not move it at all. Measured: the frame within
    2.7e-5 of the convolution; the shift 0.0657 (s^2/(2R) 0.0625) at s 1, R 8; 0.1523 (0.1406), 0.0578 (0.0563),
    0.0285 (0.0281) at s 1.5, R 8, 20, 40; 0.1639 (0.1562) at s 2.5, R 20."""
    st = RenderSettings(size_px=2 * int(R + 4 * blur + 8), pixel_size_um=PX, noise=0.0, blur_px=blur,
                        illumination=0.0)
    centre = (0.031, -0.017)
    P, rounding = _relative(render_contours(np.full(512, R * PX), st, centre_um=centre), st)
    rho = _pixel_radius(st, centre)
    idx = np.flatnonzero((np.abs(rho - R) < 4 * blur + 4).ravel())[::5]
    U = np.array([_disc_blurred(rho.ravel()[i], R, st) for i in idx])
    err = np.abs(P.ravel()[idx] - U)
    level = -st.contrast / 2
    r_half = brentq(lambda r: _disc_blurred(r, R, st) - level, R - 3 * blur - 2, R + 2)
    slope = (_disc_blurred(r_half + 1e-4, R, st) - _disc_blurred(r_half - 1e-4, R, st)) / 2e-4
    d0 = brentq(lambda x: edge_profile(x, st) - level, -5.0, 5.0)
    shift = R + d0 - r_half
    print(f"blur {blur}, R {R}: max |frame - 2-D convolution| {err.max():.2e} ({idx.size} px; the half-contrast "
          f"radius to {(rounding.max() + RENDER_ERROR) / slope:.1e} px); half-contrast radius {r_half:.4f}, 1-D "
          f"{R + d0:.4f}: inward by {shift:.4f}, s^2/(2R) {blur ** 2 / (2 * R):.4f}")
    assert np.all(err <= rounding.ravel()[idx] + RENDER_ERROR)
    assert abs(shift - blur ** 2 / (2 * R)) <= blur ** 2 * (abs(d0) + blur) / R ** 2


def _first_order_transfer(q, R, r_star, s, st: RenderSettings):
    """The first-order transfer of harmonic q of the step + halo object (module docstring) blurred by s, at r*."""
    def ring(n, rho):
        return rho * math.exp(-(r_star - rho) ** 2 / (2 * s * s)) * ive(n, r_star * rho / s ** 2)

    def response(n):
        c0 = R + st.halo_offset_px
        halo = integrate.quad(lambda rho: -st.halo * (rho - c0) / st.halo_width_px ** 2
                              * math.exp(-0.5 * ((rho - c0) / st.halo_width_px) ** 2) * ring(n, rho),
                              max(0.0, c0 - 12 * st.halo_width_px), c0 + 12 * st.halo_width_px,
                              epsabs=1e-14, epsrel=1e-12, limit=200)[0]
        return st.contrast * ring(n, R) + halo

    return response(q) / response(1)


def _harmonic_ratio(R, q, a_px, st: RenderSettings, frames: int, rng):
    """(|r_q| measured / a/2 per frame, mean radius [px]) of the detected contours of r = R + a cos q(phi - phi_0)
    at random phases and sub-pixel centres (the project's detection: smoothing 1 px, half contrast, the radius
    about the centroid at 256 angles)."""
    phi = 2 * np.pi * np.arange(1024) / 1024
    out, radii = [], []
    for _ in range(frames):
        ph0 = rng.uniform(0.0, 2 * np.pi)
        centre = tuple(rng.uniform(-0.5, 0.5, 2) * PX)
        det = detect_contour(render_contours((R + a_px * np.cos(q * (phi - ph0))) * PX, st, centre_um=centre))
        xy = np.stack([det.contour[:, 1] * PX, -det.contour[:, 0] * PX], axis=1)
        rad, _ = polar_radius(xy, 256)
        out.append(2 * abs(np.fft.rfft(rad)[q] / rad.size) / (a_px * PX))
        radii.append(float(np.mean(rad)) / PX)
    return np.array(out), float(np.mean(radii))


@pytest.mark.parametrize("R", [30.0, 49.0])
def test_the_contour_harmonics_of_rendered_frames_are_shrunk_by_the_analysis_transfer(R):
    """r = R + a cos q(phi - phi_0) drawn (blur 1.5 px, halo, illumination, noise 0; 6 frames at random phases and
    centres) and detected; the measured |r_q| over a/2 at a = 0.5 and 1 px, extrapolated to a -> 0 in a^2 (the
    blur's third order in the deformation, (s^2/2) q^2 (a q/R)^2/R^2, raises it by up to 1e-3 at a = 1 px), is the
    first-order transfer of the object through the 2-D Gaussian of s = hypot(1.5, 1 px smoothing) (module
    docstring) within 4 standard errors (the scatter over frames) plus the contour's chord shrinkage q^2 <L^2>/(32
    R^2) with L^2 <= 2 px^2 (docs/measured.md, the contour's vertices). The analysis's T_q = I_q(z)/I_1(z), z =
    (r*/s)^2 + 1/2 (r* the measured mean radius) is within the same bound plus its own model error, |T_q - the
    first-order transfer|: it takes the step at the level set, which the halo puts about 1 px inside the membrane,
    and leaves out the halo's ring (printed: 0.02 .. 0.36 % at R 30, q 2..8, at most 0.08 % at R 49). Measured at
    q 2, 4, 6, 8 (the level set 1.06 and 1.04 px inside the membrane): R 30: 0.9944, 0.9716, 0.9353, 0.8869 against
    the first order 0.9944, 0.9722, 0.9362, 0.8881 and T_q 0.9942, 0.9713, 0.9343, 0.8849; R 49: 0.9980, 0.9894,
    0.9757, 0.9567 against 0.9979, 0.9897, 0.9760, 0.9572 and T_q 0.9979, 0.9895, 0.9756, 0.9565 (measured/T_q - 1
    at most +0.0022 and +0.0003)."""
    st = RenderSettings(size_px=2 * int(R + 20), pixel_size_um=PX, noise=0.0, blur_px=1.5, seed=1)
    s = math.hypot(st.blur_px, SMOOTHING_PX)
    rng = np.random.default_rng(5)
    for q in (2, 4, 6, 8):
        small, r_star = _harmonic_ratio(R, q, 0.5, st, 6, rng)
        large, _ = _harmonic_ratio(R, q, 1.0, st, 6, rng)
        measured = (4 * small.mean() - large.mean()) / 3
        se = math.sqrt(16 * small.var(ddof=1) / small.size + large.var(ddof=1) / large.size) / 3
        first = _first_order_transfer(q, R, r_star, s, st)
        T = float(blur_transfer(np.array([q]), r_star, s)[0])
        bound = 4 * se + q * q * 2.0 / (32 * R * R)
        print(f"R {R}, q {q}: measured {measured:.5f} +- {se:.5f} (a 0.5: {small.mean():.5f}, a 1: "
              f"{large.mean():.5f}), level set {r_star:.3f} px; first order {first:.5f}, T_q {T:.5f} (model error "
              f"{abs(T / first - 1):.2%}); measured/T_q - 1 {measured / T - 1:+.5f}, bound {bound:.5f}")
        assert abs(measured - first) <= bound
        assert abs(measured - T) <= bound + abs(T - first)
