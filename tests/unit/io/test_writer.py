"""Tests of the writer stage (harmonicvesicle.io.writer): layout, crash safety, resume and atomic finish.

The producer below stands in for the run loop: it appends chunks of
deterministic data (a random walk of the modes, one PCG64 stream per
realisation) so that an interrupted and resumed run can be compared with an
uninterrupted one bit for bit. Kill tests run it in a child process and end
it with SIGKILL, either at a random moment or at chosen points inside an
append (injected in the child).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.io.writer import (AlreadyCompleteError, CorruptPartialFileError, NothingToResumeError,
                                    OutputBusyError, RunWriter, SceneMismatchError, WriterError, partial_path,
                                    state_path)

N_REAL = 3
MODE_LM = np.array([[2, -2], [2, -1], [2, 0], [2, 1], [2, 2], [3, -1], [3, 0], [3, 1]])
N_MODES = len(MODE_LM)
Q_OBS = 4
K = 5            # records per chunk
N_CHUNKS = 8
DT = 0.1         # s between records
SEGMENTS = [dict(start_s=0.0, end_s=2.0, strain_rate_per_s=0.2, vorticity_per_s=0.25, S=3.1, Lambda=1.4),
            dict(start_s=2.0, end_s=4.0, strain_rate_per_s=0.5, vorticity_per_s=0.5, S=7.8, Lambda=2.1)]
SCENE = {"vesicle": {"radius_um": 10.0, "excess_area": 0.71}, "run": {"ensemble": N_REAL, "seed": 7}}
ATTRS = {"scene": json.dumps(SCENE, sort_keys=True), "code_version": "0.1.0", "seed": 7}
HERE = Path(__file__).resolve().parent


def _records(u, step):
    """Deterministic observables of a state (stand-ins for the observers)."""
    theta = np.arctan(u[:, 0])
    A = np.abs(u[:, :Q_OBS + 1]) * 10.0
    tension = u[:, 2] ** 2 + step
    return theta, A, tension


def produce(path, *, resume=False, sleep_s=0.0, n_chunks=N_CHUNKS, write_modes=True, **create_options):
    """A tiny run loop: chunks of K records of a random walk; finishes with a summary. Returns the final path."""
    if resume:
        writer, state = RunWriter.resume(path)
        rngs = [np.random.Generator(np.random.PCG64()) for _ in range(N_REAL)]
        for g, st in zip(rngs, state.rng_states):
            g.bit_generator.state = st
        u = state.u.copy()
        step = state.step
    else:
        writer = RunWriter.create(path, n_realizations=N_REAL, mode_lm=MODE_LM, q_obs=Q_OBS,
                                  write_modes=write_modes, segments=SEGMENTS, attrs=ATTRS, r0_um=10.0,
                                  **create_options)
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(7).spawn(N_REAL)]
        u = np.zeros((N_REAL, N_MODES))
        step = 0
    while step < n_chunks * K:
        times, thetas, As, tensions, segs, modes = [], [], [], [], [], []
        for _ in range(K):
            step += 1
            for r in range(N_REAL):
                u[r] += 0.01 * rngs[r].standard_normal(N_MODES)
            theta, A, tension = _records(u, step)
            times.append(step * DT)
            thetas.append(theta)
            As.append(A)
            tensions.append(tension)
            segs.append(0 if step * DT <= 2.0 else 1)
            modes.append(u.copy())
        status = np.array([[0.0, step, 0.0]] * N_REAL)
        writer.append(np.array(times), np.stack(thetas, axis=1), np.stack(As, axis=1), np.stack(tensions, axis=1),
                      np.array(segs), np.stack(modes, axis=1) if write_modes else None, step=step, u=u,
                      rng_states=[g.bit_generator.state for g in rngs], status=status)
        print(f"chunk {step // K}", flush=True)
        if sleep_s:
            time.sleep(sleep_s)
    summary = {
        "final_deformation": (("realization",), np.linalg.norm(u, axis=1),
                              {"units": "1", "long_name": "norm of the final mode amplitudes"}),
        "regime": (("segment",), np.array(["TT", "TR"]), {"units": "1", "long_name": "empirical regime"}),
        "regime_is_tt": (("realization", "segment"), np.array([[True, False]] * N_REAL),
                         {"units": "1", "long_name": "segment is tank-treading"}),
        "mean_spectrum": (("realization", "segment", "q"), np.tile(np.abs(u[:, None, :Q_OBS + 1]), (1, 2, 1)),
                          {"units": "um", "long_name": "mean A_q over the segment"}),
    }
    return writer.finish(summary)


# crash injections run inside the child process ------------------------------------------------------------------

def _kill_self():
    os.kill(os.getpid(), signal.SIGKILL)


def inject_crash(point, at_chunk):
    """Make the at_chunk-th append end in SIGKILL at a chosen point inside it."""
    import harmonicvesicle.io.resume as resume_state
    import harmonicvesicle.io.writer as w

    calls = {"n": 0}
    original_store = w.RunWriter._store_resume_state
    original_append = w.RunWriter.append

    if point == "after_records":          # records written and synced, resume state not yet written
        def store(self, *args):
            calls["n"] += 1
            if calls["n"] == at_chunk:
                _kill_self()
            return original_store(self, *args)
        w.RunWriter._store_resume_state = store
    elif point == "torn_state":           # half of the new resume state reaches the disk (temporary name)
        original_write = resume_state.atomic_write_bytes      # the resume state's writes

        def write(path, data, fsync=True):
            if Path(path).name.endswith(w.STATE_SUFFIX) and calls["n"] == at_chunk:
                with open(str(path) + ".torn.tmp", "wb") as fh:
                    fh.write(data[:len(data) // 2])
                    fh.flush()
                    os.fsync(fh.fileno())
                _kill_self()
            return original_write(path, data, fsync=fsync)

        def store(self, *args):
            calls["n"] += 1
            return original_store(self, *args)
        resume_state.atomic_write_bytes = write
        w.RunWriter._store_resume_state = store
    elif point == "mid_records":          # theta written and the record count synced, A not written
        class KillOnWrite:
            def __init__(self, nc):
                self.nc = nc

            def __setitem__(self, key, value):
                self.nc.sync()
                _kill_self()

        class Proxy:
            def __init__(self, nc):
                self._real = nc
                self.variables = dict(nc.variables)
                self.variables["A"] = KillOnWrite(nc)

            def __getattr__(self, name):
                return getattr(self._real, name)

        def append(self, *args, **kwargs):
            calls["n"] += 1
            if calls["n"] == at_chunk:
                self._nc = Proxy(self._nc)
            return original_append(self, *args, **kwargs)
        w.RunWriter.append = append
    else:
        raise ValueError(point)


def _child(path, *, sleep_s=0.0, crash=None, at_chunk=4):
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import test_writer as t\n"
            f"if {crash!r}: t.inject_crash({crash!r}, {at_chunk})\n"
            f"t.produce(sys.argv[2], sleep_s={sleep_s!r})\n")
    return subprocess.Popen([sys.executable, "-c", code, str(HERE), str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=str(HERE.parents[2]))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run."""
    path = tmp_path_factory.mktemp("ref") / "ref.nc"
    produce(path)
    return path


