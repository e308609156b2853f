"""studies/transients.py --quick: settling after an abrupt change of the flow, and the period files.

The conclusion it checks (the quick mode: q_max 4, the switch TT (Lambda 0.7) -> TR (Lambda 1.45) at S = 30,
segments of 5 flow periods P = 2 pi/omega, 2 noisy realisations): every model reaches the intended TR, the
noisy spectral model is in TR by the windowed rule (rule A: every one-period window from then on) within one
flow period of the switch in the median, while the noise-free models -- LTV and the noise-free spectral model --
need more than one and a half flow periods (they first tumble a few times, windows labelled TU, before the
small trembling cycle). The stored sweep's TU periods exceed 2 pi/omega and fall with Lambda, and LTV's tend
to it. The settling rules and the cycle detectors are checked on synthetic signals, so that they can fail
independently of the simulation.
"""

import math

import numpy as np
import pytest

import transients as tr
from harmonicvesicle.observe.regimes import TR, TT, TU


@pytest.fixture(scope="module")
def quick(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("transients")
    return tr.run(True, str(out), log=lambda m: None), out


def test_outputs_written(quick):
    import xarray as xr

    res, out = quick
    for f in ("transients.md", "transients.nc", "transient_traces.nc", "periods.nc", "transients.png",
              "periods.png"):
        assert (out / f).stat().st_size > 0, f
    with xr.open_dataset(out / "transients.nc") as ds:
        assert set(ds["model"].values) == set(tr.MODELS)
        assert ds.sizes["record"] == 2 + 1 + 1 + 1   # 2 noisy realisations, 1 noise-free, LTV, DBPVM
        assert np.all(np.isfinite(ds["settle_P"].values))
    with xr.open_dataset(out / "periods.nc") as ds:
        assert ds.sizes["point"] > 50            # the stored sweeps were read
    text = (out / "transients.md").read_text()
    assert "forward TT -> TR | spectral_noise" in text and "| LTV |" in text


def test_every_model_reaches_the_new_regime(quick):
    res, _ = quick
    for r in res["rows"]:
        assert r["final"] == TR, r


def test_noise_settles_within_one_period_noise_free_models_take_longer(quick):
    res, _ = quick
    c = res["conclusion"]
    # Noisy spectral model: within one flow period by rule A in the median and in at least half the realisations
    # (the quick run's two seeded realisations give 0 P; in the full run 3 of 4 realisations settle within 1.2 P
    # and one flips late, the intermittency near the TR/TU line, so the test does not ask it of every
    # realisation). One period is the experiments' statement, and one window the resolution of the rule.
    assert c["spectral_noise"]["A_median"] <= 1.0, c
    assert c["spectral_noise"]["A_within_1P"] >= 0.5, c
    # Noise free: q_max 4 gives 2.4 P (spectral) and 2.6 P (LTV; the full run's q_max 6 gives about 3 P): a few
    # tumbling flips before the small trembling cycle. Asking for > 1.5 P leaves room for the truncation while
    # still separating them from one period; DBPVM's shorter transient (0.5 P) is not asserted.
    assert c["LTV"]["A_max"] > 1.5, c
    assert c["spectral_nonoise"]["A_max"] > 1.5, c
    # the same in the reduced models' unit tau/chi (81 s, 0.76 P of the TR flow): a few units, "of order 1/chi"
    row = next(r for r in res["rows"] if r["model"] == "LTV")
    assert 1.5 < row["settle_chi"] < 6.0, row


def test_tu_period_ratio_from_stored_sweep_is_above_one_and_falls_with_lambda(quick):
    res, _ = quick
    tu = [r for r in res["prows"] if r["source"] == "sweep_noise_q6" and r["regime"] == TU
          and math.isfinite(r["ratio"])]
    assert len(tu) > 20
    lo = [r["ratio"] for r in tu if r["Lambda"] < 2.3]
    hi = [r["ratio"] for r in tu if r["Lambda"] > 2.7]
    # a revolution takes longer than 2 pi/omega (pauses, strain), less so at larger Lambda
    assert min(hi) > 0.95 and np.median(hi) < np.median(lo)
    # LTV's exact period tends to 2 pi/omega (1.0 to 1 % at Lambda 20)
    L, v = res["ltv_curve"][-1]
    assert L == 20.0 and abs(v - 1.0) < 0.01


def test_settling_rule_on_synthetic_signals():
    dt, P = 1.0, 100.0
    t = np.arange(0, 800.0, dt)
    # TT (steady 0.4) that starts a 0.3 rad oscillation about 0 at t = 300: rule A settles before 300 by less
    # than one window (a window is TR once about 40 % of it oscillates: the rule resolves a change to one P)
    th = np.where(t < 300, 0.4, 0.3 * np.sin(2 * math.pi * t / 70.0))
    s = tr.settling_times(th, dt, P)
    assert s["final"] == TR
    assert 300 - P <= s["settle"] <= 300, s
    assert 300 - P <= s["band"] <= 310, s
    # immediate tumbling: settles at 0
    th = (np.pi / 2 - (2 * math.pi * t / 110.0) % np.pi)
    s = tr.settling_times(th, dt, P)
    assert s["final"] == TU and s["settle"] == 0.0
    # a steady state: TT at once
    s = tr.settling_times(np.full(t.size, 0.3), dt, P)
    assert s["final"] == TT and s["settle"] == 0.0 and s["band"] == 0.0


def test_cycle_and_revolution_durations():
    dt = 0.5
    t = np.arange(0, 2000.0, dt)
    d = tr.cycle_durations_tr(0.2 * np.sin(2 * math.pi * t / 80.0), dt)
    assert abs(d.mean() - 80.0) < 0.5 and d.std() < 0.5
    th = np.pi / 2 - (2 * math.pi * t / 100.0) % np.pi    # axis turning by pi every 50: revolutions of 100
    r = tr.revolution_durations(th, dt)
    assert r.size > 10 and abs(r.mean() - 100.0) < 0.5
