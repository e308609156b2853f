"""The contour detection's polarity, flat field and level on ``render``'s frames at a wide PSF
(harmonicvesicle.measured.detection).

Frames: ``render`` (RenderSettings: 0.2 um per pixel, 104 px, contrast 0.4, halo 0.3, illumination 0.2) of a disc of
R = 27.8 px whose centre lies at a uniform random offset within half a block (+-4 px) of the frame centre, so that
the block grid's phase, which decides how many blocks the interior and the halo cover, varies; blur 1.5, 3 and 4 px,
noise 0 and 0.005; six frames each.

Oracle: the half-contrast radius r_half of the drawn disc, the root of u(r) = -c0/2 with u the object (the step
-c0 inside R and the halo ring) convolved in 2-D with the Gaussian of s = hypot(blur, 1 px): the PSF sampled at the
pixel centres, then the detection's smoothing; the radial integral of tests/integration/test_render_blur.py.

Error budget of the detected contour's mean radius <r> (about its centroid, 256 angles) minus r_half, in px:

* the polygon's chords (vertices and midpoints on the level set, spacing L <= 1 px) lie L^2 k/8 inside the curve:
  at most 1/(8 <r>);
* the frame: the renderer's error (1e-5 of the background) plus the 16-bit rounding (0.5/(20000 x 0.9)), over the
  edge slope g (the detection's);
* the pixel noise sigma (the detection's estimate), 4 sd of three independent terms: the contour noise of the mean
  radius, V_0 (harmonicvesicle.measured.noise.predicted_noise_floor at q = 0); the level, half the interior
  contrast, the median of the smoothed field over the N pixels deeper than D = 4 c/(sqrt(2 pi) g) + 1 inside the
  contour, sd 1.2533 sigma/sqrt(N)/2 over g (N = pi (<r> - D)^2); the flat field's normalisation, a 10-term
  polynomial fitted to the background blocks (b = 8 px, block noise sigma/b), sd (sigma/b) sqrt(10/N_bg) over g
  (N_bg the blocks further than <r> + 4 s + b from the centre).

Before the fix (the same frames) three errors showed. The auto polarity took the sign with more blocks beyond the
threshold (at noise 0 its floor, 1e-3): at s >= 3 px the blurred halo's ring covers as many blocks as the interior or
more, the ring was taken for a bright interior and its outer flank (level -0.007 .. -0.016 of the background) for
the contour, 10.7 .. 13.9 px outside r_half: 1 of 6 frames at blur 3 and noise 0, 3 of 6 at blur 4 and noise 0,
1 of 6 at blur 4 and noise 0.005. The flat field's first plane, fitted to the half of the blocks nearest the
median where the vesicle covers half the frame, left the background's residuals offset beyond 4 of their sd, so
the mask took the background itself and the fit stopped 0.4 % high: <r> - r_half +0.018 and +0.017 px (one frame at
blur 1.5, noise 0 and 0.005). The interior contrast, the median of the blocks one erosion inside the region, was
1.7 .. 3.6 % low at blur 4 (those blocks lie on the blurred edge): +0.06 .. +0.14 px. Five of the six cases failed;
blur 3 with noise 0.005 passed (at most +0.016 px against 0.025).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.optimize import brentq
from scipy.special import i0e

pytest.importorskip("skimage")

from harmonicvesicle.measured.detection import detect_contour  # noqa: E402
from harmonicvesicle.measured.noise import predicted_noise_floor  # noqa: E402
from harmonicvesicle.measured.records import polar_radius  # noqa: E402
from harmonicvesicle.plots.render import BACKGROUND_COUNTS, RenderSettings, render_contours  # noqa: E402

PX = 0.2
R = 27.8                       # px
SIZE = 104                     # px
SMOOTHING_PX = 1.0             # the detection's smoothing (DetectionSettings)
BLOCK = 8                      # the detection's block (DetectionSettings)
RENDER_ERROR = 1e-5            # the renderer's own error bound (tests/integration/test_render_blur.py)


def _object(rho, st: RenderSettings):
    return (-st.contrast if rho < R else 0.0) + st.halo * math.exp(
        -0.5 * ((rho - R - st.halo_offset_px) / st.halo_width_px) ** 2)


def _disc_blurred(r, st: RenderSettings, s):
    """The radial object convolved with the 2-D Gaussian of sd s, at radius r [px]."""
    def f(rho):
        return _object(rho, st) * rho / s ** 2 * math.exp(-(r - rho) ** 2 / (2 * s * s)) * i0e(r * rho / s ** 2)

    hi = r + 12 * s
    cuts = [0.0] + sorted(x for x in (r - 12 * s, R, R + st.halo_offset_px) if 0.0 < x < hi) + [hi]
    return sum(integrate.quad(f, a, b, epsabs=1e-13, epsrel=1e-12, limit=200)[0] for a, b in zip(cuts[:-1], cuts[1:]))


def _tolerance(det, r_mean, s):
    """The error budget of <r> - r_half (module docstring)."""
    g = det.slope
    bias = 1.0 / (8.0 * r_mean) + (RENDER_ERROR + 0.5 / (BACKGROUND_COUNTS * 0.9)) / g
    sigma = det.noise
    v0 = float(predicted_noise_floor(0, pixel_noise=sigma, edge_slope=g, smoothing_px=SMOOTHING_PX, radius_px=r_mean,
                                     pixel_size_um=1.0))
    depth = 4.0 * det.contrast / (math.sqrt(2 * math.pi) * g) + 1.0
    n_deep = max(math.pi * (r_mean - depth) ** 2, 1.0)
    sd_level = 1.2533 * sigma / math.sqrt(n_deep) / 2 / g
    nb = SIZE // BLOCK
    centres = (np.arange(nb) + 0.5) * BLOCK - SIZE / 2
    n_bg = int(np.sum(np.hypot(centres[:, None], centres[None, :]) > r_mean + 4 * s + BLOCK))
    sd_flat = (sigma / BLOCK) * math.sqrt(10.0 / max(n_bg, 1)) / g
    return bias + 4.0 * math.sqrt(v0 + sd_level ** 2 + sd_flat ** 2)


@pytest.mark.parametrize("noise", [0.0, 0.005])
@pytest.mark.parametrize("blur", [1.5, 3.0, 4.0])
def test_the_contour_is_the_half_contrast_level_set_at_a_wide_psf(blur, noise):
    """Every frame: status ok, a dark interior, and |<r> - r_half| within the error budget (module docstring).
    Measured: noise 0, <r> - r_half -0.0011 .. -0.0010, -0.0008 .. -0.0007, -0.0007 .. -0.0004 px at blur 1.5, 3, 4
    (budget 0.0050, 0.0054, 0.0057); noise 0.005, -0.0032 .. +0.0004, -0.0063 .. +0.0038, -0.0047 .. +0.0114 px
    (budget 0.015 .. 0.016, 0.025 .. 0.027, 0.034 .. 0.039); before the fix +10.7 .. +13.9 px where the halo's ring
    was taken (module docstring)."""
    st = RenderSettings(pixel_size_um=PX, size_px=SIZE, noise=noise, blur_px=blur, seed=1)
    s = math.hypot(blur, SMOOTHING_PX)
    half = -st.contrast / 2
    r_half = brentq(lambda r: _disc_blurred(r, st, s) - half, R - 3 * s - 2, R + 2)
    rng = np.random.default_rng(7)
    devs, tols = [], []
    for k in range(6):
        centre = tuple(rng.uniform(-0.5 * BLOCK, 0.5 * BLOCK, 2) * PX)
        frame = render_contours(np.full(512, R * PX), st, centre_um=centre, rng=np.random.default_rng(100 + k))
        det = detect_contour(frame, estimate_noise=True)
        assert det.status == 0, f"frame {k}: status {det.status} (level {det.level:.4f}, polarity {det.polarity})"
        assert det.polarity == "dark", f"frame {k}: polarity {det.polarity} (level {det.level:.4f})"
        xy = np.stack([det.contour[:, 1], -det.contour[:, 0]], axis=1)
        rad, _ = polar_radius(xy, 256)
        r_mean = float(np.mean(rad))
        devs.append(r_mean - r_half)
        tols.append(_tolerance(det, r_mean, s))
        print(f"blur {blur}, noise {noise}, frame {k}: level {det.level:.5f}, <r> {r_mean:.4f} px, r_half "
              f"{r_half:.4f}: {devs[-1]:+.4f} px, budget {tols[-1]:.4f}")
    for k, (d, t) in enumerate(zip(devs, tols)):
        assert abs(d) <= t, f"frame {k}: <r> - r_half {d:+.4f} px, budget {t:.4f}"