def _assert_same_file(a, b):
    with xr.open_dataset(a) as da, xr.open_dataset(b) as db:
        xr.testing.assert_identical(da.load(), db.load())
    with netCDF4.Dataset(a) as na, netCDF4.Dataset(b) as nb:
        assert {k: str(na.getncattr(k)) for k in na.ncattrs()} == {k: str(nb.getncattr(k)) for k in nb.ncattrs()}
        assert set(na.variables) == set(nb.variables)


def _assert_prefix_of_reference(part, reference, n_records):
    """The partial file's first n_records records are exactly the uninterrupted run's."""
    with xr.open_dataset(part) as dp, xr.open_dataset(reference) as dr:
        for name in ("time", "theta", "A", "tension", "flow_segment", "modes"):
            got = dp[name].isel(time=slice(0, n_records)).transpose(*dr[name].dims)
            np.testing.assert_array_equal(got.values, dr[name].isel(time=slice(0, n_records)).values, err_msg=name)


# ----------------------------------------------------------------------------------------------------------------

def test_round_trip_layout_units_and_values(tmp_path, reference):
    """A finished file opens with xarray: labelled dims/coords, CF units and long_name on every variable,
    the scene and code version as attributes, complete = 1, values as appended."""
    out = tmp_path / "run.nc"
    produce(out, n_chunks=2)
    assert not partial_path(out).exists()
    with xr.open_dataset(out) as ds:
        assert dict(ds.sizes) == {"realization": N_REAL, "time": 2 * K, "q": Q_OBS + 1, "mode": N_MODES,
                                  "segment": 2}
        assert ds.theta.dims == ("realization", "time")
        assert ds.A.dims == ("realization", "time", "q")
        assert ds.modes.dims == ("realization", "time", "mode")
        for c in ("time", "q", "realization", "mode_l", "mode_m", "segment", "mode"):
            assert c in ds.coords, c
        assert ds.time.dtype == np.float64 and ds.time.attrs["units"] == "s"
        np.testing.assert_allclose(ds.time.values, DT * np.arange(1, 2 * K + 1))
        np.testing.assert_array_equal(ds.q.values, np.arange(Q_OBS + 1))
        np.testing.assert_array_equal(ds.mode_l.values, MODE_LM[:, 0])
        np.testing.assert_array_equal(ds.mode_m.values, MODE_LM[:, 1])
        for name, var in ds.variables.items():
            assert "units" in var.attrs and "long_name" in var.attrs, name
        assert not [v for v in ds.variables if v.startswith("resume")]
        assert ds.attrs["Conventions"].startswith("CF-")
        assert json.loads(ds.attrs["scene"]) == SCENE
        assert ds.attrs["code_version"] == "0.1.0"
        assert ds.attrs["complete"] == 1 and ds.attrs["status"].startswith("complete")
        assert ds.attrs["r0_um"] == 10.0
        np.testing.assert_array_equal(ds.segment_S.values, [3.1, 7.8])
        assert ds.segment_strain_rate_per_s.attrs["units"] == "s-1"
        assert list(ds.regime.values) == ["TT", "TR"]
        assert ds.regime_is_tt.dims == ("realization", "segment")
        assert ds.mean_spectrum.dims == ("realization", "segment", "q")
        # recompute the records from the stored modes: the data are where the interface put them
        u = ds.modes.values  # (realization, time, mode)
        for j in range(2 * K):
            theta, A, tension = _records(u[:, j], j + 1)
            np.testing.assert_array_equal(ds.theta.values[:, j], theta)
            np.testing.assert_array_equal(ds.A.values[:, j], A)
            np.testing.assert_array_equal(ds.tension.values[:, j], tension)
        np.testing.assert_array_equal(ds.flow_segment.values, [0] * (2 * K))
    with xr.open_dataset(reference) as full, xr.open_dataset(out) as short:
        xr.testing.assert_identical(full.modes.isel(time=slice(0, 2 * K)), short.modes)


