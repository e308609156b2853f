"""The analysis of a run (issue: periods, per-realisation statistics, intermittency, steps per segment).

Known answers: synthetic tumbling and trembling signals with red noise whose periods are recovered, red
noise without a peak (NaN with a reason; false-alarm rate of the peak test), switching signals with known
dwell times, a steady negative inclination, per-segment steps equal to single-segment scenes, per-realisation
statistics equal to separate runs with the same random streams, ensemble summaries never pooled across
regimes; the default sample interval and omega_over_s in [[flow]].
"""

import math
import os

import numpy as np
import pytest
import xarray as xr
from scipy.signal import lfilter

from harmonicvesicle import ParameterError
from harmonicvesicle import analysis as an
from harmonicvesicle.analysis import legacy_burg as lb
from harmonicvesicle.observe import section as ob
from harmonicvesicle.observe.regimes import TR, TT, TU, UNDETERMINED

# ------------------------------------------------------------------ synthetic signals


def _ar1(n, phi, sd, rng):
    """Stationary AR(1) (red) noise of standard deviation sd."""
    e = rng.standard_normal(n + 2000) * sd * math.sqrt(1 - phi ** 2)
    return lfilter([1.0], [1.0, -phi], e)[2000:]


def _wrap(alpha):
    """The measured inclination of an axis at angle alpha: in [-pi/2, pi/2)."""
    return (alpha + np.pi / 2) % np.pi - np.pi / 2


def _tumbling(n, dt, period, rng, sense=-1, red=0.1, a2_red=0.3):
    """A tumbling axis (one revolution, 2 pi, per period; phase diffusion and red jitter on the angle) and
    its A_2, which peaks twice per revolution, buried in strong red noise."""
    t = np.arange(n) * dt
    alpha = 0.3 + sense * 2 * np.pi * t / period + np.cumsum(0.01 * rng.standard_normal(n)) + _ar1(n, 0.98, red, rng)
    a2 = 1.0 + 0.15 * np.cos(2 * alpha) + _ar1(n, 0.995, a2_red, rng) + 0.02 * rng.standard_normal(n)
    return _wrap(alpha), a2


