"""Every example in examples/ loads and runs, shortened, to a file or result with the expected variables.

The examples are read as their users read them (the scene loader, the sweep loaders, the measured-vesicle
commands) and shortened through the parsed table only: shorter flow segments, one realisation, a smaller
q_max, a fixed step (no accuracy pilots), fewer grid points. What they compute at full length is the
business of the studies and of the other tests; here a renamed field, a file that no longer parses or a
pipeline step that no longer fits its neighbour fails at once.
"""

import copy
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from harmonicvesicle.config.scene import scene_from_dict, with_output
from harmonicvesicle.config.tomlfile import read_toml
from harmonicvesicle.observe import REGIME_NAMES
from harmonicvesicle.runtime.run import run_scene
from harmonicvesicle.sweeps import run_sweep, sweep_from_dict

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SCENES = ("scene_all_regimes.toml", "scene_measured_example.toml", "scene_exact_hydrodynamics.toml")
SWEEPS = ("kfm_Lambda_chi10.toml", "ltv_S_Lambda.toml")

# what every run file has (dimensions realization, time, q, segment), whatever the scene
RUN_VARIABLES = ("theta", "A", "tension", "regime", "realization_status", "segment_start_s", "segment_end_s",
                 "theta_mean", "A_mean")
# what every reduced-model sweep file has on its grid
SWEEP_VARIABLES = ("regime", "regime_empirical", "psi_mean", "psi_rms", "Theta_mean", "period", "status",
                   "a1", "a2")


def test_every_example_is_covered():
    assert sorted(p.name for p in EXAMPLES.glob("*.toml")) == sorted(SCENES + SWEEPS)


def _short_scene(name: str, out: Path, *, duration_s: float, q_max: int = 4, step_s: float = 0.25):
    """The example scene with its segments cut to ``duration_s``, one realisation, ``q_max`` and a fixed step."""
    d, _ = read_toml(EXAMPLES / name, "scene file")
    d = copy.deepcopy(d)
    for seg in d["flow"]:
        seg["duration_s"] = duration_s
    d["model"]["q_max"] = q_max
    d["run"].update(ensemble=1, step_s=step_s)
    return with_output(scene_from_dict(d), str(out))


def _check_run_file(path, scene, n_segments):
    with xr.open_dataset(path) as ds:
        assert int(ds.attrs["complete"]) == 1
        for v in RUN_VARIABLES:
            assert v in ds, v
        assert ds["theta"].dims == ("realization", "time") and ds["A"].dims == ("realization", "time", "q")
        assert ds.sizes["realization"] == 1 and ds.sizes["segment"] == n_segments
        assert ds.sizes["time"] == round(scene.duration_s / scene.run.sample_interval_s)
        assert ds.sizes["q"] == scene.output.q_obs + 1
        assert np.all(np.isfinite(ds["theta"].values)) and np.all(ds["realization_status"].values == 0)
        assert set(ds["regime"].values.ravel().tolist()) <= set(REGIME_NAMES)
        return "modes" in ds


def test_scene_all_regimes(tmp_path, cache):
    """The three-segment scene (TT, TR given by strain rate and vorticity, TU) runs to a complete file."""
    sc = _short_scene("scene_all_regimes.toml", tmp_path / "all_regimes.nc", duration_s=20.0)
    assert [g.label for g in sc.flow] == ["TT", "TR", "TU"] and sc.model.noise
    path = run_scene(sc, cache_dir=cache)
    assert not _check_run_file(path, sc, 3)            # output.modes = false


def test_scene_exact_hydrodynamics(tmp_path, cache):
    """The exact-hydrodynamics example (noise free, boundary integrals) runs, cut to two records on a coarse
    grid (model.stokes_degree 5), to a complete file written by the boundary-integral stepper."""
    d, _ = read_toml(EXAMPLES / "scene_exact_hydrodynamics.toml", "scene file")
    d["flow"][0]["duration_s"] = 2 * d["run"]["sample_interval_s"]
    d["model"]["stokes_degree"] = 5
    sc = with_output(scene_from_dict(d), str(tmp_path / "exact.nc"))
    assert sc.model.hydrodynamics == "exact" and not sc.model.noise
    path = run_scene(sc, cache_dir=cache)
    _check_run_file(path, sc, 1)
    with xr.open_dataset(path) as ds:
        assert ds.attrs["integrator"] == "boundary_integral"


def test_scene_measured_example(tmp_path, cache):
    """The measured vesicles' worked example: run, render (TIFF stack), analyse (a file in the run's layout,
    one frame per record), report and compare, as in docs/measured.md."""
    pytest.importorskip("skimage")
    pytest.importorskip("tifffile")
    pytest.importorskip("matplotlib")
    from harmonicvesicle.cli import main

    sc = _short_scene("scene_measured_example.toml", tmp_path / "run.nc", duration_s=10.0)
    run = run_scene(sc, cache_dir=cache)
    assert _check_run_file(run, sc, 2)                 # output.modes = true: render draws the shape
    with xr.open_dataset(run) as ds:
        t0, n = float(ds["time"].values[0]), ds.sizes["time"]
    frames, measured = tmp_path / "frames.tif", tmp_path / "measured.nc"
    assert main(["render", str(run), "-o", str(frames), "--pixel-size", "0.2", "--size", "256", "--noise",
                 "0.02"]) == 0
    assert main(["analyse", str(frames), "-o", str(measured), "--start-time", f"{t0:g}", "--segments", "10",
                 "--skip-fraction", "0.2"]) == 0
    with xr.open_dataset(measured) as ds:
        assert int(ds.attrs["complete"]) == 1 and ds.sizes["time"] == n and ds.sizes["segment"] == 2
        for v in ("theta", "A", "regime", "frame_missing", "frame_status", "theta_mean", "A_mean"):
            assert v in ds, v
        assert int(ds.attrs["frames_missing"]) == 0
    assert main(["report", str(measured), "--out", str(tmp_path / "rep")]) == 0
    assert main(["compare", str(run), str(measured), "--out", str(tmp_path / "cmp")]) == 0
    assert (tmp_path / "cmp" / "compare.txt").stat().st_size > 0


@pytest.mark.parametrize("name", SWEEPS)
def test_sweep_example(name):
    """A reduced-model sweep file loads and its grid, cut to 3 points per axis, classifies to a dataset with
    the sweep's variables on the file's axes."""
    d, text = read_toml(EXAMPLES / name, "sweep file")
    d = copy.deepcopy(d)
    for spec in d["axes"].values():
        spec["num"] = 3
    sw = sweep_from_dict(d, source=text)
    ds = run_sweep(sw, workers=1)
    assert tuple(ds["regime"].dims) == tuple(d["axes"])
    assert ds["regime"].shape == (3,) * len(d["axes"])
    for v in SWEEP_VARIABLES:
        assert v in ds, v
    assert ds.attrs["model"] == d["model"]
    assert set(np.unique(ds["regime"].values).tolist()) <= set(REGIME_NAMES)