def test_without_modes_has_no_mode_dimension(tmp_path):
    """write_modes=False: no mode dimension or labels in the output (the state is still resumable)."""
    out = tmp_path / "nomodes.nc"
    produce(out, n_chunks=1, write_modes=False)
    with xr.open_dataset(out) as ds:
        assert "mode" not in ds.sizes and "modes" not in ds and "mode_l" not in ds
        assert list(ds.regime.values) == ["TT", "TR"]


def test_partial_file_readable_and_header_never_grows(tmp_path):
    """While running, the partial file is readable and marked incomplete; appends never rewrite the header
    (its first kilobyte is unchanged, the file grows by exactly the record bytes)."""
    out = tmp_path / "run.nc"
    w = RunWriter.create(out, n_realizations=N_REAL, mode_lm=MODE_LM, q_obs=Q_OBS, write_modes=True,
                         segments=SEGMENTS, attrs=ATTRS, r0_um=10.0)
    part = partial_path(out)
    head0 = part.read_bytes()[8:1024]
    sizes = []
    rng = np.random.default_rng(0)
    for c in range(3):
        t = DT * (np.arange(K) + 1 + c * K)
        w.append(t, rng.random((N_REAL, K)), rng.random((N_REAL, K, Q_OBS + 1)), rng.random((N_REAL, K)),
                 np.zeros(K, int), rng.random((N_REAL, K, N_MODES)), step=(c + 1) * K, u=rng.random((N_REAL, N_MODES)),
                 rng_states=[rng.bit_generator.state] * N_REAL, status=np.zeros((N_REAL, 3)))
        sizes.append(part.stat().st_size)
        assert part.read_bytes()[8:1024] == head0
        with xr.open_dataset(part) as ds:
            assert ds.sizes["time"] == (c + 1) * K
            assert ds.attrs["complete"] == 0 and ds.attrs["status"].startswith("incomplete")
    assert sizes[2] - sizes[1] == sizes[1] - sizes[0] > 0
    assert not out.exists()
    w.close()
    assert part.exists()


