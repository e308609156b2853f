"""``harmonicvesicle flicker`` end to end: contour files and frames made by the tests, the project's own runs at
rest, and the camera's integration time.

Oracles: (1) contours drawn from the law itself (independent real modes of variance
kT / (kappa (l-1)(l+2)(l(l+1) + sigma_bar)), the equator computed by brute force, tests/unit/measured); (2) frames
drawn here (a dark disk with that contour, 4 x 4 supersampled, a Gaussian blur, Gaussian pixel noise), never by
``render``; (3) the project's zero-flow runs, whose kappa is the scene's and whose tension the run records;
(4) mode time series with exact Ornstein-Uhlenbeck statistics averaged over k sub-samples as a camera does.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit" / "measured"))
from test_flicker_law import law_contours  # noqa: E402

from harmonicvesicle.measured.flicker import fit_flicker, fluctuation_spectrum  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "harmonicvesicle.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd or ROOT, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})


def _write_contours_nc(path, radius, frame_interval_s):
    """A netCDF contour file (x, y in um, (frame, point)) of radius rows about the origin, 1024 points per
    contour (interpolated by the Fourier series, exact for the band-limited contour): the polygon's chords then lie
    within R (2 pi/1024)^2/8 = 5e-6 R of the curve, which changes <|c_q|^2> by (q^2 - 1) 1e-5 relative at most."""
    n = radius.shape[1]
    f = np.fft.rfft(radius, axis=1)
    dense = np.fft.irfft(f, 1024, axis=1) * (1024 / n)
    phi = 2 * np.pi * np.arange(1024) / 1024
    x, y = dense * np.cos(phi), dense * np.sin(phi)
    t = frame_interval_s * np.arange(radius.shape[0])
    xr.Dataset({"x": (("frame", "point"), x, {"units": "um"}), "y": (("frame", "point"), y, {"units": "um"}),
                "time": ("frame", t, {"units": "s"})}).to_netcdf(path)


def test_flicker_command_recovers_kappa_and_sigma_bar_of_law_contours_and_writes_a_complete_file(tmp_path):
    """1500 law contours (kappa = 20 kT, sigma_bar = 50, l_max = 60) in a netCDF contour file -> ``flicker``
    (default q 5..20, l_max 60): kappa and sigma_bar within 3.5 stated standard errors; the file holds the
    spectrum, the fit and the inputs with units; the command prints one line; a second run without --overwrite is
    refused in one line and leaves the file byte for byte; out-of-range options are one-line errors, and so is
    --radius membrane (a contour file has no edge profile to place the membrane)."""
    r = law_contours(20.0, 50.0, 60, frames=1500, seed=11)
    src = tmp_path / "contours.nc"
    _write_contours_nc(src, r, 0.5)
    out = tmp_path / "flicker.nc"
    p = _cli("flicker", src, "-o", out, "--l-max", 60)
    assert p.returncode == 0, p.stderr
    line = p.stdout.strip()
    assert "\n" not in line and line.startswith("kappa = ") and " kT, sigma_bar = " in line
    with xr.open_dataset(out) as ds:
        k, dk = float(ds.kappa), float(ds.kappa_error)
        s, dsb = float(ds.sigma_bar), float(ds.sigma_bar_error)
        assert ds.attrs["l_max"] == 60 and ds.attrs["q_min"] == 5 and ds.attrs["frames"] == 1500
        assert ds.attrs["radius_normalisation"] == "contour"
        assert ds.kappa_J.attrs["units"] == "J" and ds.tension.attrs["units"] == "N m-1"
        assert ds.mean_radius.attrs["units"] == "um" and ds.flicker_variance.dims == ("q",)
        assert int(ds.q_fit[0]) == 5 and int(ds.q_fit[-1]) <= 20
    print(f"law contours via the command: kappa {k:.3f} +- {dk:.3f}, sigma_bar {s:.2f} +- {dsb:.2f}")
    assert abs(k - 20.0) < 3.5 * dk and abs(s - 50.0) < 3.5 * dsb
    before = out.read_bytes()
    p = _cli("flicker", src, "-o", out)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "--overwrite" in p.stderr
    assert out.read_bytes() == before
    for args, field in ((("--q-max", 3), "--q-max"), (("--exposure", 0.01), "--viscosity"),
                        (("--exposure", 1.0, "--viscosity", 1.0), "--exposure"), (("--l-max", 10), "--l-max"),
                        (("--radius", "membrane"), "--radius")):
        p = _cli("flicker", src, "-o", tmp_path / "other.nc", *args)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and field in p.stderr, p.stderr
        assert not (tmp_path / "other.nc").exists()


def test_exposure_correction_makes_the_fit_unbiased_and_the_uncorrected_fit_is_off_by_the_predicted_amount():
    """4000 camera frames (studies/flicker_bias.py: exact OU modes, each frame the exact average over its 20 ms
    exposure = the frame interval; kappa = 20 kT, sigma_bar = 20, R = 10 um, eta = 1 mPa s, tau_20 = 8 ms): the
    corrected fit within 3.5 standard errors of the truth; the uncorrected fit within 3.5 standard errors of the
    fit of the expected averaged spectrum (the model times the exposure factors, with the data's relative errors:
    a wrong model's best fit depends on the weights) by the uncorrected model (the predicted bias), and that bias more than 20 standard errors (the correction matters)."""
    import flicker_bias as fb

    from harmonicvesicle.measured.flicker import Camera, FlickerSpectrum, model_spectrum

    dt = 0.02
    r = fb.camera_contours(20.0, 20.0, frames=4000, interval_s=dt, exposure_s=dt, seed=5)
    plain, corr = fb.fit_both(r, dt, dt)
    assert abs(corr.kappa_kT - 20.0) < 3.5 * corr.kappa_error and abs(corr.sigma_bar - 20.0) < 3.5 * corr.sigma_bar_error
    cam = Camera(exposure_s=dt, **fb.CAMERA)
    q = np.arange(25)
    expect = np.zeros(25)
    expect[2:] = model_spectrum(q[2:], 20.0, 20.0, 30, cam, fb.RADIUS_UM)
    spec = fluctuation_spectrum(r, dt, q_hi=24)
    err = expect * np.divide(spec.variance_error, spec.variance, out=np.ones(25), where=spec.variance > 0)
    pred = fit_flicker(FlickerSpectrum(q=q, variance=expect, variance_error=err, autocorrelation_frames=np.ones(25),
                                       independent_samples=np.ones(25), mean_radius_um=fb.RADIUS_UM, frames=1,
                                       frame_interval_s=dt), q_min=2, q_max=20, l_max=30)
    print(f"exposure {dt} s: corrected kappa {corr.kappa_kT:.2f} +- {corr.kappa_error:.2f}, sigma_bar "
          f"{corr.sigma_bar:.1f} +- {corr.sigma_bar_error:.1f}; uncorrected {plain.kappa_kT:.2f} +- "
          f"{plain.kappa_error:.2f} (predicted {pred.kappa_kT:.2f}), {plain.sigma_bar:.2f} (predicted {pred.sigma_bar:.2f})")
    assert abs(plain.kappa_kT - pred.kappa_kT) < 3.5 * plain.kappa_error
    assert abs(plain.sigma_bar - pred.sigma_bar) < 3.5 * plain.sigma_bar_error
    assert pred.kappa_kT - 20.0 > 20 * plain.kappa_error


def _draw_frames(radius_um, pixel_um, size, blur_px, noise, seed):
    """Frames (n, size, size) uint16: a dark disk (interior 0.6 of the background) bounded by each contour,
    4 x 4 supersampled coverage, a Gaussian blur of blur_px, Gaussian pixel noise of sd noise x background."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    n_phi = radius_um.shape[1]
    sub = (np.arange(4 * size) + 0.5) / 4 - size / 2
    X, Y = np.meshgrid(sub, sub)
    rho, ang = np.hypot(X, Y) * pixel_um, np.mod(np.arctan2(-Y, X), 2 * np.pi)   # y up, against the rows
    j = ang * n_phi / (2 * np.pi)
    j0 = np.floor(j).astype(int) % n_phi
    f = j - np.floor(j)
    out = np.empty((radius_um.shape[0], size, size), dtype=np.uint16)
    for k, r in enumerate(radius_um):
        edge = (1 - f) * r[j0] + f * r[(j0 + 1) % n_phi]
        inside = (rho < edge).reshape(size, 4, size, 4).mean(axis=(1, 3))
        img = 20000.0 * (1 - 0.4 * inside)
        img = ndimage.gaussian_filter(img, blur_px, mode="nearest")
        out[k] = np.clip(np.rint(img + rng.normal(0, noise * 20000.0, img.shape)), 0, 65535)
    return out


def test_flicker_of_frames_drawn_independently_recovers_kappa_at_low_q(tmp_path):
    """600 law contours (kappa = 10 kT, sigma_bar = 20, l_max 40, R = 8 um) drawn as frames here (0.1 um pixels,
    blur 1 px, noise 0.01), then ``flicker --q-min 2 --q-max 8``: the blur and the analysis's 1 px smoothing
    shrink A_q by (s^2/2)(q^2 - 1)/R^2 <= 0.5 % at q = 8 (R = 80 px, s^2 = 2 px^2), a bias of kappa below
    0.6 %, a sixth of its standard error (~3.5 %); kappa within 3.5 standard errors and sigma_bar within 3.5."""
    import tifffile

    r = law_contours(10.0, 20.0, 40, frames=600, seed=23, r0=8.0)
    frames = _draw_frames(r, 0.1, 200, 1.0, 0.01, seed=2)
    src = tmp_path / "frames.tif"
    tifffile.imwrite(src, frames)
    out = tmp_path / "flicker.nc"
    p = _cli("flicker", src, "-o", out, "--pixel-size", 0.1, "--frame-interval", 1.0, "--q-min", 2, "--q-max", 8,
             "--l-max", 40)
    assert p.returncode == 0, p.stderr
    with xr.open_dataset(out) as ds:
        k, dk, s, dsb = (float(ds[v]) for v in ("kappa", "kappa_error", "sigma_bar", "sigma_bar_error"))
        assert ds.attrs["noise_floor_kind"] == "predicted" and int(ds.q_fit[-1]) == 8
    print(f"frames drawn here: kappa {k:.2f} +- {dk:.2f} (10), sigma_bar {s:.1f} +- {dsb:.1f} (20)")
    assert abs(k - 10.0) < 3.5 * dk and abs(s - 20.0) < 3.5 * dsb


def _rest_scene(tmp_path, excess_area, ensemble, duration_s, seed):
    from harmonicvesicle.config.scene import load_scene

    text = f"""
name = "rest"
[vesicle]
radius_um = 10.0
excess_area = {excess_area}
viscosity_contrast = 1.0
bending_rigidity_kT = 25.0
[medium]
viscosity_mPa_s = 1.0
temperature_K = 295.0
[[flow]]
duration_s = {duration_s}
strain_rate_per_s = 0.0
[model]
q_max = 6
odd_modes = true
noise = true
[run]
ensemble = {ensemble}
seed = {seed}
sample_interval_s = 2.0
[output]
path = "{tmp_path / f'rest_{excess_area}.nc'}"
modes = true
q_obs = 8
"""
    f = tmp_path / f"rest_{excess_area}.toml"
    f.write_text(text)
    return load_scene(f)


def _run_sections_and_modes(scene, skip=25):
    """(radius rows about the centroid with a NaN row between realisations, the projection of the run's own mode
    variances onto the section, per q (c_q units), the run's mean tension)."""
    from harmonicvesicle.observe import contour_observables, equatorial_factor, equatorial_radius
    from harmonicvesicle.runtime import run_scene

    path = run_scene(scene, overwrite=True)
    with xr.open_dataset(path) as ds:
        lm = np.stack([ds.mode_l.values, ds.mode_m.values], 1)
        u = ds.modes.values[:, skip:]
        tension = float(np.nanmean(ds.tension.values[:, skip:]))
        r0 = float(ds.attrs["r0_um"])
    phi = 2 * np.pi * np.arange(256) / 256
    rows = [contour_observables(equatorial_radius(lm, ue, phi, r0), 8).radius for ue in u]
    radius = np.concatenate([np.vstack([x, np.full((1, 256), np.nan)]) for x in rows])
    R = float(np.nanmean(radius))
    du = u - u.mean(axis=1, keepdims=True)
    var = np.mean(du ** 2, axis=(0, 1))
    proj = np.zeros(9)
    for q in range(2, 9):
        sel = np.abs(lm[:, 1]) == q
        proj[q] = (r0 / R) ** 2 * sum(equatorial_factor(int(l), q) ** 2 * v / 2 for (l, _), v in zip(lm[sel], var[sel]))
    return radius, proj, tension


def test_flicker_of_a_run_at_rest_measures_the_projection_of_the_runs_own_mode_spectrum(tmp_path):
    """A zero-flow run (q_max 6, Delta 0.03, kappa 25 kT, 2 realisations x 2000 s sampled every 2 s): the section
    spectrum flicker measures equals sum_l K_lq^2 <a_l,+-q^2>/2 of the run's own modes (the same samples; the two
    differ at second order in the amplitudes, ~ Delta, and through the centroid), within one standard error at
    q = 2..6; and 0 at q = 7, 8 (above the truncation, within 1e-3 of the q = 6 value). The fit with
    l_max = q_max = 6 is printed beside the scene's kappa and the run's mean tension: the fixed-area law of 45 modes
    is not the Gaussian law of a given tension (docs/flicker.md, the zero-flow runs)."""
    radius, proj, tension = _run_sections_and_modes(_rest_scene(tmp_path, 0.03, 2, 2000.0, 3))
    spec = fluctuation_spectrum(radius, 2.0, q_hi=8)
    for q in range(2, 7):
        assert abs(spec.variance[q] - proj[q]) < spec.variance_error[q], q
    assert np.all(spec.variance[7:9] < 1e-3 * spec.variance[6])
    fit = fit_flicker(spec, q_min=2, q_max=6, l_max=6)
    print(f"run at rest, Delta 0.03: kappa {fit.kappa_kT:.2f} +- {fit.kappa_error:.2f} (scene 25), sigma_bar "
          f"{fit.sigma_bar:.2f} +- {fit.sigma_bar_error:.2f} (run's mean tension {tension:.2f}), chi2/dof "
          f"{fit.reduced_chi_square:.2f}")
