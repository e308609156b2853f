"""Guards before any work, and what the command line says (issue 22, "No silent losses"): each defect of the
command line reproduced through it (one line on stderr, the exit status), with tiny scenes and sweeps that
stop early.

The rows of the table "Errors and exit codes" in docs/scene.md that these cover: codegen --q-max 17 and an
unwritable --out, analyse --workers 0, a failed --scheduler, a resume with another scene or sweep, Ctrl-C,
a busy output, an unwritable output directory, and the pool workers of a killed sweep.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from harmonicvesicle.cli import main
from harmonicvesicle.config.scene import load_scene, with_output
from harmonicvesicle.io import PathLock, can_resume
from harmonicvesicle.runtime import run_scene
from harmonicvesicle.sweeps import load_sweep, partial_dir, run_spectral_sweep

# tests/integration/test_run.py's small scene with its fixed step (no accuracy pilots)
from test_run import SMALL_FIXED_STEP as SMALL  # noqa: E402


# noise free, q_max = 2: four points of an attractor search (tests/integration/test_spectral_sweep.py's LTV_LIKE)
SWEEP = """
model = "spectral"
[scene.vesicle]
excess_area = 0.01
[scene.model]
q_max = 2
noise = false
[axes]
S = [0.3, 3.0]
Lambda = [0.5, 3.0]
"""

# forty points: enough to keep two pool workers (or one process) busy while it is killed or interrupted
SWEEP_40 = SWEEP.replace("S = [0.3, 3.0]", "S = [0.3, 1.0, 3.0, 10.0, 30.0]") \
    .replace("Lambda = [0.5, 3.0]", "Lambda = [0.5, 0.7, 0.9, 1.1, 1.3, 1.6, 2.0, 3.0]")


def _write(d, text, name):
    p = Path(d) / name
    p.write_text(textwrap.dedent(text))
    return p


def _one_line(err: str, *needles):
    """The one line of an error (the kernel cache's notices, "harmonicvesicle: deriving ...", left aside)."""
    err = "\n".join(x for x in err.strip().splitlines() if not x.startswith("harmonicvesicle: "))
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "harmonicvesicle.cli", *map(str, args)], capture_output=True,
                          text=True, **kw)


@pytest.fixture(scope="module")
def kernels(cache, tmp_path_factory):
    """The kernels of SMALL and of SMALL without noise, in the session's cache (the children find them there)."""
    from harmonicvesicle.kernels import kernel_for

    d = tmp_path_factory.mktemp("kernels")
    for text in (SMALL, SMALL.replace("noise = true", "noise = false")):
        kernel_for(load_scene(_write(d, text, "k.toml")).truncation(), cache)
    return cache


@pytest.fixture(scope="module")
def interrupted(kernels, tmp_path_factory):
    """A run of SMALL stopped after its first chunk: (scene file, output path), the partial file left."""
    d = tmp_path_factory.mktemp("interrupted")
    scene = _write(d, SMALL, "small.toml")
    out = d / "cut.nc"
    run_scene(with_output(load_scene(scene), str(out)), cache_dir=kernels, stop_after_chunks=1)
    assert can_resume(out)
    return scene, out