@pytest.mark.parametrize("crash", ["after_records", "torn_state", "mid_records"])
def test_kill_inside_an_append_then_resume(tmp_path, reference, crash):
    """SIGKILL at the worst points inside the 4th append: the partial file opens with xarray, holds the
    earlier chunks exactly, is marked incomplete; resume cuts back to chunk 3 and continuing gives a file
    identical to the uninterrupted run."""
    out = tmp_path / "run.nc"
    proc = _child(out, crash=crash, at_chunk=4)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()
    part = partial_path(out)
    with xr.open_dataset(part) as ds:
        assert ds.attrs["complete"] == 0
        n_seen = ds.sizes["time"]
    assert n_seen == 4 * K  # the record count of chunk 4 reached the disk; its resume point did not
    _assert_prefix_of_reference(part, reference, 3 * K if crash == "mid_records" else 4 * K)
    writer, state = RunWriter.resume(out)
    assert state.step == 3 * K and state.n_records == 3 * K and state.time_s == pytest.approx(3 * K * DT)
    with netCDF4.Dataset(part) as nc:
        assert len(nc.dimensions["time"]) == 3 * K
    writer.close()
    produce(out, resume=True)
    assert not part.exists()
    _assert_same_file(out, reference)


def test_kill_at_random_moment_then_resume(tmp_path, reference):
    """A run killed (SIGKILL) while it goes on leaves a readable, incomplete partial file with all chunks
    it had reported; resuming it finishes with exactly the uninterrupted run's file."""
    out = tmp_path / "run.nc"
    proc = _child(out, sleep_s=0.05)
    done = 0
    while done < 3:
        line = proc.stdout.readline()
        assert line, proc.stderr.read()
        done = int(line.split()[1])
    time.sleep(0.012)  # somewhere in the sleep or the next append
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert not out.exists()
    part = partial_path(out)
    with xr.open_dataset(part) as ds:
        assert ds.attrs["complete"] == 0
        n_seen = ds.sizes["time"]
    assert 3 * K <= n_seen < N_CHUNKS * K
    _assert_prefix_of_reference(part, reference, n_seen)
    produce(out, resume=True)
    _assert_same_file(out, reference)


def test_resume_errors(tmp_path, reference):
    """Resume of a missing run, a complete file, an unreadable partial file or one without any chunk
    fails with a specific error naming the path."""
    missing = tmp_path / "missing.nc"
    with pytest.raises(NothingToResumeError, match="missing.nc"):
        RunWriter.resume(missing)
    with pytest.raises(AlreadyCompleteError, match="ref.nc.*complete"):
        RunWriter.resume(reference)
    garbage = tmp_path / "garbage.nc"
    partial_path(garbage).write_bytes(b"not a netCDF file at all")
    with pytest.raises(CorruptPartialFileError, match="garbage.nc.part"):
        RunWriter.resume(garbage)
    empty = tmp_path / "empty.nc"
    RunWriter.create(empty, n_realizations=1, mode_lm=MODE_LM, q_obs=2, write_modes=False, segments=SEGMENTS,
                     attrs={}, r0_um=5.0).close()
    with pytest.raises(NothingToResumeError, match="no completely stored chunk"):
        RunWriter.resume(empty)
    assert issubclass(NothingToResumeError, WriterError)


