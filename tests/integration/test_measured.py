"""Measured vesicles end to end: a simulated run rendered as microscope frames at several noise levels
(``harmonicvesicle render``), analysed (``harmonicvesicle analyse``), against the run's own contours.

The error bounds are derived from the pixel noise, not tuned:

* What the analysis should find. It cuts the Gaussian-smoothed (1 px) flat field at half the interior
  contrast, -c/2. The render's PSF (1.5 px) is a 2-D Gaussian too, so the level set is that of one Gaussian blur
  of s_b^2 = 1.5^2 + 1 px^2. Across a straight edge the drawn profile P (render.edge_profile) smoothed by 1 px
  crosses -c/2 at d0 (a root of edge_profile(d, extra_blur = 1) = -c/2, about -1 px with the halo); a 2-D blur
  of a curved edge moves the level set by -(s_b^2/2) kappa' along the normal, kappa' = kappa/(1 + kappa d0) the
  curvature of the level set's parallel curve (second order in s_b; on a disc of 40 px the remainder against
  the 2-D convolution is 2e-4 px at s_b 1.5 px: tests/integration/test_render_blur.py). The expected contour
  is therefore the run's equatorial section moved along its normal by d0 - (s_b^2/2) kappa'(phi); its theta
  and A_q come from the same observer (observe.contour_observables).
* The noise. White pixel noise of standard deviation sigma (in units of the background; the illumination
  gradient lowers the background at the vesicle by at most g R_max / L, so sigma / (1 - g R_max / L) is
  used; 16-bit quantisation adds 1/sqrt(12) count) smoothed by s has the variance sigma^2 / (4 pi s^2) and
  the correlation exp(-D^2 / (4 s^2)); it moves the contour along its normal by dn / g, g the slope of the
  smoothed profile at d0. So the radius samples of the contour get the covariance
  C_jk = sigma^2 / (4 pi s^2 g^2) exp(-D_jk^2 / (4 s^2)) / (cos psi_j cos psi_k) (D the arc length between
  samples j and k, psi the angle between normal and radius), and any observable f (theta, A_2 .. A_6) the
  variance J C J^T to first order, J its derivative with respect to the radius samples (analytic, on
  every 3rd frame; checked against finite differences through the observer).
* The bound: |f_measured - f_expected| <= 5 sd (a Gaussian deviation beyond 5 sd has probability 6e-7;
  1440 values are checked: a false failure has probability 8e-4). It neglects the pipeline's deterministic error, which the noise-free
  check measures and requires below 0.1 of the smallest bound.
* The noise floor. In <A_q^2> the noise adds V_q = p^2 sigma^2 I / (8 pi^(5/2) s g^2) exp(-(q s/R)^2)
  (I the integral of ds/rho^2 along the contour; measured.predicted_noise_floor); beyond the run's q_max
  (6) the section's own A_q are tiny, so at q = 9..16 the measured excess over the expected spectrum is
  the floor. It must agree with V_q (sigma the noise at the mean background) within 5 standard errors of
  its mean over the frames, the analysis's own prediction from the pixel noise and edge slope it measures
  within 10 %, and the level that the analysis estimates from the measured spectrum alone
  (contour_noise_floor) within 30 %.
"""

import math
import textwrap

import numpy as np
import pytest
import xarray as xr
from scipy.optimize import brentq

from harmonicvesicle.cli import main
from harmonicvesicle.measured import (DetectionSettings, analyse_frames, contour_length_factor, open_frames,
                                      polar_radius, predicted_noise_floor, write_measured)
from harmonicvesicle.observe.section import contour_observables
from harmonicvesicle.plots.render import BACKGROUND_COUNTS, RenderSettings, edge_profile, render_sections, run_sections, \
    write_stack
from harmonicvesicle.runtime.run import run_scene
from harmonicvesicle.config.scene import load_scene, with_output

pytest.importorskip("skimage")
pytest.importorskip("tifffile")