def test_tumbling_period_recovered_from_the_winding_in_red_noise():
    """A tumbling signal with red noise (A_2's red noise 2 times its oscillation, AR(1) with 200-sample
    correlation): the TU period (one revolution, 2 x duration / turns of the axis) is recovered to 1 % in
    both senses of rotation, the spread of the revolutions is small, and the significance-tested spectral
    estimate (halved frequency) agrees to 2 %; Burg's highest peak of A_2, with no test against the
    floor, is taken by the red noise (the old period)."""
    dt, T = 1.0, 80.0
    for seed, sense in ((1, -1), (2, +1)):
        rng = np.random.default_rng(seed)
        theta, a2 = _tumbling(4000, dt, T, rng, sense=sense)
        assert ob.regime_from_inclination(theta) == TU
        w = an.winding_period(theta, dt)
        assert w.direction == sense and w.reason == "measured" and abs(w.turns - 100) < 1
        assert w.revolutions == int(w.turns // 2)
        assert abs(w.period / T - 1) < 0.01
        assert 0 < w.spread < 0.1 * T
        sp = an.stretch_period(theta, a2, dt, TU)
        assert sp.period == w.period and sp.method == 1 and sp.reason == 0 and sp.spread == w.spread
        assert abs(sp.spectral / T - 1) < 0.02 and sp.spectral_method in (2, 3) and sp.p_value < 1e-6
        burg = 2 / lb.dominant_frequency(a2, dt)
        assert abs(burg / T - 1) > 0.5, burg                # what the old rule reported
    rng = np.random.default_rng(3)
    theta, a2 = _tumbling(4000, dt, T, rng)
    pk = an.spectral_peak(a2, dt)
    assert pk.significant and abs(2 / pk.frequency / T - 1) < 0.02


def test_an_axis_winding_by_rotational_diffusion_gets_no_period():
    """A vesicle at rest, oriented at random: its axis angle is a random walk (rotational diffusion, here
    D = 0.02 rad^2 per sample, so it winds ~5-10 times over 4000 samples) and A_2 fluctuates as an AR(1) with
    no oscillation. The rule calls it TU and the winding gives a number, but neither theta nor A_2 has a
    significant spectral peak (the TR test, alpha 1 %): the period is NaN with the reason irregular_winding,
    on each of 10 seeds (the test's false-alarm rate is at most 2.3 % at alpha 1 %, so a pass of all 10
    fails with a chance of about 0.2 at worst; the seeds are fixed). A regular rotation with the same noise
    keeps its winding period."""
    dt, n = 1.0, 4000
    kept = 0
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        psi = np.cumsum(rng.normal(0.0, math.sqrt(2 * 0.02), n))
        theta = np.angle(np.exp(2j * psi)) / 2                       # the axis angle in (-pi/2, pi/2]
        a2 = 1.0 + lfilter([1.0], [1.0, -0.95], rng.normal(0.0, 0.05, n))
        w = an.winding_period(theta, dt)
        sp = an.stretch_period(theta, a2, dt, TU)
        if w.reason == "measured":
            kept += 1
            assert math.isnan(sp.period) and an.PERIOD_REASONS[sp.reason] == "irregular_winding", (seed, sp)
    assert kept >= 5                                                # the winding alone would have given a period
    theta, a2 = _tumbling(n, dt, 80.0, np.random.default_rng(7))
    sp = an.stretch_period(theta, a2, dt, TU)
    assert an.PERIOD_REASONS[sp.reason] == "measured" and abs(sp.period / 80.0 - 1) < 0.01


def test_trembling_period_recovered_in_red_noise():
    """theta oscillating about a small mean (TR by the rule) with phase diffusion and red noise, A_2 with
    the same period plus red noise: the TR period is 1/f of the significant spectral peak, within 2 %."""
    rng = np.random.default_rng(4)
    dt, T, n = 1.0, 50.0, 3000
    t = np.arange(n) * dt
    ph = 2 * np.pi * t / T + np.cumsum(0.02 * rng.standard_normal(n))
    theta = 0.05 + 0.3 * np.sin(ph) + _ar1(n, 0.97, 0.1, rng)
    a2 = 1.0 + 0.1 * np.cos(ph) + _ar1(n, 0.99, 0.15, rng)
    assert ob.regime_from_inclination(theta) == TR
    sp = an.stretch_period(theta, a2, dt, TR)
    assert sp.reason == 0 and sp.method in (2, 3) and abs(sp.period / T - 1) < 0.02
    assert math.isnan(sp.spread)
    s = an.summarize_stretch(theta, np.stack([np.ones(n), np.zeros(n), a2], axis=1), dt)
    assert s.period == sp.period and not s.steady_negative


def test_no_peak_gives_nan_with_a_reason():
    """Red noise alone (a TR-like theta and a red A_2): no significant peak, so no period, and the reason
    says so; a TT stretch has no period ("steady"); too short, flat or non-finite stretches say why."""
    rng = np.random.default_rng(5)
    n = 2000
    theta = 0.05 + _ar1(n, 0.97, 0.2, rng)
    a2 = 1.0 + _ar1(n, 0.99, 0.2, rng)
    assert ob.regime_from_inclination(theta) == TR
    sp = an.stretch_period(theta, a2, 1.0, TR)
    assert math.isnan(sp.period) and an.PERIOD_REASONS[sp.reason] == "no_significant_peak" and sp.method == 0
    assert math.isnan(sp.spectral) and sp.p_value >= 0.01
    pk = an.spectral_peak(a2, 1.0)
    assert not pk.significant and math.isnan(pk.frequency) and pk.reason == "no_significant_peak"
    assert math.isfinite(pk.peak_frequency) and math.isfinite(pk.ratio)
    assert an.PERIOD_REASONS[an.stretch_period(0.4 + 0.01 * theta, a2, 1.0, TT).reason] == "steady"
    assert an.spectral_peak(np.sin(np.arange(20.0)), 1.0).reason == "too_short"
    assert an.spectral_peak(np.full(500, 0.3), 1.0).reason == "flat"
    bad = a2.copy()
    bad[7] = np.nan
    assert an.spectral_peak(bad, 1.0).reason == "not_finite"
    assert an.PERIOD_REASONS[an.stretch_period(bad, bad, 1.0, TR).reason] == "not_finite"
    w = an.winding_period(0.4 + 0.01 * theta, 1.0)
    assert math.isnan(w.period) and w.reason == "too_few_revolutions"
    assert math.isnan(an.oscillation_period(a2, 1.0, TR))


@pytest.mark.parametrize("kind", ["white", "red", "red+white"])
def test_peak_test_false_alarm_rate_on_surrogates(kind):
    """The calibration of spectral_peak, re-checked: on 150 noise-only surrogates (n = 1000) the fraction
    with p < 0.05 is about 5 % (at most 10 %) and with p < 0.01 at most 4 %."""
    rng = np.random.default_rng({"white": 11, "red": 12, "red+white": 13}[kind])
    ps = []
    for _ in range(150):
        x = {"white": lambda: rng.standard_normal(1000),
             "red": lambda: _ar1(1000, 0.95, 1.0, rng),
             "red+white": lambda: _ar1(1000, 0.9, 1.0, rng) + 0.7 * rng.standard_normal(1000)}[kind]()
        ps.append(an.spectral_peak(x, 1.0, alpha=0.05).p_value)
    ps = np.array(ps)
    assert np.mean(ps < 0.05) <= 0.10 and np.mean(ps < 0.01) <= 0.04, (np.mean(ps < 0.05), np.mean(ps < 0.01))


# ------------------------------------------------------------------ intermittency

def _switching(pattern, dt, rng, shift=0):
    """theta made of dwells (regime, samples): TT a steady tilt, TR an oscillation about 0, TU a rotation."""
    parts = []
    t0 = 0
    for reg, m in pattern:
        t = (t0 + np.arange(m)) * dt
        if reg == TT:
            parts.append(0.4 + 0.02 * rng.standard_normal(m))
        elif reg == TR:
            parts.append(0.35 * np.sin(2 * np.pi * t / 50.0) + 0.02 * rng.standard_normal(m))
        else:
            parts.append(_wrap(-2 * np.pi * t / 40.0 + 0.05 * rng.standard_normal(m)))
        t0 += m
    return np.concatenate(parts)


@pytest.mark.parametrize("other", [TT, TR])
def test_switching_signal_dwell_times_recovered(other):
    """A signal that switches between TU and TT (or TR, the trembling <-> tumbling of the experiments) with
    known dwells, boundaries on the window grid (windows of 100 samples): every window's label, the dwell
    sequence and times, which dwells are censored (first and last), the fractions of time and the number
    of switches are recovered exactly."""
    rng = np.random.default_rng(21)
    dt = 2.0
    pattern = [(other, 300), (TU, 200), (other, 500), (TU, 100), (other, 400)]
    theta = _switching(pattern, dt, rng)
    iw = an.intermittency(theta, dt, 100 * dt)
    expect = np.concatenate([[r] * (m // 100) for r, m in pattern])
    assert iw.window == 200.0 and iw.labels.tolist() == expect.tolist()
    assert iw.dwell_regime.tolist() == [r for r, _ in pattern]
    assert iw.dwell_time.tolist() == [m * dt for _, m in pattern]
    assert iw.dwell_censored.tolist() == [True, False, False, False, True]
    k = {TT: 0, TR: 1}[other]
    assert iw.fractions[2] == pytest.approx(3 / 15) and iw.fractions[k] == pytest.approx(12 / 15)
    assert iw.n_switches == 4 and iw.fraction_negative == 0.0


def test_switching_signal_off_the_window_grid():
    """Dwell boundaries 30 samples off the window grid (windows of 100): every dwell is found, in order,
    with its time within one window; the number of switches is right."""
    rng = np.random.default_rng(22)
    pattern = [(TR, 330), (TU, 270), (TR, 530), (TU, 230), (TR, 440)]
    theta = _switching(pattern, 1.0, rng)
    iw = an.intermittency(theta, 1.0, 100.0)
    assert iw.dwell_regime.tolist() == [r for r, _ in pattern] and iw.n_switches == 4
    assert np.all(np.abs(iw.dwell_time - np.array([m for _, m in pattern])) <= 100.0 + 1e-9)
    assert abs(np.sum(iw.dwell_time) - theta.size) < 1e-9            # the windows tile the stretch


def test_windows_tile_the_stretch_and_flag_negative_tilts():
    """regime_windows tiles the stretch with windows whose lengths differ by at most one sample; a steady
    negative tilt is TR by the rule and flagged; non-finite windows are undetermined."""
    th = np.concatenate([np.full(250, -0.3), np.full(260, 0.3)]) + 0.01 * np.random.default_rng(0).standard_normal(510)
    lab, neg, bounds = an.regime_windows(th, 100)
    assert bounds[0] == 0 and bounds[-1] == 510 and lab.size == 5 and np.ptp(np.diff(bounds)) <= 1
    assert lab.tolist()[:2] == [TR, TR] and neg.tolist()[:2] == [True, True] and lab[-1] == TT and not neg[-1]
    th[420] = np.nan
    lab, _, _ = an.regime_windows(th, 100)
    assert lab[-1] == UNDETERMINED
    with pytest.raises(ParameterError, match="window_samples"):
        an.regime_windows(th, 1)


def test_steady_negative_inclination_is_flagged():
    """A steady negative tilt with red thermal noise is TR by the experiments' rule; it is flagged as a steady
    negative inclination and has no period ("steady"); a trembling about a negative mean (mean < -rms too,
    with a significant oscillation) is TR, not flagged, with its period."""
    rng = np.random.default_rng(31)
    n, dt = 2000, 1.0
    A = np.ones((n, 4))
    A[:, 2] = 1.0 + _ar1(n, 0.95, 0.02, rng)
    theta = -0.3 + _ar1(n, 0.95, 0.03, rng)
    s = an.summarize_stretch(theta, A, dt, window=200.0)
    assert s.regime == TR and s.steady_negative and math.isnan(s.period)
    assert an.PERIOD_REASONS[s.period_reason] == "steady" and s.windows.fraction_negative == 1.0
    t = np.arange(n) * dt
    theta = -0.3 + 0.15 * np.sin(2 * np.pi * t / 40.0) + _ar1(n, 0.9, 0.02, rng)
    s = an.summarize_stretch(theta, A, dt, window=200.0)
    assert s.regime == TR and not s.steady_negative and abs(s.period / 40.0 - 1) < 0.02


# ------------------------------------------------------------------ runs

SCENE = {
    "name": "analysis",
    "vesicle": {"radius_um": 10.0, "excess_area": 0.64, "viscosity_contrast": 1.0, "bending_rigidity_kT": 25.0},
    "medium": {"viscosity_mPa_s": 10.0, "temperature_K": 295.0},
    "flow": [{"duration_s": 200.0, "S": 30.0, "Lambda": 0.57}, {"duration_s": 200.0, "S": 30.0, "Lambda": 3.0}],
    "model": {"q_max": 4, "odd_modes": True, "noise": True},
    "run": {"ensemble": 2, "seed": 3, "sample_interval_s": 1.0, "chunk_samples": 50},
    "output": {"path": "a.nc", "modes": False, "q_obs": 8},
}


@pytest.fixture(scope="module")
def cache():
    d = os.environ.get("HARMONICVESICLE_CACHE")
    yield d


def _scene(**changes):
    from harmonicvesicle.config.scene import scene_from_dict

    d = {k: (dict(v) if isinstance(v, dict) else list(v) if isinstance(v, list) else v) for k, v in SCENE.items()}
    for key, value in changes.items():
        table, _, field = key.partition(".")
        if field:
            d[table][field] = value
        else:
            d[table] = value
    return scene_from_dict(d)


def test_per_segment_steps_equal_those_of_single_segment_scenes(cache):
    """Each segment gets its own step, chosen for its own flow: the steps of a three-segment scene (TT, TR and
    TU flows) are those of the three single-segment scenes with the same flow and sample interval, and the
    recorded step_choice is each one's own."""
    from harmonicvesicle.runtime.run import make_plan

    flows = [{"duration_s": 100.0, "S": 30.0, "Lambda": L} for L in (0.57, 1.42, 3.0)]
    plan = make_plan(_scene(flow=flows), cache_dir=cache)
    singles = [make_plan(_scene(flow=[f]), cache_dir=cache) for f in flows]
    assert plan.steps == tuple(p.steps[0] for p in singles)
    assert plan.step_choice == tuple(p.step_choice[0] for p in singles)
    assert len(set(plan.steps)) > 1          # the flows do call for different steps


def _per_realisation(ds, e):
    """Every per-realisation variable of realisation e, trimmed of its padding (window, dwell)."""
    out = {}
    for v in ds.data_vars:
        da = ds[v]
        if "realization" not in da.dims or "time" in da.dims:
            continue
        x = da.isel(realization=e)
        if "window" in x.dims:
            x = x.isel(window=slice(0, int(ds["regime_window_count"].values.max())))
        if "dwell" in x.dims:
            x = x.isel(dwell=slice(0, int(ds["dwell_count"].values[e].max())))
        out[v] = x.values
    return out


FIXED = {"run.step_s": 0.25}


def test_per_realisation_statistics_equal_separate_runs(tmp_path, cache, monkeypatch):
    """The statistics of realisation e of an ensemble run (regime, theta, periods, spectra, tension,
    intermittency, dwells: every per-realisation variable) equal those of a separate one-realisation run
    fed the same random stream: nothing is pooled across realisations (a fixed step: no pilots)."""
    import harmonicvesicle.runtime.loop as loop
    import harmonicvesicle.runtime.run as run
    from harmonicvesicle.solvers import realization_streams
    from harmonicvesicle.config.scene import with_output

    both = run.run_scene(with_output(_scene(**FIXED), str(tmp_path / "both.nc")), cache_dir=cache)
    alone = []
    for e in range(2):
        monkeypatch.setattr(loop, "realization_streams", lambda seed, n, _e=e: [realization_streams(seed, 2)[_e]])
        alone.append(run.run_scene(with_output(_scene(**FIXED, **{"run.ensemble": 1}), str(tmp_path / f"r{e}.nc")),
                                   cache_dir=cache))
    with xr.open_dataset(both) as ds:
        assert ds["A_mean"].dims == ("realization", "segment", "q")
        assert ds["regime"].values.tolist() == [[TT, TU], [TT, TU]]
        joint = [_per_realisation(ds, e) for e in range(2)]
        assert np.array_equal(ds["theta"].values[1], xr.open_dataset(alone[1])["theta"].values[0])
    for e in range(2):
        with xr.open_dataset(alone[e]) as ds:
            single = _per_realisation(ds, 0)
        assert set(single) == set(joint[e])
        for v, x in single.items():
            assert np.array_equal(x, joint[e][v], equal_nan=True), (e, v)


def test_ensemble_summaries_are_per_regime(cache):
    """With realisations in different regimes in one segment (synthetic records: two steady tilts, one
    tumbling), the ensemble summaries are means over the realisations of each regime, never pooled: the TT
    mean is the mean of the two TT realisations, the TU entries are the tumbling one's; the fractions of time
    are the mean over all realisations; the file's variables carry units and long names."""
    from harmonicvesicle.analysis import analyse
    from harmonicvesicle.runtime import make_plan

    sc = _scene(flow=[{"duration_s": 1000.0, "S": 30.0, "Lambda": 3.0}], **{"run.ensemble": 3})
    plan = make_plan(sc, cache_dir=cache)
    rng = np.random.default_rng(41)
    n = 1000
    t = np.arange(1, n + 1) * 1.0
    theta = np.stack([0.4 + 0.02 * rng.standard_normal(n), 0.5 + 0.02 * rng.standard_normal(n),
                      _wrap(-2 * np.pi * t / 60.0)])
    A = np.abs(1 + 0.05 * rng.standard_normal((3, n, 9)))
    A[2, :, 2] += 0.2 * np.cos(4 * np.pi * t / 60.0)
    tension = np.stack([np.full(n, 5.0), np.full(n, 7.0), np.full(n, -3.0)])
    out = analyse(plan.analysis, {"time": t, "theta": theta, "A": A, "tension": tension}, np.zeros((3, 3)))
    v = {k: x.values for k, x in out.variables.items()}
    assert v["regime"][:, 0].tolist() == [TT, TT, TU]
    cls = v["regime_class"].tolist()
    assert cls == [TT, TR, TU]
    assert v["ensemble_count"][0].tolist() == [2, 0, 1]
    assert v["ensemble_theta_mean"][0, 0] == pytest.approx(v["theta_mean"][:2, 0].mean())
    assert v["ensemble_theta_mean"][0, 2] == v["theta_mean"][2, 0]
    assert np.allclose(v["ensemble_A_mean"][0, 0], v["A_mean"][:2, 0].mean(axis=0))
    assert np.allclose(v["ensemble_A_fluctuation"][0, 2], v["A_fluctuation"][2, 0])
    assert v["ensemble_tension_mean"][0].tolist()[0] == 6.0 and v["ensemble_tension_mean"][0, 2] == -3.0
    assert np.isnan(v["ensemble_theta_mean"][0, 1]) and np.all(np.isnan(v["ensemble_A_mean"][0, 1]))
    assert abs(v["period"][2, 0] / 60.0 - 1) < 0.01 and v["ensemble_period"][0, 2] == v["period"][2, 0]
    assert np.isnan(v["ensemble_period"][0, 0])          # TT: steady
    assert np.allclose(v["ensemble_regime_fraction"][0], [2 / 3, 0, 1 / 3])
    for name, var in out.variables.items():
        assert isinstance(var.attrs.get("units"), str) and isinstance(var.attrs.get("long_name"), str), name
        assert len(var.dims) == np.asarray(var.values).ndim, name
    for name in ("regime", "window_regime", "dwell_regime", "regime_class"):
        assert "flag_values" in out[name].attrs and "TT_negative_psi" in out[name].attrs["flag_meanings"]


# ------------------------------------------------------------------ scenes

def test_default_sample_interval_tied_to_the_flow():
    """Without run.sample_interval_s the interval is min over the segments of min(1/s, 2 pi/omega)/20, at most
    a fiftieth of the shortest segment, rounded down to a value that divides every duration: 20 s at S = 3
    (1/s = 433 s), 2 s for three 600 s segments at S = 30, and a gcd-based value for incommensurate
    durations; given explicitly it is kept."""
    from harmonicvesicle.config.scene import default_sample_interval

    sc = _scene(flow=[{"duration_s": 16000.0, "S": 3.0, "Lambda": 2.5}], run={"ensemble": 1})
    s, w = sc.flow[0].strain_rate_per_s, sc.flow[0].vorticity_per_s
    assert min(1 / s, 2 * math.pi / w) / 20 == pytest.approx(21.65, rel=1e-3)
    assert sc.run.sample_interval_s == 20.0
    sc = _scene(flow=[{"duration_s": 600.0, "S": 30.0, "Lambda": L} for L in (0.57, 1.42, 3.0)], run={})
    assert sc.run.sample_interval_s == 2.0
    dt = default_sample_interval([(7.0, 0.5, 0.5), (3.3, 0.5, 0.5)])
    assert dt <= 0.1 and all(abs(d / dt - round(d / dt)) < 1e-9 for d in (7.0, 3.3))
    assert default_sample_interval([(600.0, 0.0, 0.0)]) == 10.0
    assert _scene().run.sample_interval_s == 1.0
    from dataclasses import replace

    built = replace(_scene(), run=replace(_scene().run, sample_interval_s=None))   # a scene built in Python
    assert built.run.sample_interval_s == default_sample_interval([(200.0, f.strain_rate_per_s, f.vorticity_per_s)
                                                                  for f in built.flow])


def test_omega_over_s_in_flow():
    """[[flow]] accepts omega_over_s: with S it sets Lambda (the four-roll mill's omega/s), with
    strain_rate_per_s the vorticity; consistent redundant fields are accepted, contradictory ones refused
    naming the fields."""
    a = _scene(flow=[{"duration_s": 200.0, "S": 3.0, "omega_over_s": 4.0}]).flow[0]
    g = _scene(flow=[{"duration_s": 200.0, "S": 3.0, "omega_over_s": 4.0}]).segment_groups()[0]
    b = _scene(flow=[{"duration_s": 200.0, "S": 3.0, "Lambda": g["Lambda"]}]).flow[0]
    assert a.vorticity_per_s / a.strain_rate_per_s == pytest.approx(4.0, rel=1e-12)
    assert a.strain_rate_per_s == pytest.approx(b.strain_rate_per_s, rel=1e-12)
    assert a.vorticity_per_s == pytest.approx(b.vorticity_per_s, rel=1e-12)
    c = _scene(flow=[{"duration_s": 200.0, "strain_rate_per_s": 0.01, "omega_over_s": 2.5}]).flow[0]
    assert c.vorticity_per_s == pytest.approx(0.025)
    _scene(flow=[{"duration_s": 200.0, "S": 3.0, "omega_over_s": 4.0, "Lambda": g["Lambda"]}])
    _scene(flow=[{"duration_s": 200.0, "shear_rate_per_s": 0.02, "omega_over_s": 1.0}])
    bad = [({"S": 3.0, "omega_over_s": 4.0, "Lambda": 1.0}, "flow[0].Lambda = 1 and flow[0].omega_over_s = 4"),
           ({"strain_rate_per_s": 0.01, "vorticity_per_s": 0.02, "omega_over_s": 3.0},
            "flow[0].vorticity_per_s = 0.02 and flow[0].omega_over_s = 3"),
           ({"shear_rate_per_s": 0.02, "omega_over_s": 2.0}, "flow[0].omega_over_s = 2 and flow[0].shear_rate_per_s"),
           ({"strain_rate_per_s": 0.0, "omega_over_s": 2.0}, "flow[0].omega_over_s needs a strain rate"),
           ({"S": 3.0}, "flow[0].Lambda (or flow[0].omega_over_s)"),
           ({"S": 3.0, "omega_over_s": -1.0}, "flow[0].omega_over_s")]
    for f, needle in bad:
        with pytest.raises(ParameterError) as err:
            _scene(flow=[{"duration_s": 200.0, **f}])
        assert needle in str(err.value), str(err.value)


def test_analysis_options_validated():
    """run.regime_window_periods (> 0) and run.period_significance (0 < p <= 0.5) are scene fields with
    defaults 2 and 0.01; out of range they are refused by name."""
    sc = _scene()
    assert sc.run.regime_window_periods == 2.0 and sc.run.period_significance == 0.01
    assert _scene(run={"regime_window_periods": 5.0}).run.regime_window_periods == 5.0
    for field, value in (("regime_window_periods", 0.0), ("period_significance", 0.9)):
        with pytest.raises(ParameterError, match=f"run.{field}"):
            _scene(run={field: value})