def test_finish_is_atomic(tmp_path, monkeypatch):
    """No final file exists before finish; a failure while finishing leaves only the partial file (which
    resumes); after finish the final file exists and neither the partial nor the temporary file remains."""
    out = tmp_path / "run.nc"
    w = RunWriter.create(out, n_realizations=1, mode_lm=MODE_LM, q_obs=Q_OBS, write_modes=False,
                         segments=SEGMENTS, attrs=ATTRS, r0_um=10.0)
    w.append([0.1, 0.2], np.zeros((1, 2)), np.zeros((1, 2, Q_OBS + 1)), np.zeros((1, 2)), [0, 0], step=2,
             u=np.ones((1, N_MODES)), rng_states=[np.random.default_rng(1).bit_generator.state],
             status=np.zeros((1, 3)))
    assert not out.exists() and partial_path(out).exists()

    def failing_replace(src, dst):
        raise OSError("disk full (simulated)")
    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(WriterError, match="partial file .* is kept"):
        w.finish({})
    monkeypatch.undo()
    w.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc.part", "run.nc.part.state"]
    w, state = RunWriter.resume(out)
    np.testing.assert_array_equal(state.u, np.ones((1, N_MODES)))
    assert w.finish({}) == out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]
    with xr.open_dataset(out) as ds:
        assert ds.attrs["complete"] == 1


def test_bad_paths_fail_before_writing(tmp_path, reference):
    """Unwritable/missing directories, a directory as path, an existing output or partial file without
    overwrite: a WriterError naming the path, and nothing is left behind."""
    kwargs = dict(n_realizations=1, mode_lm=MODE_LM, q_obs=2, write_modes=False, segments=SEGMENTS, attrs={},
                  r0_um=5.0)
    with pytest.raises(WriterError, match="nodir.*does not exist"):
        RunWriter.create(tmp_path / "nodir" / "run.nc", **kwargs)
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(WriterError, match="afile.*not a directory"):
        RunWriter.create(afile / "run.nc", **kwargs)
    (tmp_path / "adir.nc").mkdir()
    with pytest.raises(WriterError, match="adir.nc.*is a directory"):
        RunWriter.create(tmp_path / "adir.nc", **kwargs)
    before = reference.read_bytes()
    with pytest.raises(WriterError, match="ref.nc.*exists already \\(a complete run\\).*overwrite"):
        RunWriter.create(reference, **kwargs)
    assert reference.read_bytes() == before and not partial_path(reference).exists()
    interrupted = tmp_path / "interrupted.nc"
    RunWriter.create(interrupted, **kwargs).close()
    with pytest.raises(WriterError, match="interrupted.nc.part.*resume it"):
        RunWriter.create(interrupted, **kwargs)
    RunWriter.create(interrupted, overwrite=True, **kwargs).close()  # explicit overwrite starts afresh
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir.nc", "afile", "interrupted.nc.part",
                                                         "interrupted.nc.part.state"]
    if os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        try:
            with pytest.raises(WriterError, match="locked.*not writable"):
                RunWriter.create(locked / "run.nc", **kwargs)
            assert list(locked.iterdir()) == []
        finally:
            locked.chmod(0o700)