# TT then TU, one realisation, 120 records per segment, the modes kept (render needs the shape)
SCENE = """
name = "measured-e2e"
[vesicle]
radius_um = 10.0
excess_area = 0.64
viscosity_contrast = 1.0
bending_rigidity_kT = 25.0
[medium]
viscosity_mPa_s = 10.0
temperature_K = 295.0
[[flow]]
duration_s = 60.0
S = 30.0
Lambda = 0.57
[[flow]]
duration_s = 60.0
S = 30.0
Lambda = 3.0
[model]
q_max = 6
odd_modes = true
noise = true
[run]
ensemble = 1
seed = 3
sample_interval_s = 0.5
[output]
path = "run.nc"
modes = true
q_obs = 16
"""

NOISE_LEVELS = (0.0, 0.01, 0.02, 0.05)
RENDER = dict(size_px=256, pixel_size_um=0.2, blur_px=1.5, contrast=0.4, halo=0.3, illumination=0.2)
SMOOTH = 1.0
BLUR2 = RENDER["blur_px"] ** 2 + SMOOTH ** 2      # px^2: the PSF (2-D) and the smoothing, one Gaussian
N_PHI = 256
QS = (2, 3, 4, 5, 6)
K_SD = 5.0
JAC_EVERY = 3


@pytest.fixture(scope="module")
def run_file(tmp_path_factory, cache):
    d = tmp_path_factory.mktemp("run")
    p = d / "scene.toml"
    p.write_text(textwrap.dedent(SCENE))
    return run_scene(with_output(load_scene(p), str(d / "run.nc")))


def _expected_contours(sections, st: RenderSettings, d0_px: float):
    """The run's sections moved along the normal by d0 - (s_b^2/2) kappa/(1 + kappa d0) (px), as radius about the
    centroid."""
    p = st.pixel_size_um
    out = np.empty((sections.shape[0], N_PHI))
    for i, r in enumerate(sections):
        M = r.size
        k = np.fft.rfftfreq(M, 1.0 / M)
        rf = np.fft.rfft(r)
        r1, r2 = np.fft.irfft(1j * k * rf, M), np.fft.irfft(-(k ** 2) * rf, M)
        phi = 2 * np.pi * np.arange(M) / M
        c, s = np.cos(phi), np.sin(phi)
        tx, ty = r1 * c - r * s, r1 * s + r * c
        T = np.hypot(tx, ty)
        kappa_px = (r ** 2 + 2 * r1 ** 2 - r * r2) / (r ** 2 + r1 ** 2) ** 1.5 * p
        off = (d0_px - 0.5 * BLUR2 * kappa_px / (1.0 + kappa_px * d0_px)) * p
        rad, _ = polar_radius(np.stack([r * c + off * ty / T, r * s - off * tx / T], axis=1), N_PHI)
        out[i] = rad
    return out


def _observables(radius):
    ob = contour_observables(radius, 16)
    return np.column_stack([ob.theta] + [ob.amplitudes[:, q] for q in QS])


def _jacobian(rho):
    """d(theta, A_2..A_6)/d r_j of the observer at a contour, first order, analytic; r the observer's radius
    about the area centroid (returned). A radial change dr_j moves the centroid by dc = (w/area) r_j^2
    e^{i phi_j} (w = 2 pi/M), so the radius about the new centroid changes by dr(phi) - Re(dc e^{-i phi}) +
    (r'/r) Im(dc e^{-i phi}); A_q = |r_q| changes by Re(conj(r_q) dr_q)/|r_q|, theta by Im(dJ/J)/2 with
    J = (w/4) sum r^4 e^{2 i phi} and dJ = w r_j^3 e^{2 i phi_j}."""
    m = rho.size
    phi = 2 * np.pi * np.arange(m) / m
    w = 2 * np.pi / m
    r = contour_observables(rho[None], 16).radius[0]
    k = np.fft.rfftfreq(m, 1.0 / m)
    r1 = np.fft.irfft(1j * k * np.fft.rfft(r), m)
    dc = (w / (0.5 * w * np.sum(r ** 2))) * r ** 2 * np.exp(1j * phi)
    ph = np.exp(-1j * phi)[None, :]
    D = np.eye(m) - np.real(dc[:, None] * ph) + (r1 / r)[None, :] * np.imag(dc[:, None] * ph)
    rq = np.fft.fft(r) / m
    drq = np.fft.fft(D, axis=1) / m
    dA = np.real(np.conj(rq)[None, :] * drq) / np.abs(rq)[None, :]
    J = 0.25 * w * np.sum(r ** 4 * np.exp(2j * phi))
    dth = 0.5 * np.imag(w * r ** 3 * np.exp(2j * phi) / J)
    return np.vstack([dth] + [dA[:, q] for q in QS]), r


