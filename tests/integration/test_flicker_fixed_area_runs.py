"""Flicker spectroscopy of the project's own zero-flow runs with the fixed-area law as the model
(harmonicvesicle/measured/flicker_fixed_area.py; docs/flicker.md, the zero-flow runs).

Oracle: the run's scene (kappa 25 kT, the excess area Delta held exactly by the dynamics) and the tension the run
records. A run at rest with q_max 6 (45 modes) samples delta(A - A0) exp(-F/kT), whose section spectrum the
fixed-area law gives exactly for the quadratic energy; the run's cubic energy and area change the degree
variances at relative order Delta (not resolved at Delta 0.01, 0.03 by the 1 % errors of the degree variances of
2 x 2000 s; at 0.1 l = 4 is 3.3 % high), and its exponential-Euler step at the step it chooses itself (2/112 s)
raises the l = 5, 6 variances by 3.5, 3.3 %, at 2/224 s by 2.4, 2.1 %, at 2/448 s by 0.0, 0.5 % (Delta 0.03; the O(h)
bias of the sampled law; docs/flicker.md): the runs here use 2/448 s.
The recorded tension is the dynamics' Lagrange multiplier with its Ito part, whose mean is the law's
mean tension plus (kT/kappa) E[w.H w/g^2] (flicker_fixed_area.recorded_tension).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from test_flicker import _rest_scene, _run_sections_and_modes
from harmonicvesicle.config.scene import load_scene
from harmonicvesicle.measured.flicker import fit_flicker, fluctuation_spectrum, integrated_autocorrelation
from harmonicvesicle.measured.flicker_fixed_area import fit_flicker_fixed_area, recorded_tension

STEPS_PER_SAMPLE = 448               # step 2/448 s: a quarter of the run's own choice, its law's bias below 1 %


def _run_at_rest(tmp_path, delta, ensemble=2, duration_s=2000.0, seed=3):
    """(section radius rows, the run's mean recorded tension, its standard error): the zero-flow scene of
    test_flicker with the step fixed at 2/STEPS_PER_SAMPLE s; the tension's error from its integrated
    autocorrelation time over the realisations (the first 25 samples, 50 s, left out as in test_flicker)."""
    _rest_scene(tmp_path, delta, ensemble, duration_s, seed)
    f = tmp_path / f"rest_{delta}.toml"
    f.write_text(f.read_text().replace("sample_interval_s = 2.0",
                                       f"sample_interval_s = 2.0\nstep_s = {2.0 / STEPS_PER_SAMPLE!r}"))
    radius, _, tension = _run_sections_and_modes(load_scene(f))
    with xr.open_dataset(tmp_path / f"rest_{delta}.nc") as ds:
        t = ds.tension.values[:, 25:]
    tau = integrated_autocorrelation(t)
    return radius, tension, float(np.std(t) * math.sqrt(tau / t.size))


@pytest.mark.slow
@pytest.mark.parametrize("delta", [0.01, 0.03])
def test_the_fixed_area_fit_of_a_run_at_rest_recovers_kappa_and_the_runs_tension(tmp_path, delta):
    """Two tensions at fixed kappa (Delta 0.01: sigma_bar about 64; 0.03: about 8.4), each 2 realisations x 2000 s
    sampled every 2 s at the step 2/448 s (slow: the two ran in 64 s at a load of about 2, up to 130 s each on a
    loaded 2-core machine): the fixed-area
    fit (q 2..6, l_max 6) gives kappa within 3.5 of its stated standard errors of the scene's 25 kT and Delta within
    3.5 of its of the scene's; the law's prediction of the recorded tension at the fitted (kappa, Delta) within 3.5
    combined standard errors (the fit's mean-tension error and the run's) of the run's mean tension; and at the
    scene's own (kappa, Delta), where only the run's error (0.1 .. 0.2) and the step's bias remain, within 3.5 of the
    run's standard error (the step's bias of the tension: at Delta 0.03 -0.69, -0.43, -0.07 at 2/112, 2/224, 2/448 s;
    docs/flicker.md). The one-tension Gaussian fit of the same spectrum is printed beside it."""
    radius, tension, tension_se = _run_at_rest(tmp_path, delta)
    spec = fluctuation_spectrum(radius, 2.0, q_hi=8)
    fit = fit_flicker_fixed_area(spec, l_max=6)
    gauss = fit_flicker(spec, q_min=2, q_max=6, l_max=6)
    predicted, _ = recorded_tension(fit.kappa_kT, fit.excess_area, 6)
    at_scene, _ = recorded_tension(25.0, delta, 6)
    print(f"Delta {delta}: fixed-area fit kappa {fit.kappa_kT:.2f} +- {fit.kappa_error:.2f} kT, Delta "
          f"{fit.excess_area:.4f} +- {fit.excess_area_error:.4f}, mean tension {fit.mean_tension:.2f} +- "
          f"{fit.mean_tension_error:.2f} (recorded: predicted {predicted:.2f}, at the scene {at_scene:.2f}; run "
          f"{tension:.2f} +- {tension_se:.2f}), chi2/dof {fit.reduced_chi_square:.2f}; Gaussian fit kappa "
          f"{gauss.kappa_kT:.2f} +- {gauss.kappa_error:.2f}, sigma_bar {gauss.sigma_bar:.2f} +- {gauss.sigma_bar_error:.2f}")
    assert abs(fit.kappa_kT - 25.0) < 3.5 * fit.kappa_error
    assert abs(fit.excess_area - delta) < 3.5 * fit.excess_area_error
    assert abs(predicted - tension) < 3.5 * math.hypot(fit.mean_tension_error, tension_se)
    assert abs(at_scene - tension) < 3.5 * tension_se


def test_the_flicker_command_fits_the_fixed_area_law_with_modes_l_max(tmp_path):
    """3000 contours drawn from the fixed-area law itself (kappa 25 kT, Delta 0.03, the 45 modes of q_max 6: the
    module's exact weighted ray samples resampled by their weights from a pool of 200 000, each mode's sign random,
    which the law's symmetry under x_i -> -x_i makes exact; the equator by scipy's harmonics, test_flicker_law) in a
    netCDF contour file -> ``flicker --modes-l-max 6 --q-min 2 --q-max 6``: kappa within 3.5 stated standard errors of
    25 and sigma_bar (the law's mean tension) within 3.5 of its of the law's 7.680; the notes name the law and
    Delta; --exposure longer than the frame interval and --modes-l-max 1 are one-line errors."""
    from test_flicker import _cli, _write_contours_nc
    from test_flicker_law import real_harmonics_on_equator

    from harmonicvesicle.measured.flicker_fixed_area import fixed_area_moments, ray_samples

    u2, p, deg = ray_samples(25.0, 0.03, 6, n=200_000, seed=4)
    rng = np.random.default_rng(5)
    pick = rng.choice(p.size, 3000, p=p / p.sum())
    u = np.sqrt(u2[pick]) * rng.choice([-1.0, 1.0], size=(3000, deg.size))
    ls, B = real_harmonics_on_equator(6)
    assert np.array_equal(ls, deg)
    src = tmp_path / "contours.nc"
    _write_contours_nc(src, 10.0 * (1.0 + u @ B.T), 1.0)
    out = tmp_path / "flicker.nc"
    r = _cli("flicker", src, "-o", out, "--modes-l-max", 6, "--q-min", 2, "--q-max", 6)
    assert r.returncode == 0, r.stderr
    law = fixed_area_moments(25.0, 0.03, 6).mean_tension
    with xr.open_dataset(out) as ds:
        k, dk, s, dsb = (float(ds[v]) for v in ("kappa", "kappa_error", "sigma_bar", "sigma_bar_error"))
        notes = ds.attrs["notes"]
    print(f"fixed-area law contours via the command: kappa {k:.2f} +- {dk:.2f} (25), sigma_bar {s:.2f} +- {dsb:.2f} "
          f"(law {law:.3f}); {notes}")
    assert abs(k - 25.0) < 3.5 * dk and abs(s - law) < 3.5 * dsb
    assert "fixed-area law of the modes l = 2..6" in notes and "Delta = " in notes
    for args, field in ((("--exposure", 2.0, "--viscosity", 1.0), "--exposure"), (("--modes-l-max", 1), "--modes-l-max")):
        extra = ("--modes-l-max", 6) if field == "--exposure" else ()
        r = _cli("flicker", src, "-o", tmp_path / "other.nc", "--q-min", 2, "--q-max", 6, *extra, *args)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and field in r.stderr, r.stderr


def test_the_flicker_command_applies_the_fixed_area_laws_exposure_correction(tmp_path):
    """The exposure study's run (studies/flicker_fixed_area_exposure.py: zero flow, kappa 25 kT, R 10 um, q_max 6,
    Delta 0.03, the step 0.004 s, recorded every 0.02 s, seed 5), one realisation of 600 s after 20 s, cut into
    frames every 2 s, each the section averaged over 0.24 s (tau_6 = 0.13 s, tau_2 = 1.6 s), in a netCDF contour
    file -> ``flicker --modes-l-max 6 --q-min 2 --q-max 6`` with and without ``--exposure 0.24 --viscosity 1``.
    Required: with the correction kappa within 3.5 stated standard errors of 25 kT and Delta (the notes') within
    3.5 of its of 0.03; without it both more than 3.5 of theirs off (the exposure's bias is measurable at these
    frames: the study's 1502 frames put it at +19 and -25 standard errors); the correction applied once: the two
    files' spectra are the same (the camera enters the model only) and the corrected file's kappa and mean
    tension are fit_flicker_fixed_area(the file's spectrum, camera=) to 1e-8; the file says so
    (exposure_corrected 1, exposure_s, exposure_correction naming the fixed-area law, the notes). About 20 s."""
    import re

    import flicker_fixed_area_exposure as fe
    import flicker_rendered as frs
    from test_flicker import _cli, _write_contours_nc

    from harmonicvesicle.measured.flicker import Camera

    run = fe.exposure_run(tmp_path, 0.03, 600.0, 20.0, 1, 5)
    _, expo = fe.exposed_sections(run, 0.24, 20.0)
    expo = expo[np.all(np.isfinite(expo), axis=1)]
    src = tmp_path / "exposed.nc"
    _write_contours_nc(src, expo, fe.FRAME_S)
    fits = {}
    for name, extra in (("corrected", ("--exposure", 0.24, "--viscosity", 1.0)), ("not corrected", ())):
        out = tmp_path / f"{name.replace(' ', '_')}.nc"
        r = _cli("flicker", src, "-o", out, "--modes-l-max", 6, "--q-min", 2, "--q-max", 6, *extra)
        assert r.returncode == 0, r.stderr
        with xr.open_dataset(out) as ds:
            notes = ds.attrs["notes"]
            d, dd = (float(x) for x in re.search(r"Delta = (\S+) \+- (\S+?);", notes).groups())
            fits[name] = dict(kappa=float(ds.kappa), kappa_error=float(ds.kappa_error), delta=d, delta_error=dd,
                              sigma_bar=float(ds.sigma_bar), variance=ds.flicker_variance.values.copy(),
                              attrs=dict(ds.attrs), notes=notes)
        fits[name]["spectrum"] = frs.file_spectrum(out, True)
        f = fits[name]
        z = (f["kappa"] - 25.0) / f["kappa_error"]
        print(f"{name}: kappa {f['kappa']:.2f} +- {f['kappa_error']:.2f} ({z:+.2f}), "
              f"Delta {d:.5f} +- {dd:.2g} ({(d - 0.03) / dd:+.2f}), mean tension {f['sigma_bar']:.2f}; "
              f"exposure_correction: {f['attrs']['exposure_correction']}")
    c, u = fits["corrected"], fits["not corrected"]
    assert abs(c["kappa"] - 25.0) < 3.5 * c["kappa_error"] and abs(c["delta"] - 0.03) < 3.5 * c["delta_error"]
    assert u["kappa"] - 25.0 > 3.5 * u["kappa_error"] and 0.03 - u["delta"] > 3.5 * u["delta_error"]
    assert np.array_equal(c["variance"], u["variance"])
    again = fit_flicker_fixed_area(c["spectrum"], l_max=6, camera=Camera(0.24, 1.0, 1.0, 295.0))
    assert abs(again.kappa_kT / c["kappa"] - 1) < 1e-8 and abs(again.mean_tension - c["sigma_bar"]) < 1e-8
    assert c["attrs"]["exposure_corrected"] == 1 and c["attrs"]["exposure_s"] == 0.24
    assert c["attrs"]["exposure_correction"].startswith("fixed-area law") and "exposure 0.24 s" in c["notes"]
    assert u["attrs"]["exposure_corrected"] == 0 and u["attrs"]["exposure_correction"] == "none"