def test_overwrite_keeps_old_result_until_finish(tmp_path):
    """overwrite=True leaves the previous complete file in place until the new run's finish replaces it."""
    out = tmp_path / "run.nc"
    produce(out, n_chunks=1)
    old = out.read_bytes()
    w = RunWriter.create(out, n_realizations=1, mode_lm=MODE_LM, q_obs=2, write_modes=False, segments=SEGMENTS,
                         attrs={"code_version": "0.2.0"}, r0_um=5.0, overwrite=True)
    assert out.read_bytes() == old
    w.append([1.0], np.zeros((1, 1)), np.zeros((1, 1, 3)), np.zeros((1, 1)), [1], step=1, u=np.zeros((1, N_MODES)),
             rng_states=[{"bit_generator": "PCG64"}], status=np.zeros((1, 3)))
    w.finish({})
    with xr.open_dataset(out) as ds:
        assert ds.attrs["code_version"] == "0.2.0" and ds.sizes["time"] == 1


@pytest.mark.parametrize("bit_generator", ["PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937"])
def test_rng_states_resume_exactly(tmp_path, bit_generator):
    """The stored bit_generator.state (128-bit PCG64 words, MT19937 key arrays) restores the same stream."""
    out = tmp_path / "run.nc"
    g = np.random.Generator(getattr(np.random, bit_generator)(12345))
    g.standard_normal(7)
    g.integers(0, 10, 3, dtype=np.uint32)  # leaves a buffered 32-bit half-word in some generators
    w = RunWriter.create(out, n_realizations=1, mode_lm=MODE_LM, q_obs=1, write_modes=False, segments=SEGMENTS,
                         attrs={}, r0_um=1.0)
    w.append([0.5], np.zeros((1, 1)), np.zeros((1, 1, 2)), np.zeros((1, 1)), [0], step=1, u=np.zeros((1, N_MODES)),
             rng_states=[g.bit_generator.state], status=np.zeros((1, 3)))
    w.close()
    expected = g.standard_normal(5)
    _, state = RunWriter.resume(out)
    h = np.random.Generator(getattr(np.random, bit_generator)())
    h.bit_generator.state = state.rng_states[0]
    np.testing.assert_array_equal(h.standard_normal(5), expected)


def test_bad_values_are_named(tmp_path):
    """Validation at the boundary: nested attributes, bad segments, wrong shapes, time going backwards and
    an RNG state that JSON cannot hold raise ParameterError naming the field."""
    kw = dict(n_realizations=2, mode_lm=MODE_LM, q_obs=2, write_modes=False, segments=SEGMENTS, r0_um=5.0)
    with pytest.raises(ParameterError, match="attrs\\['scene'\\].*JSON"):
        RunWriter.create(tmp_path / "a.nc", attrs={"scene": {"a": 1}}, **kw)
    with pytest.raises(ParameterError, match="segments\\[0\\].Lambda.*missing"):
        RunWriter.create(tmp_path / "a.nc", attrs={}, **{**kw, "segments": [dict(start_s=0, end_s=1,
                         strain_rate_per_s=1, vorticity_per_s=1, S=1)]})
    with pytest.raises(ParameterError, match="mode_lm"):
        RunWriter.create(tmp_path / "a.nc", attrs={}, **{**kw, "mode_lm": np.array([[2, 3]])})
    assert list(tmp_path.iterdir()) == []
    w = RunWriter.create(tmp_path / "a.nc", attrs={}, **kw)
    good = dict(step=1, u=np.zeros((2, N_MODES)), rng_states=[{}, {}], status=np.zeros((2, 3)))
    with pytest.raises(ParameterError, match="theta.*shape"):
        w.append([1.0], np.zeros((1, 1)), np.zeros((2, 1, 3)), np.zeros((2, 1)), [0], **good)
    w.append([1.0], np.zeros((2, 1)), np.zeros((2, 1, 3)), np.zeros((2, 1)), [0], **good)
    with pytest.raises(ParameterError, match="time_s.*increasing"):
        w.append([0.5], np.zeros((2, 1)), np.zeros((2, 1, 3)), np.zeros((2, 1)), [0], **good)
    with pytest.raises(ParameterError, match="rng_states\\[0\\].*JSON"):
        w.append([2.0], np.zeros((2, 1)), np.zeros((2, 1, 3)), np.zeros((2, 1)), [0],
                 **{**good, "rng_states": [{"key": object()}, {}]})
    with pytest.raises(ParameterError, match="summary\\['x'\\] attrs"):
        w.finish({"x": (("segment",), np.zeros(2), {"units": "1"})})
    w.close()