def _unit_sd(rho, p):
    """sd of (theta, A_2..A_6) per unit of sigma_r (px) of the normal displacement, first order (J C J^T)."""
    J, r = _jacobian(rho)
    m = r.size
    k = np.fft.rfftfreq(m, 1.0 / m)
    dr = np.fft.irfft(1j * k * np.fft.rfft(r), m)
    ds = np.sqrt(r ** 2 + dr ** 2) / p * (2 * np.pi / m)              # px per sample
    s = np.concatenate([[0.0], np.cumsum(ds)[:-1]])
    L = ds.sum()
    D = np.abs(s[:, None] - s[None, :])
    D = np.minimum(D, L - D)
    cos_psi = r / np.sqrt(r ** 2 + dr ** 2)
    C = np.exp(-D ** 2 / (4 * SMOOTH ** 2)) / np.outer(cos_psi, cos_psi) * p ** 2     # um^2 per sigma_r^2
    return np.sqrt(np.einsum("ij,jk,ik->i", J, C, J))


@pytest.fixture(scope="module")
def e2e(run_file, tmp_path_factory):
    d = tmp_path_factory.mktemp("frames")
    t, sec, dt = run_sections(run_file)
    st0 = RenderSettings(**RENDER, noise=0.0)
    level = -st0.contrast / 2
    d0 = brentq(lambda x: edge_profile(x, st0, SMOOTH) - level, -5.0, 5.0)
    g = (edge_profile(d0 + 1e-5, st0, SMOOTH) - edge_profile(d0 - 1e-5, st0, SMOOTH)) / 2e-5
    expected = _expected_contours(sec, st0, d0)
    f_exp = _observables(expected)
    jac_frames = np.arange(0, sec.shape[0], JAC_EVERY)
    unit = np.array([_unit_sd(expected[i], st0.pixel_size_um) for i in jac_frames])
    out = {"t": t, "dt": dt, "expected": expected, "f_exp": f_exp, "jac_frames": jac_frames, "unit": unit,
           "d0": d0, "g": g, "levels": {}}
    r_max = float(np.nanmax(sec))
    L = RENDER["size_px"] * RENDER["pixel_size_um"]
    for noise in NOISE_LEVELS:
        st = RenderSettings(**RENDER, noise=noise, seed=7 + int(round(1000 * noise)))
        tif = d / f"frames_{noise:g}.tif"
        write_stack(render_sections(sec, st), tif, pixel_size_um=st.pixel_size_um, frame_interval_s=dt)
        rec = analyse_frames(open_frames(tif), settings=DetectionSettings(smoothing_px=SMOOTH), start_time_s=t[0])
        nc = write_measured(rec, d / f"measured_{noise:g}.nc", segments_at=[60.0], skip_fraction=0.2)
        ds = xr.load_dataset(nc)
        f_meas = np.column_stack([ds["theta"].values[0]] + [ds["A"].values[0, :, q] for q in QS])
        sigma = math.hypot(noise / (1 - st.illumination * r_max / L), 1 / math.sqrt(12) / BACKGROUND_COUNTS)
        sigma_r = sigma / (2 * math.sqrt(math.pi) * SMOOTH * g)       # px: sd of the normal displacement
        # the floor is an average along the contour: there the background is 1 + g x/L with |x| <= R_max, whose
        # mean of 1/B^2 differs from 1 by O((g R_max/L)^2) = 0.3 %; the bounds take the largest 1/B instead
        sigma_mean = math.hypot(noise, 1 / math.sqrt(12) / BACKGROUND_COUNTS)
        out["levels"][noise] = {"ds": ds, "f_meas": f_meas, "sigma": sigma, "sigma_r": sigma_r, "tif": tif, "nc": nc,
                                "A": ds["A"].values[0], "sigma_mean": sigma_mean}
    return out


