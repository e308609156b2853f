"""The blur correction of a measured vesicle's harmonics, on frames drawn here (tests/drawn_frames.draw_shape: 4 x
supersampled, anti-aliased, a Gaussian PSF, block-averaged; never ``render``) with a known PSF and a known contour.

Oracles: the drawn contour itself (its A_q by the project's observers on the exact curve, 4096 points), the PSF the
frames were drawn with (sqrt(psf^2 + 1/12): the pixel's integration adds a box of variance 1/12 px^2,
drawn_frames.effective_psf), and the transfer T_q = I_q(z)/I_1(z) of harmonicvesicle.measured.blur (derived in its
docstring) against its first order 1 - (s^2/2)(q^2 - 1)/R^2.

Error estimates. The contour noise adds to each complex r_q an independent error of variance V_q (the file's
``contour_noise_floor_predicted``), so over N frames with random phases <A_q^2> has the bias V_q and the standard
deviation sqrt(2 V_q A_q^2 / N) (the error's component along r_q, of variance V_q/2, enters as 2 A_q dn); relative to
A_q^2: sd_q = sqrt(2 V_q / (N A_q^2)). The PSF's standard error e_s enters the corrected spectrum as the file's
``mean_square_amplitude_corrected_error``. The polygon's chords (vertices and midpoints refined onto the level set,
spacing L <= 1 px) lie L^2 kappa/8 inside the curve: harmonic q loses at most q^2/(32 R^2) of its amplitude, twice
that of its square, q^2/(16 R^2) (0.7 % at q = 16 and R = 60 px). A test bound is 4 sd plus these bounds.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from drawn_frames import draw_shape, effective_psf
from drawn_frames import stack as _stack

pytest.importorskip("skimage")
pytest.importorskip("tifffile")
xr = pytest.importorskip("xarray")

from harmonicvesicle.measured import DetectionSettings, analyse_input, detect_contour  # noqa: E402
from harmonicvesicle.measured.blur import blur_transfer, fit_edge_stats  # noqa: E402
from harmonicvesicle.measured.records import polar_radius  # noqa: E402
from harmonicvesicle.observe import contour_observables  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PX = 0.2            # drawn_frames.stack's pixel size [um]
PHI = 2 * np.pi * np.arange(4096) / 4096


def _movie(path, *, radius, modes, amplitude, frames, psf, noise, halo=0.3, seed=0):
    """Frames of a vesicle r = radius + sum_q amplitude(q) cos(q (phi - phi_q)) with new random phases and a random
    sub-pixel centre in each frame, as a TIFF stack; returns (path, the true <A_q^2> [px^2] over the frames, q 0..16,
    the frames' size)."""
    rng = np.random.default_rng(seed)
    size = int(2 * radius + 80)
    drawn, truth = [], []
    for _ in range(frames):
        ph = rng.uniform(0, 2 * np.pi, max(modes) + 1)

        def r(p, ph=ph):
            return radius + sum(amplitude(q) * np.cos(q * (p - ph[q])) for q in modes)

        centre = tuple((size - 1) / 2 + rng.uniform(-0.5, 0.5, 2))
        drawn.append(draw_shape(r, size=size, centre=centre, psf=psf, noise=noise, halo=halo, rng=rng))
        rad, _ = polar_radius(np.stack([r(PHI) * np.cos(PHI), r(PHI) * np.sin(PHI)], axis=1), 256)
        truth.append(contour_observables(rad[None], 16).amplitudes[0])
    return _stack(path, drawn), np.mean(np.asarray(truth) ** 2, axis=0), size


def _spectra(nc):
    """(<A_q^2>, corrected, its error, T_q, V_q predicted) of segment 0, in px^2."""
    with xr.open_dataset(nc) as ds:
        g = [ds[v].values[0, 0] / (PX ** 2 if v != "blur_transfer" else 1.0)
             for v in ("mean_square_amplitude", "mean_square_amplitude_corrected",
                       "mean_square_amplitude_corrected_error", "blur_transfer", "contour_noise_floor_predicted")]
        return (*g, dict(ds.attrs))


def test_the_blur_correction_brings_mean_square_amplitudes_to_the_truth_up_to_q_16(tmp_path):
    """A 60 px vesicle with harmonics q = 2..16 of amplitude 1.5/q px, a halo, PSF 1.5 px, pixel noise 0.005, 32
    frames, the PSF estimated from the edge profile (the default). Uncorrected, <A_q^2>/truth falls to 0.78 at
    q = 16 (T_q^2 0.785); corrected, every q = 2..16 is within 5 % of the truth (the issue's requirement) and within
    4 sd_q + the PSF's error (x 4) + q^2/(16 R^2) of 1 + V_q/(T_q^2 truth) (the module docstring); the uncorrected
    spectrum within the same bound of T_q^2 (1 + V_q/(T_q^2 truth)); the estimated PSF within 3 stated standard
    errors of sqrt(1.5^2 + 1/12). Measured: the corrected ratios 0.990 .. 1.014, the raw 0.792 at q = 16."""
    n, R = 32, 60.0
    tif, truth, _ = _movie(tmp_path / "f.tif", radius=R, modes=range(2, 17), amplitude=lambda q: 1.5 / q, frames=n,
                           psf=1.5, noise=0.005, seed=3)
    analyse_input(tif, tmp_path / "m.nc")
    msq, corr, corr_err, T, V, attrs = _spectra(tmp_path / "m.nc")
    s_true = effective_psf(1.5)
    assert attrs["psf_source"] == "edge_profile" and attrs["edge_frames"] >= 4
    s, e = attrs["psf_sigma_px"], attrs["psf_sigma_error_px"]
    print(f"PSF {s:.4f} +- {e:.4f} px (true {s_true:.4f})")
    assert abs(s - s_true) <= 3 * e, (s, e, s_true)
    for q in range(2, 17):
        floor = V[q] / (T[q] ** 2 * truth[q])
        sd = math.sqrt(2 * V[q] / (n * T[q] ** 2 * truth[q]))
        tol = 4 * sd + 4 * corr_err[q] / truth[q] + q * q / (16 * R * R)
        ratio, raw = corr[q] / truth[q], msq[q] / truth[q]
        print(f"q {q:2d}: raw {raw:.4f} T^2 {T[q] ** 2:.4f} corrected {ratio:.4f} (floor {floor:.4f}, bound {tol:.4f})")
        assert abs(ratio - 1) <= 0.05
        assert abs(ratio - 1 - floor) <= tol
        assert abs(raw / T[q] ** 2 - 1 - floor) <= tol
    assert msq[16] / truth[16] < 0.85          # the blur the correction removes is far beyond the bounds


def test_the_exact_transfer_not_its_first_order_describes_the_blur_of_a_small_vesicle(tmp_path):
    """A 22 px vesicle (no halo: the derivation's step edge), harmonics q = 4, 8, 12, 16 of 0.1 px, PSF 1.5 px,
    pixel noise 0.002, 16 frames: the uncorrected <A_q^2>/truth (less the noise floor) is within 4 sd_q +
    q^2/(16 R^2) of T_q^2 = (I_q(z)/I_1(z))^2, and the first order (1 - (s^2/2)(q^2 - 1)/R^2)^2, which the issue
    quotes, misses it by more than four such bounds at q = 12 and 16 (0.25 and 0.014 against 0.36 and 0.17).
    Measured: raw/T_q^2 = 1.009, 0.974, 0.978, 0.987."""
    n, R = 16, 22.0
    tif, truth, _ = _movie(tmp_path / "f.tif", radius=R, modes=(4, 8, 12, 16), amplitude=lambda q: 0.1, frames=n,
                           psf=1.5, noise=0.002, halo=0.0, seed=5)
    analyse_input(tif, tmp_path / "m.nc")
    msq, _, _, T, V, attrs = _spectra(tmp_path / "m.nc")
    s = math.hypot(effective_psf(1.5), 1.0)                    # the PSF and the analysis's smoothing of 1 px
    with xr.open_dataset(tmp_path / "m.nc") as ds:
        r_mean = float(ds["A_mean"].values[0, 0, 0]) / PX
    assert np.allclose(T, blur_transfer(np.arange(17), r_mean, math.hypot(attrs["psf_sigma_px"], 1.0)))
    for q in (4, 8, 12, 16):
        meas = (msq[q] - V[q]) / truth[q]
        tol = T[q] ** 2 * (4 * math.sqrt(2 * V[q] / (n * msq[q])) + q * q / (16 * R * R))
        first = (1 - (s * s / 2) * (q * q - 1) / r_mean ** 2) ** 2
        print(f"q {q:2d}: measured {meas:.4f}, exact T^2 {T[q] ** 2:.4f}, first order {first:.4f}, bound {tol:.4f}")
        assert abs(meas - T[q] ** 2) <= tol
        if q >= 12:
            assert abs(meas - first) > 4 * tol


@pytest.mark.parametrize("psf", [1.0, 1.5, 2.5])
def test_the_psf_fitted_to_the_edge_profile_is_the_drawn_one_within_its_stated_error(psf):
    """Eight frames of a 60 px vesicle with a halo and harmonics (as above), pixel noise 0.01: the pooled edge
    profile's fit (harmonicvesicle.measured.blur.fit_edge_stats) gives sqrt(psf^2 + 1/12) within 3 of its stated
    standard errors (a false failure 0.3 % per case for a Gaussian error); its error is below 3 % of the width.
    Measured (seed 1): 1.035 +- 0.003 (true 1.038), 1.524 +- 0.007 (1.526), 2.49 +- 0.03 (2.516)."""
    rng = np.random.default_rng(1)
    total, contrast = 0, []
    for _ in range(8):
        ph = rng.uniform(0, 2 * np.pi, 17)
        img = draw_shape(lambda p, ph=ph: 60 + sum(1.5 / q * np.cos(q * (p - ph[q])) for q in range(2, 17)),
                         size=200, centre=tuple(99.5 + rng.uniform(-0.5, 0.5, 2)), psf=psf, noise=0.01, rng=rng)
        det = detect_contour(img, DetectionSettings(), profile_edge=True)
        total = total + det.edge
        contrast.append(det.contrast)
    s, e, _ = fit_edge_stats(total, float(np.median(contrast)))
    print(f"PSF {psf}: fitted {s:.4f} +- {e:.4f}, true {effective_psf(psf):.4f}")
    assert e < 0.03 * s
    assert abs(s - effective_psf(psf)) <= 3 * e


def test_a_given_psf_is_used_and_recorded_and_an_impossible_one_is_a_one_line_error(tmp_path):
    """``analyse --psf-sigma-px 1.6 --psf-sigma-error-px 0.05``: the file says psf_source "given", 1.6 +- 0.05 px
    (0.32 +- 0.01 um), still records the edge fit, and its blur_transfer is T_q with sqrt(1.6^2 + 1) px;
    ``compare`` compares the corrected spectrum (the uncorrected one / T_q^2, and says so);
    ``--psf-sigma-px -1`` is one line naming the option and its range, and writes nothing."""
    tif, _, _ = _movie(tmp_path / "f.tif", radius=30.0, modes=(2, 3), amplitude=lambda q: 1.0, frames=6, psf=1.5,
                       noise=0.01)
    env = {**__import__("os").environ, "PYTHONPATH": str(ROOT)}
    run = [sys.executable, "-m", "harmonicvesicle.cli", "analyse", str(tif)]
    p = subprocess.run(run + ["-o", str(tmp_path / "g.nc"), "--psf-sigma-px", "1.6", "--psf-sigma-error-px", "0.05"],
                       capture_output=True, text=True, env=env, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    msq, corr, corr_err, T, _, attrs = _spectra(tmp_path / "g.nc")
    assert attrs["psf_source"] == "given" and attrs["psf_sigma_px"] == 1.6 and attrs["psf_sigma_error_px"] == 0.05
    assert math.isclose(attrs["psf_sigma_um"], 0.32) and math.isfinite(attrs["edge_sigma_px"])
    with xr.open_dataset(tmp_path / "g.nc") as ds:
        r_mean = float(ds["A_mean"].values[0, 0, 0]) / PX
        assert ds["mean_square_amplitude_corrected"].attrs["units"] == "um2"
        assert ds["blur_transfer"].attrs["units"] == "1"
    assert np.allclose(T, blur_transfer(np.arange(17), r_mean, math.hypot(1.6, 1.0)))
    assert np.allclose(corr, msq / T ** 2) and np.all(corr_err[2:] > 0)
    pytest.importorskip("matplotlib")
    from harmonicvesicle.plots import compare_files

    _, c = compare_files(tmp_path / "g.nc", tmp_path / "g.nc", tmp_path / "cmp")
    assert np.allclose(c["measured"]["msq"][0, 2:], c["measured"]["msq_uncorrected"][0, 2:] / T[2:] ** 2)
    assert "corrected for the blur" in (tmp_path / "cmp" / "compare.txt").read_text()
    p = subprocess.run(run + ["-o", str(tmp_path / "h.nc"), "--psf-sigma-px", "-1"], capture_output=True, text=True,
                       env=env, cwd=ROOT)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "--psf-sigma-px" in p.stderr and "0 .. 20" in p.stderr and not (tmp_path / "h.nc").exists()


def test_flicker_divides_the_fluctuation_spectrum_and_its_floor_by_the_same_transfer(tmp_path):
    """Flicker spectroscopy of frames (harmonicvesicle.measured.flicker.records_spectrum): with the PSF fitted to the
    edge profile, the variance, its error and the noise floor are those without a PSF divided by T_q^2 (T_q of the
    fitted PSF and the 1 px smoothing at the spectrum's mean radius), and the transfer is recorded; a contour-file
    record (no PSF) is left alone (T_q = 1)."""
    from harmonicvesicle.measured import analyse_frames, open_frames
    from harmonicvesicle.measured.flicker import records_spectrum

    tif, _, _ = _movie(tmp_path / "f.tif", radius=30.0, modes=(2, 3, 5), amplitude=lambda q: 0.5, frames=12, psf=1.5,
                       noise=0.01)
    rec = analyse_frames(open_frames(tif))
    assert rec.psf["source"] == "edge_profile"
    spec = records_spectrum(rec)
    T = blur_transfer(spec.q, spec.mean_radius_um / PX, math.hypot(rec.psf["sigma_px"], 1.0))
    rec.psf = {"sigma_px": math.nan, "error_px": math.nan, "source": "none"}
    raw = records_spectrum(rec)
    assert np.allclose(spec.blur_transfer, T) and np.all(T[2:] < 1) and np.all(raw.blur_transfer == 1)
    for a, b in ((spec.variance, raw.variance), (spec.variance_error, raw.variance_error),
                 (spec.noise_floor, raw.noise_floor)):
        assert np.allclose(a[2:], b[2:] / T[2:] ** 2)


@pytest.mark.parametrize("blur", [1.0, 2.5])
def test_the_psf_fitted_to_rendered_frames_is_the_renderers_blur(blur):
    """Eight frames of ``render``'s drawing (harmonicvesicle.plots.render.render_contours: a step and a Gaussian halo
    convolved with a 2-D Gaussian PSF of ``blur_px`` and sampled at the pixel centres, so no pixel box: the edge's
    width is blur_px itself), a 100 px vesicle, noise 0.02: the pooled edge fit gives blur_px within 3 of its
    stated standard errors. Measured: 0.9993 +- 0.0027 (1.0), 2.479 +- 0.023 (2.5)."""
    from harmonicvesicle.plots.render import RenderSettings, render_contours

    st = RenderSettings(size_px=512, pixel_size_um=0.1, noise=0.02, seed=1, blur_px=blur)
    phi = 2 * np.pi * np.arange(512) / 512
    rng = np.random.default_rng(2)
    total, contrast = 0, []
    for k in range(8):
        det = detect_contour(render_contours(10 + 1.5 * np.cos(2 * (phi - 0.1 * k)) + 0.2 * np.cos(3 * phi), st,
                                             rng=rng), profile_edge=True)
        total = total + det.edge
        contrast.append(det.contrast)
    s, e, _ = fit_edge_stats(total, float(np.median(contrast)))
    print(f"render blur {blur}: fitted {s:.4f} +- {e:.4f}")
    assert abs(s - blur) <= 3 * e


def test_strong_defocus_is_corrected_at_low_q(tmp_path):
    """Strong defocus: PSF 5 px on a 60 px vesicle with harmonics q = 2..8 of 1.5/q px, noise 0.005, 16 frames (the
    issue's case: A_2..A_5 biased by -1.8 % .. -16 %). Uncorrected, <A_5^2>/truth is below 0.88; corrected, q = 2..8
    are within 4 sd_q + 4 x the PSF's error + q^2/(16 R^2) of 1 + V_q/(T_q^2 truth) (module docstring), the PSF
    (fitted over a profile 5 s + 4 px wide) within 3 stated errors of sqrt(25 + 1/12). Measured with 32 frames
    (seed 7): raw 0.978, 0.940, 0.890, 0.847 at q 2..5, corrected 0.994 .. 1.012 at q 2..8, PSF 4.91 +- 0.07."""
    n, R = 16, 60.0
    tif, truth, _ = _movie(tmp_path / "f.tif", radius=R, modes=range(2, 9), amplitude=lambda q: 1.5 / q, frames=n,
                           psf=5.0, noise=0.005, seed=7)
    analyse_input(tif, tmp_path / "m.nc")
    msq, corr, corr_err, T, V, attrs = _spectra(tmp_path / "m.nc")
    s, e = attrs["psf_sigma_px"], attrs["psf_sigma_error_px"]
    print(f"PSF {s:.3f} +- {e:.3f} px (true {effective_psf(5.0):.3f})")
    assert abs(s - effective_psf(5.0)) <= 3 * e
    assert msq[5] / truth[5] < 0.88
    for q in range(2, 9):
        floor = V[q] / (T[q] ** 2 * truth[q])
        tol = 4 * math.sqrt(2 * V[q] / (n * T[q] ** 2 * truth[q])) + 4 * corr_err[q] / truth[q] + q * q / (16 * R * R)
        print(f"q {q}: raw {msq[q] / truth[q]:.4f} corrected {corr[q] / truth[q]:.4f} (bound {tol:.4f})")
        assert abs(corr[q] / truth[q] - 1 - floor) <= tol