# ------------------------------------------------------------------ 1. codegen --q-max 17, an unwritable --out
def test_codegen_refuses_q_max_above_the_scenes_bound(tmp_path):
    """--q-max 17 is refused (the scenes' bound, one constant: codegen.keys.Q_MAX_MAX), by python -m codegen
    and by harmonicvesicle codegen, exit status 2, nothing written."""
    from codegen.keys import Q_MAX_MAX
    from harmonicvesicle.config.scene import Q_MAX_RANGE

    assert Q_MAX_MAX == 16 and Q_MAX_RANGE == (2, Q_MAX_MAX)
    for cmd in ([sys.executable, "-m", "codegen"], [sys.executable, "-m", "harmonicvesicle.cli", "codegen"]):
        r = subprocess.run([*cmd, "--q-max", "17", "--out", str(tmp_path)], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 2, r.stderr
        assert "--q-max = 17 is not allowed; allowed: an integer in [2, 16]" in r.stderr.strip().splitlines()[-1]
        assert os.listdir(tmp_path) == []


def test_codegen_checks_out_before_deriving(tmp_path, monkeypatch, capsys):
    """An --out that is not a directory, or cannot be created, is refused before the derivation starts."""
    import codegen.emit  # noqa: F401  (imported before the patch: it binds the real build_model)
    import codegen.model
    from codegen.__main__ import main as codegen_main

    def derive(key):
        raise AssertionError("derived before --out was checked")

    monkeypatch.setattr(codegen.model, "build_model", derive)
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out in (afile / "sub", afile):
        assert codegen_main(["--q-max", "2", "--out", str(out)]) == 2
        _one_line(capsys.readouterr().err, "--out", "a writable directory")
    assert afile.read_text() == "x" and sorted(os.listdir(tmp_path)) == ["afile"]


# ------------------------------------------------------------------ 2. analyse --workers 0
def test_analyse_refuses_workers_0_before_reading_the_input(tmp_path, capsys):
    assert main(["analyse", str(tmp_path / "missing.tif"), "-o", str(tmp_path / "m.nc"), "--workers", "0"]) == 2
    _one_line(capsys.readouterr().err, "--workers = 0", "an integer >= 1")
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------------ 3. a failed --scheduler
def test_failed_scheduler_leaves_no_partial_store(cache, tmp_path, capsys):
    """A --scheduler that cannot be used is refused before the partial store is made: the next plain sweep
    is not told that an interrupted one exists."""
    f = _write(tmp_path, SWEEP, "sweep.toml")
    out = tmp_path / "s.nc"
    assert main(["sweep", str(f), "-o", str(out), "--scheduler", "nosuchscheme://host:1", "-q"]) == 2
    _one_line(capsys.readouterr().err, "--scheduler")
    assert not partial_dir(out).exists() and not out.exists()
    assert sorted(os.listdir(tmp_path)) == ["sweep.toml"]


# ------------------------------------------------------------------ 4. a resume with another scene or sweep
def test_resume_with_another_scene_names_the_fields_briefly(interrupted, tmp_path, capsys):
    """Another scene (noise off: the integrator, the energy model, ... differ too) is refused in a short line
    that names the scene's field first, then 'and N more'; the partial file is left as it was."""
    scene, out = interrupted
    part = Path(str(out) + ".part")
    before = part.read_bytes()
    other = _write(tmp_path, SMALL.replace("noise = true", "noise = false"), "other.toml")
    assert main(["run", str(other), "-o", str(out), "--resume", "-q"]) == 2
    err = _one_line(capsys.readouterr().err, "another scene", "(model.noise: True in the file, False now;", "more)")
    assert len(err) < 600, err
    assert part.read_bytes() == before


def test_resume_with_another_sweep_names_what_differs(cache, tmp_path, capsys):
    f = _write(tmp_path, SWEEP, "sweep.toml")
    out = tmp_path / "o.nc"
    assert run_spectral_sweep(load_sweep(f), out, workers=1, stop_after_points=1) is None
    other = _write(tmp_path, SWEEP.replace("excess_area = 0.01", "excess_area = 0.02").replace("[0.3, 3.0]",
                                                                                             "[0.3, 4.0]"), "o.toml")
    assert main(["sweep", str(other), "-o", str(out), "--resume", "-q"]) == 2
    _one_line(capsys.readouterr().err, "belongs to another sweep", "axes.S[1]: 3.0 in the store, 4.0 now",
              "scene.vesicle.excess_area: 0.01 in the store, 0.02 now")


# ------------------------------------------------------------------ 5. Ctrl-C
def _interrupt(cmd, ready, timeout=120):
    """Start ``cmd`` as from a terminal, send SIGINT once ``ready()``; returns (exit status, stderr). The child
    gets SIGINT's default disposition: a pytest-xdist worker ignores SIGINT, and an ignored signal stays
    ignored across exec (as for a job a shell starts in the background)."""
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.time()
    while not ready():
        if p.poll() is not None or time.time() - t0 > timeout:
            p.kill()
            raise AssertionError(f"never ready to interrupt (exit status {p.returncode}): {p.communicate()[1]}")
        time.sleep(0.02)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    return p.returncode, err


def test_ctrl_c_during_run_gives_the_resume_command(kernels, tmp_path):
    scene = _write(tmp_path, SMALL.replace("duration_s = 200.0", "duration_s = 20000.0"), "long.toml")
    out = tmp_path / "int.nc"
    rc, err = _interrupt([sys.executable, "-m", "harmonicvesicle.cli", "run", str(scene), "-o", str(out), "-q"],
                         lambda: can_resume(out))
    assert rc == 130, err
    _one_line(err, f"the partial file {out}.part is kept", f"harmonicvesicle run {scene} -o {out} --resume")
    assert can_resume(out)


def test_ctrl_c_during_spectral_sweep_gives_the_resume_command(cache, tmp_path):
    f = _write(tmp_path, SWEEP_40, "sweep.toml")
    out = tmp_path / "int.nc"
    part = partial_dir(out)
    rc, err = _interrupt([sys.executable, "-m", "harmonicvesicle.cli", "sweep", str(f), "-o", str(out), "-q",
                          "--workers", "1"], lambda: part.exists() and any(part.glob("point_*.npz")))
    assert rc == 130, err
    _one_line(err, f"the partial store {part} is kept", f"harmonicvesicle sweep {f} -o {out} --resume")
    assert part.exists()


# ------------------------------------------------------------------ 6. a busy output
def test_busy_output_is_busy_not_interrupted(interrupted, capsys):
    """While another process holds the output's lock, a plain run is told that it is busy (not to pass
    --resume, which would answer 'busy' too)."""
    scene, out = interrupted
    lock = PathLock(out).acquire()          # another open file description: flock refuses it as a process would
    try:
        for extra in ([], ["--resume"]):
            assert main(["run", str(scene), "-o", str(out), "-q", *extra]) == 2
            err = _one_line(capsys.readouterr().err, "is being written by another run")
            assert "pass --resume" not in err
    finally:
        lock.release()


# ------------------------------------------------------------------ 7. pool workers of a killed sweep
def test_pool_workers_exit_quietly_when_the_sweep_is_killed(cache, tmp_path):
    f = _write(tmp_path, SWEEP_40, "sweep.toml")
    out = tmp_path / "k.nc"
    part = partial_dir(out)
    p = subprocess.Popen([sys.executable, "-m", "harmonicvesicle.cli", "sweep", str(f), "-o", str(out), "-q",
                          "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not (part.exists() and any(part.glob("point_*.npz"))):
        assert p.poll() is None and time.time() - t0 < 120, p.communicate()[1]
        time.sleep(0.02)
    p.send_signal(signal.SIGKILL)
    err = p.stderr.read()           # the end of the file once the workers, which share the pipe, are gone too
    p.wait()
    assert "Traceback" not in err and "BrokenPipeError" not in err, err


# ------------------------------------------------------------------ 8. an unwritable output directory
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
def test_unwritable_output_directory_is_not_writable(tmp_path, capsys):
    """-o /proc/x.nc: "not writable", naming the path, before the plan (no "GB free", nothing derived)."""
    scene = _write(tmp_path, SMALL, "small.toml")
    assert main(["run", str(scene), "-o", "/proc/x.nc", "-q"]) == 2
    err = _one_line(capsys.readouterr().err, "not writable", "/proc/x.nc")
    assert "GB" not in err
    r = _cli("sweep", _write(tmp_path, SWEEP, "sweep.toml"), "-o", "/proc/x.nc", "-q", timeout=120)
    assert r.returncode == 2
    _one_line(r.stderr, "not writable", "/proc/x.nc")