def test_the_analytic_jacobian_is_the_observers_derivative(e2e):
    """The first-order derivative used by the bounds equals central finite differences through
    observe.contour_observables (to 1e-5 of its largest entry), on the first frame of each segment."""
    for i in (0, 150):
        J, r = _jacobian(e2e["expected"][i])
        m, h = r.size, 1e-6
        X = np.repeat(r[None], 2 * m, axis=0)
        X[np.arange(m), np.arange(m)] += h
        X[m + np.arange(m), np.arange(m)] -= h
        f = _observables(X)
        Jfd = (f[:m] - f[m:]).T / (2 * h)
        assert np.all(np.abs(J - Jfd).max(axis=1) <= 1e-5 * np.abs(Jfd).max(axis=1))


def test_noise_free_pipeline_error_is_negligible_against_the_bounds(e2e):
    """At zero pixel noise (16-bit quantisation only) the measured theta and A_2..A_6 equal the expected
    ones to within 0.1 of the smallest bound used at the noise levels (the bounds neglect this error)."""
    lv = e2e["levels"][0.0]
    err = np.abs(lv["f_meas"] - e2e["f_exp"])
    smallest = K_SD * min(e2e["levels"][n]["sigma_r"] for n in NOISE_LEVELS if n > 0) * e2e["unit"].min(axis=0)
    print("\nnoise 0: max |err| (theta rad, A_2..A_6 um) " + ", ".join(f"{v:.2g}" for v in err.max(axis=0))
          + "; smallest bound " + ", ".join(f"{v:.2g}" for v in smallest))
    assert np.all(np.isfinite(err))
    assert np.all(err.max(axis=0) < 0.1 * smallest), (err.max(axis=0), smallest)


@pytest.mark.parametrize("noise", [n for n in NOISE_LEVELS if n > 0])
def test_theta_and_A_q_recovered_within_the_noise_bounds(e2e, noise):
    """Every 3rd frame: |theta, A_q measured - expected| <= 5 sd, sd from the pixel noise by first-order
    propagation (module docstring). And the bound is not vacuous: the rms error is at least a third of the
    rms sd (the noise is really there and the bound is of its size)."""
    lv = e2e["levels"][noise]
    fr = e2e["jac_frames"]
    sd = lv["sigma_r"] * e2e["unit"]                                   # (frames, 6)
    err = np.abs(lv["f_meas"][fr] - e2e["f_exp"][fr])
    assert np.all(np.isfinite(err))
    ratio = err / sd
    names = ["theta"] + [f"A_{q}" for q in QS]
    worst = {n: float(ratio[:, k].max()) for k, n in enumerate(names)}
    rms = np.sqrt(np.mean(ratio ** 2, axis=0))
    print(f"\nnoise {noise:g}: 5 sd = " + ", ".join(f"{n} {K_SD * np.median(sd[:, k]):.2g}" for k, n in
                                                  enumerate(names))
          + "; max |err|/sd " + ", ".join(f"{n} {worst[n]:.2f}" for n in names)
          + "; rms |err|/sd " + ", ".join(f"{n} {v:.2f}" for n, v in zip(names, rms)))
    assert np.all(ratio <= K_SD), worst
    assert np.all(rms > 1 / 3), dict(zip(names, rms))


