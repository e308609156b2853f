"""Flicker spectroscopy of rendered frames of the project's own runs at rest (studies/flicker_rendered.py;
docs/flicker.md, rendered frames).

Oracle: the run's own equatorial sections at the same records (the exact contours). A rendered frame's contour is
the section with three changes, each known: (1) the half-contrast level of the drawn profile (step, halo, PSF) lies
a constant distance inside the membrane, so the mean radius R that normalises c_q = r_q/R is smaller than the
sections' by that distance (the harmonics r_q are unchanged to first order); (2) the render's PSF is a 2-D Gaussian
(a convolution of the frame: tests/integration/test_render_blur.py), which with the analysis's 2-D smoothing (1 px)
shrinks each harmonic by T_q = I_q(z)/I_1(z) of s = hypot(PSF, 1 px), the factor ``flicker`` divides by with the PSF
fitted to the edge profile; (3) the pixel noise adds the contour-noise floor V_q/R^2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flicker_rendered as frs
from harmonicvesicle.config.scene import load_scene
from harmonicvesicle.measured.blur import blur_transfer
from harmonicvesicle.measured.flicker import _read_records, fourier_coefficients, records_spectrum
from harmonicvesicle.plots.render import RenderSettings, render_run
from harmonicvesicle.runtime import run_scene

PIXEL_UM = 0.2


def _rendered(tmp_path, delta, duration_s, seed=3):
    """(the frames' records from 50 s on, the run file): a zero-flow run of frs.rest_scene rendered at 128 x 128
    px of 0.2 um, noise 0.02, PSF 1.5 px (the study's frames), the first 25 frames left out."""
    run = tmp_path / "rest.nc"
    run_scene(load_scene(frs.rest_scene(tmp_path / "rest.toml", delta, duration_s + 50.0, seed, run)))
    render_run(run, tmp_path / "all.tif", RenderSettings(pixel_size_um=PIXEL_UM, size_px=128, noise=0.02,
                                                        blur_px=1.5, seed=seed))
    frs.drop_first_frames(tmp_path / "all.tif", tmp_path / "frames.tif", 25)
    return _read_records(tmp_path / "frames.tif", None, None), run


def test_rendered_frames_measure_the_runs_section_spectrum_save_the_radius(tmp_path):
    """A zero-flow run (Delta 0.03, kappa 25 kT, q_max 6, 200 s after 50 s) rendered and analysed: per frame the
    frames' c_q times R_frames/R_sections divided by the command's T_q (the fitted PSF and the smoothing) is the
    section's c_q plus the contour noise, so x = |that|^2 - |c_q,section|^2 has the mean of the command's predicted
    floor (renormalised) with the standard error std(x)/sqrt(n) (the noise is independent between frames): required
    within 4 standard errors plus the floor's own 10 % at q = 2..6. The radius offset R_sections - R_frames equals
    the step offset the edge-profile fit measures (edge_step_offset_px) within 0.05 px; the fitted PSF is the drawn
    1.5 px within 3 of its stated errors. Printed beside it: the same excess with T_q of the smoothing alone (what
    a blur along the normal would need), which the 2-D PSF leaves short by 1 - T_q(s)^2/T_q(1 px)^2."""
    rec, run = _rendered(tmp_path, 0.03, 200.0)
    assert not np.any(rec.missing)
    spec = records_spectrum(rec, q_hi=8)
    cf, Rf = fourier_coefficients(rec.radius)
    rs, _ = frs.section_radius(run, 25)
    cs, Rs = fourier_coefficients(rs)
    offset_px = (Rs - Rf) / PIXEL_UM
    print(f"R sections {Rs:.4f} um, frames {Rf:.4f} um: offset {offset_px:.3f} px, edge fit's step offset "
          f"{rec.psf['edge_step_offset_px']:.3f} px, fitted PSF {rec.psf['sigma_px']:.4f} +- "
          f"{rec.psf['error_px']:.4f} px")
    assert abs(offset_px - rec.psf["edge_step_offset_px"]) < 0.05
    assert abs(rec.psf["sigma_px"] - 1.5) < 3 * rec.psf["error_px"]
    membrane = records_spectrum(rec, q_hi=8, radius="membrane")
    Rm = membrane.mean_radius_um
    print(f"--radius membrane: R {Rm:.4f} um, {(Rm - Rs) / PIXEL_UM:+.4f} px from the sections' (the step offset's "
          f"standard error about {rec.psf['edge_sigma_error_px'] / math.sqrt(2):.4f} px)")
    assert abs(Rm - Rs) / PIXEL_UM <= 4 * rec.psf["edge_sigma_error_px"]
    assert membrane.radius_kind == "membrane" and membrane.contour_radius_um == spec.mean_radius_um
    for a, b in ((membrane.variance, spec.variance), (membrane.variance_error, spec.variance_error),
                 (membrane.noise_floor, spec.noise_floor)):
        assert np.allclose(a, b * (Rf / Rm) ** 2)
    T = spec.blur_transfer
    Ts = blur_transfer(spec.q, Rf / PIXEL_UM, 1.0)
    floor = spec.noise_floor * (Rf / Rs) ** 2
    for q in range(2, 7):
        signal = np.mean(np.abs(cs[:, q]) ** 2)
        x = np.abs(cf[:, q] * (Rf / Rs) / T[q]) ** 2 - np.abs(cs[:, q]) ** 2
        se = np.std(x) / math.sqrt(x.size)
        xs = np.abs(cf[:, q] * (Rf / Rs) / Ts[q]) ** 2 - np.abs(cs[:, q]) ** 2
        floor_s = floor[q] * (T[q] / Ts[q]) ** 2
        print(f"q {q}: <|c_q|^2> sections {signal:.4e}, T_q^2 {T[q] ** 2:.4f}: frames renormalised - sections - floor "
              f"{(np.mean(x) - floor[q]) / signal:+.2e} relative ({(np.mean(x) - floor[q]) / se:+.2f} standard "
              f"errors); with T_q of the smoothing alone {(np.mean(xs) - floor_s) / signal:+.2e} "
              f"({(np.mean(xs) - floor_s) / se:+.2f})")
        assert abs(np.mean(x) - floor[q]) < 4 * se + 0.1 * floor[q], q


@pytest.mark.slow
def test_rendered_frames_recover_kappa_and_delta_once_the_radius_is_the_membranes(tmp_path):
    """The study's Delta 0.03 case (studies/flicker_rendered.py: 4000 s after 50 s, 2000 frames of 128 x 128 px,
    noise 0.02, PSF 1.5 px; about 1 min on 2 shared cores) through ``harmonicvesicle render`` and
    ``harmonicvesicle flicker --modes-l-max 6``: with the command's blur correction (the fitted PSF) and c_q
    normalised by the membrane's radius, the command's own (``--radius membrane``) or the sections' mean radius
    (effect (1) of the module docstring undone), the fixed-area fit recovers kappa, Delta and the law's mean
    tension within 3.5 of its stated standard errors, and equals the fit of the run's own sections at the same
    records within 0.25 of them (the contour noise is 2e-3 of the signal: its share of the spectrum's error is
    about sqrt(2 x 2e-3) = 0.06). The command's default fit (the half-contrast radius) is printed beside it
    (docs/flicker.md, rendered frames)."""
    rows = {r["input"]: r for r in frs.one_delta(0.03, frs.options(["--deltas", "0.03"]), tmp_path)}
    sections, command = rows["run's sections"], rows["frames, blur corrected"]
    for name, r in rows.items():
        print(f"{name}: kappa {r['kappa']:.2f} +- {r['kappa_error']:.2f} ({r['kappa_z']:+.2f}), Delta "
              f"{r['delta_fit']:.5f} +- {r['delta_error']:.5f} ({r['delta_z']:+.2f}), mean tension "
              f"{r['mean_tension']:.2f} +- {r['mean_tension_error']:.2f} (law {r['law_tension']:.2f})")
    for name in ("frames, blur corrected, --radius membrane", "frames, blur corrected, R of the sections"):
        fixed = rows[name]
        assert abs(fixed["kappa_z"]) < 3.5 and abs(fixed["delta_z"]) < 3.5 and abs(fixed["tension_z"]) < 3.5, name
        assert abs(fixed["kappa"] - sections["kappa"]) < 0.25 * sections["kappa_error"], name
        assert abs(fixed["delta_fit"] - sections["delta_fit"]) < 0.25 * sections["delta_error"], name
        assert command["delta_fit"] > fixed["delta_fit"]   # printed above: the half-contrast radius reads Delta high