def test_resume_with_another_scene_is_refused(tmp_path):
    """The resume state holds the scene: resuming with another one is refused, naming the fields that differ,
    and the partial files are left as they were."""
    out = tmp_path / "run.nc"
    w = RunWriter.create(out, n_realizations=N_REAL, mode_lm=MODE_LM, q_obs=Q_OBS, write_modes=False,
                         segments=SEGMENTS, attrs=ATTRS, r0_um=10.0)
    w.append([0.1], np.zeros((N_REAL, 1)), np.zeros((N_REAL, 1, Q_OBS + 1)), np.zeros((N_REAL, 1)), [0], step=1,
             u=np.zeros((N_REAL, N_MODES)), rng_states=[{}] * N_REAL, status=np.zeros((N_REAL, 3)))
    w.close()
    before = partial_path(out).read_bytes()
    other = {**SCENE, "vesicle": {**SCENE["vesicle"], "excess_area": 0.5}, "run": {**SCENE["run"], "seed": 8}}
    with pytest.raises(SceneMismatchError, match="run.seed: 7 in the file, 8 now; vesicle.excess_area: 0.71 in the file, 0.5 now"):
        RunWriter.resume(out, attrs={**ATTRS, "scene": json.dumps(other, sort_keys=True)})
    with pytest.raises(SceneMismatchError, match="code_version"):
        RunWriter.resume(out, attrs={**ATTRS, "code_version": "0.2.0"})
    assert partial_path(out).read_bytes() == before
    w, state = RunWriter.resume(out, attrs=ATTRS)          # the same scene resumes
    assert state.n_records == 1
    w.close()


def test_one_run_per_output_path(tmp_path):
    """A second writer on a path that another process writes is refused (nothing of the first is touched,
    with or without overwrite); when the holder is killed the lock is free again."""
    out = tmp_path / "run.nc"
    proc = _child(out, sleep_s=0.3)
    assert proc.stdout.readline().startswith("chunk 1"), proc.stderr.read()
    for overwrite in (False, True):
        with pytest.raises(OutputBusyError, match="run.nc is being written by another run \\(process"):
            RunWriter.create(out, n_realizations=1, mode_lm=MODE_LM, q_obs=2, write_modes=False,
                             segments=SEGMENTS, attrs={}, r0_um=5.0, overwrite=overwrite)
    with pytest.raises(OutputBusyError):
        RunWriter.resume(out)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    with xr.open_dataset(partial_path(out)) as ds:
        assert ds.sizes["time"] >= K
    w, state = RunWriter.resume(out)      # the killed holder left no stuck lock
    assert state.n_records >= K
    w.close()


def test_flipped_record_byte_found_on_resume(tmp_path):
    """Each chunk's record bytes carry a sha256: one flipped byte in chunk 1 is found on resume and the
    message names the chunk, its records and times."""
    out = tmp_path / "run.nc"
    produce(out, n_chunks=3)
    out.unlink()
    w = RunWriter.create(out, n_realizations=N_REAL, mode_lm=MODE_LM, q_obs=Q_OBS, write_modes=True,
                         segments=SEGMENTS, attrs=ATTRS, r0_um=10.0)
    rng = np.random.default_rng(0)
    for c in range(3):
        t = DT * (np.arange(K) + 1 + c * K)
        w.append(t, rng.random((N_REAL, K)), rng.random((N_REAL, K, Q_OBS + 1)), rng.random((N_REAL, K)),
                 np.zeros(K, int), rng.random((N_REAL, K, N_MODES)), step=(c + 1) * K,
                 u=rng.random((N_REAL, N_MODES)), rng_states=[{}] * N_REAL, status=np.zeros((N_REAL, 3)))
    w.close()
    state = json.loads(state_path(out).read_text())["state"]
    offset = state["record_begin"] + (K + 2) * state["record_size"] + 13      # inside chunk 1
    data = bytearray(partial_path(out).read_bytes())
    data[offset] ^= 0x10
    partial_path(out).write_bytes(bytes(data))
    with pytest.raises(CorruptPartialFileError, match=f"chunk 1 .*records {K}..{2 * K - 1}, t = 0.6 .. 1 s.*"
                                                      "does not match its checksum"):
        RunWriter.resume(out)
    state_path(out).write_text(state_path(out).read_text().replace('"end":5', '"end":6', 1))
    with pytest.raises(CorruptPartialFileError, match="resume state .* does not match its checksum"):
        RunWriter.resume(out)


