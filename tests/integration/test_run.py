"""The main job: scenes, the run command, interruption and resume, reduced truncations, the report."""

import json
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
from harmonicvesicle.runtime.run import RunFailedError, make_plan, run_scene
from harmonicvesicle.config.scene import load_scene, with_output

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


def _scene(tmp_path, text=SMALL, name="scene.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_run_writes_a_complete_cf_file(tmp_path, cache):
    """A small scene runs to a complete file: dimensions (realization, time, q), modes with (l, m) labels,
    units and long names, the scene and version as attributes, the per-segment regimes (at the fixed step of
    the command-line tests: the step choice has tests of its own)."""
    sc = load_scene(_scene(tmp_path, SMALL_FIXED_STEP))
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
    exactly the records and analysis of the uninterrupted run with the same seed (a fixed step: no pilots)."""
    sc = load_scene(_scene(tmp_path, SMALL_FIXED_STEP))
    full = run_scene(with_output(sc, str(tmp_path / "full.nc")), cache_dir=cache)
    part = run_scene(with_output(sc, str(tmp_path / "cut.nc")), cache_dir=cache, stop_after_chunks=2)
    with xr.open_dataset(part, decode_times=False) as ds:
        assert int(ds.attrs["complete"]) == 0 and ds.sizes["time"] == 100
    resumed = run_scene(with_output(sc, str(tmp_path / "cut.nc")), cache_dir=cache, resume=True)
    with xr.open_dataset(full) as a, xr.open_dataset(resumed) as b:
        for v in a.data_vars:
            assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


# A child process running `harmonicvesicle run` (the cli's main in a fresh interpreter) with one hook of the
# test's: right after the run writer has appended its k-th chunk (records and resume state on disk) the child
# creates the file `reached` and waits, until the file `release` exists, or for ever. The parent acts on the
# run at that known point (kills it, or runs another command against it) whatever the machine's speed.
_PAUSING_RUN = """
import os, sys, time
from harmonicvesicle.io import RunWriter
k, reached, release = int(sys.argv[1]), sys.argv[2], sys.argv[3]
append, appended = RunWriter.append, [0]
def append_then_pause(self, *args, **kwargs):
    append(self, *args, **kwargs)
    appended[0] += 1
    if appended[0] == k:
        open(reached, "w").close()
        while not os.path.exists(release):
            time.sleep(0.02)
RunWriter.append = append_then_pause
from harmonicvesicle.cli import main
sys.exit(main(sys.argv[4:]))
"""


def _paused_run(tmp_path, cache, after_chunks, *args, **kw):
    """Start the pausing child on `harmonicvesicle run *args`; returns (process, release path) once it has
    paused after its ``after_chunks``-th chunk (the test fails if it ends or takes 5 minutes before)."""
    reached, release = tmp_path / f"paused_{after_chunks}", tmp_path / f"release_{after_chunks}"
    proc = subprocess.Popen([sys.executable, "-c", _PAUSING_RUN, str(after_chunks), str(reached), str(release),
                             "run", *map(str, args)], env=dict(os.environ, HARMONICVESICLE_CACHE=cache), **kw)
    deadline = time.time() + 300
    while not reached.exists():
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            out, err = proc.communicate()
            raise AssertionError(f"the run never paused after chunk {after_chunks} (exit status "
                                 f"{proc.returncode}): {err}")
        time.sleep(0.02)
    return proc, release


# SMALL with a fixed step, for the tests of the command line's runs: their children do not repeat the plan's
# accuracy pilots (seconds each); that the pilots choose the same steps again on resume is
# test_resume_gives_the_same_result_as_an_uninterrupted_run's
SMALL_FIXED_STEP = SMALL.replace("chunk_samples = 50", "chunk_samples = 50\nstep_s = 0.25")


def test_kill_and_resume_from_the_command_line(tmp_path, cache):
    """A run killed (SIGKILL) mid-way, right after its third of eight chunks, leaves a readable partial file
    marked incomplete with those three chunks; `--resume` finishes it with the same result as an
    uninterrupted run."""
    scene = _scene(tmp_path, SMALL_FIXED_STEP)
    ref = run_scene(with_output(load_scene(scene), str(tmp_path / "ref.nc")), cache_dir=cache)
    out = tmp_path / "killed.nc"
    proc, _ = _paused_run(tmp_path, cache, 3, scene, "-o", out, "-q", stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE)
    assert proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()
    with xr.open_dataset(str(out) + ".part", decode_times=False) as ds:
        assert int(ds.attrs["complete"]) == 0 and ds.sizes["time"] == 150
    r = subprocess.run([sys.executable, "-m", "harmonicvesicle.cli", "run", str(scene), "-o", str(out), "--resume",
                        "-q"], env=dict(os.environ, HARMONICVESICLE_CACHE=cache), capture_output=True, text=True)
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
    red = make_plan(sc, cache_dir=cache)
    full = make_plan(sc, truncation=sc.full_truncation(), cache_dir=cache)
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
    its later records are NaN (not re-simulated in later chunks), and the file still completes; as every
    realisation stopped, the run is reported as failed (with the reason), not as a success."""
    sc = load_scene(_scene(tmp_path, SMALL_FIXED_STEP.replace("[run]\n", "[run]\nmax_deformation = 0.3\n")))
    with pytest.raises(RunFailedError, match="every realisation stopped .*small-deformation.*mon.nc") as err:
        run_scene(with_output(sc, str(tmp_path / "mon.nc")), cache_dir=cache)
    path = err.value.path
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
    assert main(["run", "-o", str(out), "-q"]) == 0
    assert main(["report", str(out), "--out", str(tmp_path / "rep")]) == 0
    with xr.open_dataset(out) as ds:
        assert ds["regime"].values.tolist() == [[0, 1, 2], [0, 1, 2]]
    for f in ("timeline.png", "spectra.png", "contours.png", "summary.txt"):
        assert (tmp_path / "rep" / f).stat().st_size > 0
    text = (tmp_path / "rep" / "summary.txt").read_text()
    assert " TT " in text and " TR " in text and " TU " in text


def _cli(*args, cache, **kw):
    env = dict(os.environ, HARMONICVESICLE_CACHE=cache)
    return subprocess.run([sys.executable, "-m", "harmonicvesicle.cli", *map(str, args)], env=env,
                          capture_output=True, text=True, **kw)


def _one_line_error(r, rc, needle):
    assert r.returncode == rc, (r.stdout, r.stderr)
    assert needle in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_partial_file_kept_and_resume_with_another_scene_refused(tmp_path, cache):
    """An interrupted run's partial file is never deleted without --overwrite; --resume with another scene
    (another Lambda, another seed) is refused, naming what differs, and leaves the partial file as it was."""
    sc = load_scene(_scene(tmp_path, SMALL_FIXED_STEP))
    out = tmp_path / "cut.nc"
    run_scene(with_output(sc, str(out)), cache_dir=cache, stop_after_chunks=2)
    part = tmp_path / "cut.nc.part"
    before = part.read_bytes()
    _one_line_error(_cli("run", _scene(tmp_path, SMALL_FIXED_STEP), "-o", out, "-q", cache=cache), 2,
                    "an interrupted run's partial file")
    other = _scene(tmp_path, SMALL_FIXED_STEP.replace("Lambda = 3.0", "Lambda = 2.5").replace("seed = 3", "seed = 4"),
                   name="other.toml")
    r = _cli("run", other, "-o", out, "--resume", "-q", cache=cache)
    _one_line_error(r, 2, "another scene")
    assert "run.seed: 3 in the file, 4 now" in r.stderr and "flow[1].vorticity_per_s: 0.1223" in r.stderr
    assert part.read_bytes() == before and not out.exists()
    assert _cli("run", _scene(tmp_path, SMALL_FIXED_STEP), "-o", out, "--resume", "-q", cache=cache).returncode == 0
    assert out.exists() and not part.exists()


def test_resume_and_kernel_errors_are_one_line(tmp_path, cache):
    """--resume with nothing to resume, on a finished file or on a damaged partial file, and a run on a
    path that an interrupted run owns: one line naming the cause, no traceback, exit status 2."""
    p = _scene(tmp_path, SMALL_FIXED_STEP)
    _one_line_error(_cli("run", p, "-o", tmp_path / "none.nc", "--resume", "-q", cache=cache), 2,
                    "no partial file")
    done = tmp_path / "done.nc"
    assert _cli("run", p, "-o", done, "-q", cache=cache).returncode == 0
    _one_line_error(_cli("run", p, "-o", done, "--resume", "-q", cache=cache), 2, "complete already")
    _one_line_error(_cli("run", p, "-o", done, "-q", cache=cache), 2, "pass --overwrite")
    (tmp_path / "bad.nc.part").write_bytes(b"garbage")
    _one_line_error(_cli("run", p, "-o", tmp_path / "bad.nc", "--resume", "-q", cache=cache), 2, "resume state")
    assert (tmp_path / "bad.nc.part").read_bytes() == b"garbage"


def test_failed_runs_exit_non_zero(tmp_path, cache):
    """An excess area far outside the small-deformation expansion (expanded energy): every realisation stops;
    the command says so (exit status 1) and never claims success; its initial shape is already beyond
    max_deformation, so neither the pilots nor the retries try smaller steps. A step far above the stable one is no
    longer a loss: each realisation is started again at half its step until it runs (notices on stderr, exit
    0). With exact geometry that excess area is refused before the run (no radial-graph shape of the
    truncation has it): one line naming the field, exit status 2, nothing written."""
    big = SMALL.replace("excess_area = 0.64", "excess_area = 50.0")
    step = SMALL.replace("sample_interval_s = 1.0", "sample_interval_s = 20.0").replace(
        "chunk_samples = 50", "chunk_samples = 5\nstep_s = 20.0")
    r = _cli("run", _scene(tmp_path, step, name="step.toml"), "-o", tmp_path / "step.nc", "-q", cache=cache)
    assert r.returncode == 0, (r.stdout, r.stderr)
    assert "started again from there at the step" in r.stderr and "wrote" in r.stdout
    area = big.replace("noise = true", 'noise = true\nenergy = "expanded"').replace(
        "chunk_samples = 50", 'chunk_samples = 50\nenergy_error_action = "warn"')
    r = _cli("run", _scene(tmp_path, area, name="area.toml"), "-o", tmp_path / "area.nc", "-q", cache=cache)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "failed: every realisation stopped" in r.stderr and "wrote" not in r.stdout
    assert "Traceback" not in r.stderr
    assert "started again" not in r.stderr      # the initial shape is beyond the bound: no step can help
    r = _cli("run", _scene(tmp_path, big, name="exact.toml"), "-o", tmp_path / "exact.nc", "-q", cache=cache)
    _one_line_error(r, 2, "vesicle.excess_area = 50: exact geometry cannot represent excess area 50")
    assert not (tmp_path / "exact.nc").exists() and not (tmp_path / "exact.nc.part").exists()


def test_disk_estimate_refuses_oversized_runs(tmp_path, cache, capsys):
    """duration_s = 1e9 would write about a terabyte: refused before anything starts, with the estimate,
    both against output.max_size_gb and against the free disk space."""
    p = _scene(tmp_path, SMALL.replace("duration_s = 200.0", "duration_s = 1e9", 1), name="long.toml")
    assert main(["run", str(p), "-o", str(tmp_path / "long.nc"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "would write about 1.14e+03 GB" in err and "output.max_size_gb = 20" in err
    assert sorted(os.listdir(tmp_path)) == ["long.toml", "scene.toml"] or sorted(os.listdir(tmp_path)) == \
        ["long.toml"]
    p = _scene(tmp_path, SMALL.replace("duration_s = 200.0", "duration_s = 1e9", 1)
               .replace('path = "small.nc"', 'path = "small.nc"\nmax_size_gb = 1e9'), name="long2.toml")
    assert main(["run", str(p), "-o", str(tmp_path / "long2.nc"), "-q"]) == 2
    assert "GB are free in" in capsys.readouterr().err
    assert not (tmp_path / "long2.nc.part").exists()


def test_recorded_integrator_is_the_one_that_ran(tmp_path, cache, monkeypatch):
    """The stepper is chosen once, in the plan, dispatched through STEPPERS and recorded from there:
    noise free at q_max 8 the file says radau and radau ran (not lawson_dp5); with noise exp_heun (its
    accuracy pilots included)."""
    import harmonicvesicle.solvers.registry as integ

    ran = []
    for name, st in list(integ.STEPPERS.items()):
        def advance(*a, _st=st, **k):
            ran.append(_st.name)
            return _st.advance(*a, **k)
        monkeypatch.setitem(integ.STEPPERS, name, integ.Stepper(**{**st.__dict__, "advance": advance}))
    text = SMALL.replace("noise = true", "noise = false").replace("q_max = 4", "q_max = 8") \
        .replace("duration_s = 200.0", "duration_s = 20.0")
    path = run_scene(with_output(load_scene(_scene(tmp_path, text)), str(tmp_path / "det.nc")), cache_dir=cache)
    with xr.open_dataset(path) as ds:
        assert ds.attrs["integrator"] == "radau" and json.loads(ds.attrs["step_s"]) == ["adaptive", "adaptive"]
    assert set(ran) == {"radau"}
    ran.clear()
    path = run_scene(with_output(load_scene(_scene(tmp_path)), str(tmp_path / "sto.nc")), cache_dir=cache)
    with xr.open_dataset(path) as ds:
        assert ds.attrs["integrator"] == "exp_heun"
    assert set(ran) == {"exp_heun"}


def test_two_runs_on_one_path(tmp_path, cache):
    """A second run on the output path of a running one (paused after its first chunk) is refused (even with
    --overwrite) and the first finishes with its own data."""
    p = _scene(tmp_path, SMALL_FIXED_STEP)
    out = tmp_path / "shared.nc"
    first, release = _paused_run(tmp_path, cache, 1, p, "-o", out, "-q", stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
    assert (tmp_path / "shared.nc.lock").exists()
    r = _cli("run", p, "-o", out, "--overwrite", "-q", cache=cache)
    _one_line_error(r, 2, "is being written by another run")
    release.touch()
    o, e = first.communicate(timeout=600)
    assert first.returncode == 0, e
    ref = run_scene(with_output(load_scene(p), str(tmp_path / "alone.nc")), cache_dir=cache)
    with xr.open_dataset(ref) as a, xr.open_dataset(out) as b:
        assert np.array_equal(a["theta"].values, b["theta"].values, equal_nan=True)


def test_a_tiny_sample_interval_is_refused_before_the_pilots(tmp_path, capsys, monkeypatch):
    """run.sample_interval_s = 1e-6 on a 400 s scene would write terabytes: refused with the estimate before
    the step's pilots run (they would otherwise be sized by it); nothing is written."""
    import harmonicvesicle.runtime.plan as plan_module

    def no_pilot(*args, **kwargs):
        raise AssertionError("the pilots ran before the size check")

    monkeypatch.setattr(plan_module, "cached_accuracy_step", no_pilot)
    text = SMALL.replace("sample_interval_s = 1.0", "sample_interval_s = 1e-6")
    p = _scene(tmp_path, text, name="tiny.toml")
    assert main(["run", str(p), "-o", str(tmp_path / "tiny.nc"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "would write about" in err and "output.max_size_gb = 20" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "tiny.nc").exists() and not (tmp_path / "tiny.nc.part").exists()
