"""A scene with second-order hydrodynamics and thermal noise through `harmonicvesicle run`.

Oracles: the run's own contract (docs/scene.md, "No silent losses": a complete file with exit status 0, or the
failure summary naming each kind of loss and exit status 3) and the mobility validity map
(model.mobility.MOBILITY_VALID_DELTA: q_max 4 up to excess area 2.0 at kappa = 25 kT).
"""

import numpy as np
import pytest
import xarray as xr

from harmonicvesicle import ParameterError
from harmonicvesicle.config.scene import load_scene, with_output
from harmonicvesicle.model import mobility as mobility_module
from harmonicvesicle.runtime.run import RunFailedError, run_scene
from test_run import SMALL_FIXED_STEP, _cli, _scene

SECOND = (SMALL_FIXED_STEP.replace("noise = true", "noise = true\nhydrodynamics = \"second\"")
          .replace("duration_s = 200.0", "duration_s = 50.0"))


def test_run_with_second_order_and_noise_runs_end_to_end(tmp_path, cache):
    """q_max 4, Delta 0.64, two realisations, fixed step 0.25 s, two flow segments: `harmonicvesicle run`
    exits 0 with a complete file whose records are finite and whose realisations all ran to the end."""
    scene = _scene(tmp_path, SECOND)
    out = tmp_path / "so.nc"
    r = _cli("run", scene, "-o", out, "-q", cache=cache)
    assert r.returncode == 0, r.stderr
    with xr.open_dataset(out, decode_times=False) as ds:
        assert int(ds.attrs["complete"]) == 1
        assert ds.sizes["time"] == 100
        assert np.all(np.isfinite(ds["tension"].values))


def test_scene_refuses_noise_with_second_order_beyond_the_mobility_validity_map(tmp_path):
    """Excess area 2.4 at q_max 4 (the map allows up to 2.0 there): one line naming vesicle.excess_area and the
    allowed range; q_max 10 (beyond the map): model.q_max; the same scenes noise free load."""
    for text, field, allowed in ((SECOND.replace("excess_area = 0.64", "excess_area = 2.4"), "vesicle.excess_area",
                                  "<= 2"),
                                 (SECOND.replace("q_max = 4", "q_max = 10"), "model.q_max", "<= 8")):
        with pytest.raises(ParameterError) as e:
            load_scene(_scene(tmp_path, text))
        msg = str(e.value)
        assert field in msg and allowed in msg and "\n" not in msg, msg
        assert load_scene(_scene(tmp_path, text.replace("noise = true", "noise = false"), name="free.toml"))


def test_a_realisation_stopped_by_the_mobility_monitor_is_a_reported_loss(tmp_path, cache, monkeypatch):
    """Past the map (its bound lifted for the test: excess area 2.5 at q_max 4 and kappa = 5 kT, where the
    smallest eigenvalue of Gamma^-1/2 M Gamma^-1/2 falls below zero; the deformation bound lifted so that the
    mobility monitor is the one that stops them) the realisations stop with mobility_not_positive: the run
    fails (RunFailedError, PartialEnsembleError where some survive), its summary counts them by that status
    name with the monitor's advice, and the records up to the stop are on disk."""
    monkeypatch.setitem(mobility_module.MOBILITY_VALID_DELTA, 4, 10.0)
    text = (SECOND.replace("excess_area = 0.64", "excess_area = 2.5").replace("ensemble = 2", "ensemble = 4")
            .replace("bending_rigidity_kT = 25.0", "bending_rigidity_kT = 5.0")
            .replace("step_s = 0.25", "step_s = 0.25\nmax_deformation = 100.0"))
    sc = with_output(load_scene(_scene(tmp_path, text)), str(tmp_path / "lost.nc"))
    with pytest.raises(RunFailedError) as e:
        run_scene(sc, cache_dir=cache)
    msg = str(e.value)
    assert "mobility_not_positive" in msg and "not positive definite" in msg and "lower the excess area" in msg, msg
    assert e.value.exit_status in (1, 3) and (tmp_path / "lost.nc").exists()