def test_segment_without_strain_stores_missing_lambda(tmp_path):
    """S and Lambda of a segment without strain are missing values (NaN), not 0 (which would mean pure strain)."""
    out = tmp_path / "run.nc"
    segs = [dict(SEGMENTS[0], strain_rate_per_s=0.0, vorticity_per_s=0.0, S=math.nan, Lambda=math.nan),
            SEGMENTS[1]]
    w = RunWriter.create(out, n_realizations=1, mode_lm=MODE_LM, q_obs=2, write_modes=False, segments=segs,
                         attrs={}, r0_um=5.0)
    w.append([1.0], np.zeros((1, 1)), np.zeros((1, 1, 3)), np.zeros((1, 1)), [0], step=1, u=np.zeros((1, N_MODES)),
             rng_states=[{}], status=np.zeros((1, 3)))
    w.finish({})
    with xr.open_dataset(out) as ds:
        assert np.isnan(ds.segment_Lambda.values[0]) and np.isnan(ds.segment_S.values[0])
        assert ds.segment_Lambda.values[1] == 2.1
    with pytest.raises(ParameterError, match="segments\\[0\\].start_s"):
        RunWriter.create(tmp_path / "b.nc", n_realizations=1, mode_lm=MODE_LM, q_obs=2, write_modes=False,
                         segments=[dict(SEGMENTS[0], start_s=math.nan)], attrs={}, r0_um=5.0)


@pytest.mark.parametrize("attr_chars", [1_000, 7_000, 30_000])
def test_long_header_attributes_do_not_move_the_records(tmp_path, attr_chars):
    """The resume state's record offset is the header's own (the first record variable's begin), not the file's
    length after the header is written: with global attributes of a few to tens of kB (a long step_choice, a
    scene with many segments) netCDF may write past the start of the record section, and a writer that took
    the file's length for it refused its own first chunk ("shorter than its records"). The file is complete
    and each record reads back."""
    from harmonicvesicle.io.schema import record_bytes, record_layout

    part = tmp_path / "p.nc"
    writer = RunWriter.create(part, n_realizations=N_REAL, mode_lm=MODE_LM, q_obs=Q_OBS, write_modes=True,
                              segments=SEGMENTS, attrs={**ATTRS, "notes": "x" * attr_chars}, r0_um=10.0)
    begin, size = record_layout(writer.partial_path)
    u = np.zeros((N_REAL, N_MODES))
    for chunk in range(2):
        steps = np.arange(chunk * K + 1, (chunk + 1) * K + 1)
        recs = [_records(u, int(st)) for st in steps]
        writer.append(steps * DT, np.stack([r[0] for r in recs], axis=1), np.stack([r[1] for r in recs], axis=1),
                      np.stack([r[2] for r in recs], axis=1), np.zeros(K, dtype=np.int32),
                      np.repeat(u[:, None], K, axis=1), step=int(steps[-1]), u=u,
                      rng_states=[np.random.default_rng(0).bit_generator.state] * N_REAL,
                      status=np.zeros((N_REAL, 3)))
    writer.close()
    resumed, state = RunWriter.resume(part)
    assert state.n_records == 2 * K
    resumed.close()
    assert size == record_bytes(N_REAL, Q_OBS, N_MODES, True, 0) and begin >= 8
