"""The main job: scenes, the run command, interruption and resume, reduced truncations, the report."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import xarray as xr

from harmonicvesicle import ParameterError
from harmonicvesicle.cli import main
from harmonicvesicle.run import prepare, run_scene
from harmonicvesicle.scene import load_scene, with_output

SMALL = """
name = "small"
[vesicle]
radius_um = 10.0
excess_area = 0.64
viscosity_contrast = 1.0
bending_rigidity_kT = 25.0
[medium]
viscosity_mPa_s = 10.0
temperature_K = 295.0
[[flow]]
duration_s = 200.0
S = 30.0
Lambda = 0.57
[[flow]]
duration_s = 200.0
S = 30.0
Lambda = 3.0
[model]
q_max = 4
odd_modes = true
noise = true
[run]
ensemble = 2
seed = 3
sample_interval_s = 1.0
chunk_samples = 50
[output]
path = "small.nc"
modes = true
q_obs = 8
"""


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("kcache")
    old = os.environ.get("HARMONICVESICLE_CACHE")
    os.environ["HARMONICVESICLE_CACHE"] = str(d)
    yield str(d)
    if old is None:
        os.environ.pop("HARMONICVESICLE_CACHE", None)
    else:
        os.environ["HARMONICVESICLE_CACHE"] = old


def _scene(tmp_path, text=SMALL, name="scene.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_run_writes_a_complete_cf_file(tmp_path, cache):
    """A small scene runs to a complete file: dimensions (realization, time, q), modes with (l, m) labels,
    units and long names, the scene and version as attributes, the per-segment regimes."""
    sc = load_scene(_scene(tmp_path))
    sc = with_output(sc, str(tmp_path / "out.nc"))
    path = run_scene(sc, cache_dir=cache)
    with xr.open_dataset(path) as ds:
        assert int(ds.attrs["complete"]) == 1
        assert ds["theta"].dims == ("realization", "time") and ds["A"].dims == ("realization", "time", "q")
        assert ds.sizes["time"] == 400 and ds.sizes["q"] == 9 and "modes" in ds and "mode_l" in ds
        for v in ds.data_vars:
            assert "units" in ds[v].attrs and "long_name" in ds[v].attrs, v
        assert "scene" in ds.attrs and "harmonicvesicle_version" in ds.attrs
        assert ds["regime"].dims == ("realization", "segment")
        assert ds["regime"].values[:, 0].tolist() == [0, 0]      # TT in shear at Lambda = 0.57
        assert np.all(np.isfinite(ds["theta"].values))
    assert not os.path.exists(str(path) + ".part")


def test_resume_gives_the_same_result_as_an_uninterrupted_run(tmp_path, cache):
    """Stopping after two chunks leaves a readable partial file marked incomplete; resuming it gives
    exactly the records and analysis of the uninterrupted run with the same seed."""
    sc = load_scene(_scene(tmp_path))
    full = run_scene(with_output(sc, str(tmp_path / "full.nc")), cache_dir=cache)
    part = run_scene(with_output(sc, str(tmp_path / "cut.nc")), cache_dir=cache, stop_after_chunks=2)
    with xr.open_dataset(part, decode_times=False) as ds:
        assert int(ds.attrs["complete"]) == 0 and ds.sizes["time"] == 100
    resumed = run_scene(with_output(sc, str(tmp_path / "cut.nc")), cache_dir=cache, resume=True)
    with xr.open_dataset(full) as a, xr.open_dataset(resumed) as b:
        for v in a.data_vars:
            assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


def test_kill_and_resume_from_the_command_line(tmp_path, cache):
    """A run killed (SIGKILL) mid-way leaves a readable partial file marked incomplete; `--resume`
    finishes it with the same result as an uninterrupted run."""
    scene = _scene(tmp_path, SMALL.replace("duration_s = 200.0", "duration_s = 2000.0"))
    env = dict(os.environ, HARMONICVESICLE_CACHE=cache)
    ref = tmp_path / "ref.nc"
    assert subprocess.run([sys.executable, "-m", "harmonicvesicle.cli", "run", str(scene), "-o", str(ref), "-q"],
                          env=env, capture_output=True).returncode == 0
    out = tmp_path / "killed.nc"
    proc = subprocess.Popen([sys.executable, "-m", "harmonicvesicle.cli", "run", str(scene), "-o", str(out), "-q"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    part = str(out) + ".part"
    deadline = time.time() + 120
    n_time = 0
    while time.time() < deadline and proc.poll() is None:
        if os.path.exists(part):
            try:
                with xr.open_dataset(part, decode_times=False) as ds:
                    n_time = ds.sizes["time"]
            except Exception:
                n_time = 0
            if n_time >= 500:
                break
        time.sleep(0.05)
    if proc.poll() is not None:
        pytest.skip("the run finished before it could be killed (machine too fast for this test)")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    with xr.open_dataset(part, decode_times=False) as ds:
        assert int(ds.attrs["complete"]) == 0 and ds.sizes["time"] >= 500
    r = subprocess.run([sys.executable, "-m", "harmonicvesicle.cli", "run", str(scene), "-o", str(out), "--resume",
                        "-q"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with xr.open_dataset(ref) as a, xr.open_dataset(out) as b:
        for v in a.data_vars:
            assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


def test_reduced_truncation_equals_full_where_exact(tmp_path, cache):
    """Without noise the odd degrees and the z-antisymmetric modes stay exactly zero (even initial shape,
    planar flow), so the scene's reduced truncation gives the same observables as the full one,
    to integration tolerance, with fewer modes computed."""
    text = SMALL.replace("noise = true", "noise = false").replace("ensemble = 2", "ensemble = 1")
    sc = load_scene(_scene(tmp_path, text))
    red = prepare(sc, cache_dir=cache)
    full = prepare(sc, truncation=sc.full_truncation(), cache_dir=cache)
    assert red.problem.n_modes < full.problem.n_modes
    assert set(map(tuple, red.problem.modes)) < set(map(tuple, full.problem.modes))
    assert all((l % 2 == 0) and ((l + m) % 2 == 0) for l, m in red.problem.modes)
    a = run_scene(with_output(sc, str(tmp_path / "red.nc")), cache_dir=cache)
    b = run_scene(with_output(sc, str(tmp_path / "full.nc")), cache_dir=cache, truncation=sc.full_truncation())
    with xr.open_dataset(a) as ra, xr.open_dataset(b) as rb:
        assert ra.sizes["mode"] < rb.sizes["mode"]
        assert np.max(np.abs(ra["theta"].values - rb["theta"].values)) < 1e-5
        assert np.max(np.abs(ra["A"].values - rb["A"].values)) < 1e-5 * float(ra["A"].values[..., 0].mean())
        # the modes the reduced run omits stay zero in the full one
        lm_red = set(zip(ra["mode_l"].values.tolist(), ra["mode_m"].values.tolist()))
        omitted = [i for i, lm in enumerate(zip(rb["mode_l"].values.tolist(), rb["mode_m"].values.tolist()))
                   if lm not in lm_red]
        assert np.max(np.abs(rb["modes"].values[..., omitted])) < 1e-12


BAD = [
    ("unknown key", SMALL.replace("[model]\n", "[model]\ncolour = 3\n"), "model.colour"),
    ("missing field", SMALL.replace("radius_um = 10.0\n", ""), "vesicle.radius_um"),
    ("negative duration", SMALL.replace("duration_s = 200.0", "duration_s = -5.0", 1), "flow[0].duration_s"),
    ("q_max out of range", SMALL.replace("q_max = 4", "q_max = 40"), "model.q_max"),
    ("q_max not an integer", SMALL.replace("q_max = 4", "q_max = 4.5"), "model.q_max"),
    ("noise with zero temperature", SMALL.replace("temperature_K = 295.0", "temperature_K = 0.0"),
     "temperature_K"),
    ("duration not a multiple of the sample interval", SMALL.replace("duration_s = 200.0", "duration_s = 200.5", 1),
     "flow[0].duration_s"),
    ("out of plane off with noise", SMALL.replace("noise = true", "noise = true\nout_of_plane = false"),
     "model.out_of_plane"),
]


@pytest.mark.parametrize("label,text,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_scene_fails_before_computing(tmp_path, capsys, label, text, needle):
    p = _scene(tmp_path, text)
    with pytest.raises(ParameterError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        load_scene(p)
    assert main(["run", str(p), "-o", str(tmp_path / "x.nc"), "-q"]) == 2
    assert needle in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]


def test_validity_monitor_in_a_run(tmp_path, cache):
    """A realisation that leaves the small-deformation regime stops for good: its status is recorded,
    its later records are NaN (not re-simulated in later chunks), and the file still completes."""
    sc = load_scene(_scene(tmp_path, SMALL.replace("[run]\n", "[run]\nmax_deformation = 0.3\n")))
    path = run_scene(with_output(sc, str(tmp_path / "mon.nc")), cache_dir=cache)
    with xr.open_dataset(path) as ds:
        st = ds["realization_status"].values
        assert np.all(st == 1)
        th = ds["theta"].values
        for e in range(th.shape[0]):
            bad = np.nonzero(~np.isfinite(th[e]))[0]
            assert bad.size and np.all(~np.isfinite(th[e, bad[0]:]))


def test_unreadable_or_invalid_scene_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "missing.toml"), "-q"]) == 2
    assert "cannot read scene file" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[vesicle\nradius_um = 3")
    assert main(["run", str(bad), "-q"]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_unwritable_output_path_fails_before_computing(tmp_path, capsys):
    p = _scene(tmp_path)
    assert main(["run", str(p), "-o", str(tmp_path / "no" / "such" / "dir.nc"), "-q"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_default_scene_and_report_show_three_regimes(tmp_path, cache, capsys):
    """The documented default scene (no scene file) runs from the command line and its report shows
    TT, TR and TU in its three segments (both realisations), with the figures written."""
    out = tmp_path / "run.nc"
    t0 = time.perf_counter()
    assert main(["run", "-o", str(out), "-q"]) == 0
    elapsed = time.perf_counter() - t0
    assert main(["report", str(out), "--out", str(tmp_path / "rep")]) == 0
    with xr.open_dataset(out) as ds:
        assert ds["regime"].values.tolist() == [[0, 1, 2], [0, 1, 2]]
    for f in ("timeline.png", "spectra.png", "contours.png", "summary.txt"):
        assert (tmp_path / "rep" / f).stat().st_size > 0
    text = (tmp_path / "rep" / "summary.txt").read_text()
    assert " TT " in text and " TR " in text and " TU " in text
    assert elapsed < 120