@pytest.mark.parametrize("noise", [0.01, 0.02, 0.05])
def test_contour_noise_floor_reproduced_and_estimated(e2e, noise):
    """At q = 9..16 the excess of the measured <A_q^2> over the expected one is the predicted floor V_q
    (within 5 standard errors of its frame mean, the prediction from the known sigma and profile slope,
    and, within 10 %, the analysis's own prediction from the pixel noise and edge slope it measured), and
    the floor estimated from the measured spectrum alone is within 30 % of it, in both segments."""
    from harmonicvesicle.plots.report import analysis_window

    lv = e2e["levels"][noise]
    ds = lv["ds"]
    t = ds["time"].values
    A_exp = contour_observables(e2e["expected"], 16).amplitudes
    q = np.arange(17)
    hi = q >= 9
    p = RENDER["pixel_size_um"]
    for j in range(2):
        sel = analysis_window(t, float(ds["segment_start_s"][j]), float(ds["segment_end_s"][j]), 0.2)
        R_px = float(np.mean(A_exp[sel, 0])) / p
        w = np.exp(-(q * SMOOTH / R_px) ** 2)
        V = predicted_noise_floor(q, pixel_noise=lv["sigma_mean"], edge_slope=e2e["g"], smoothing_px=SMOOTH,
                                  radius_px=R_px, pixel_size_um=p,
                                  length_factor=contour_length_factor(e2e["expected"][sel], p))
        excess = (lv["A"][sel] ** 2 - A_exp[sel] ** 2)[:, hi] / w[hi]   # per frame, in units of V_0
        direct = float(excess.mean())
        se = float(excess.mean(axis=1).std(ddof=1) / math.sqrt(sel.sum()))
        assert abs(direct - V[0]) <= K_SD * se, (j, direct, V[0], se)
        own = float(ds["contour_noise_floor_predicted"].values[0, j, 0])
        est = float(ds["contour_noise_floor"].values[0, j])
        print(f"\nnoise {noise:g} segment {j}: floor V_0 direct {direct:.4g} +- {se:.2g}, predicted {V[0]:.4g}, "
              f"the analysis's prediction {own:.4g} ({own / direct - 1:+.1%}), estimated from the spectrum "
              f"{est:.4g} ({est / direct - 1:+.1%}) um^2")
        assert abs(own / direct - 1) < 0.10, (j, own, direct)
        assert abs(est / direct - 1) < 0.30, (j, est, direct)


def test_regime_and_segment_statistics_match_the_run(e2e, run_file):
    """The measured file's regime per segment (the experiments' rule) is the run's at every noise level, no
    frame is missing, and the segment's mean theta is the frame mean of the measured theta (the run's
    analysis on the measured records)."""
    from harmonicvesicle.plots.report import analysis_window

    run = xr.load_dataset(run_file)
    for noise, lv in e2e["levels"].items():
        ds = lv["ds"]
        assert ds["regime"].values.tolist() == run["regime"].values.tolist(), noise
        assert int(ds.attrs["frames_missing"]) == 0 and not np.any(ds["frame_missing"].values)
        for j in range(2):
            sel = analysis_window(ds["time"].values, float(ds["segment_start_s"][j]), float(ds["segment_end_s"][j]),
                                  0.2)
            assert ds["theta_mean"].values[0, j] == pytest.approx(ds["theta"].values[0, sel].mean(), rel=1e-12)


def test_report_and_compare_read_the_measured_file(e2e, run_file, tmp_path, capsys):
    """`harmonicvesicle report` reads the measured file; `harmonicvesicle compare` writes the figure and the
    text with the noise floor, the model's eps(q) and both regimes."""
    pytest.importorskip("matplotlib")
    nc = e2e["levels"][0.02]["nc"]
    assert main(["report", str(nc), "--out", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "spectra.png").exists() and (tmp_path / "rep" / "summary.txt").exists()
    assert main(["compare", str(run_file), str(nc), "--out", str(tmp_path / "cmp"), "--run-segment", "1",
                 "--measured-segment", "1"]) == 0
    txt = (tmp_path / "cmp" / "compare.txt").read_text()
    assert (tmp_path / "cmp" / "compare.png").stat().st_size > 10000
    assert "contour-noise floor" in txt and "eps(q) model" in txt and "TU" in txt
    capsys.readouterr()


def test_the_measured_file_has_the_run_layout(e2e, run_file):
    """Every variable of the run is in the measured file with the same dimensions and units, except what
    only a simulation has (the modes and their projections, the energy monitor)."""
    run = xr.load_dataset(run_file)
    ds = e2e["levels"][0.02]["ds"]
    simulation_only = {"mode", "mode_l", "mode_m", "modes", "eps_projected_simulated", "step_halvings",
                       "ensemble_eps_projected_simulated", "energy_expansion_error", "area_expansion_error",
                       "energy_expansion_error_max"}
    missing = set(run.variables) - set(ds.variables) - simulation_only
    assert not missing, missing
    for v in set(run.variables) & set(ds.variables):
        assert run[v].dims == ds[v].dims and run[v].attrs.get("units") == ds[v].attrs.get("units"), v
    assert int(ds.attrs["complete"]) == 1 and ds.attrs["Conventions"] == run.attrs["Conventions"]
