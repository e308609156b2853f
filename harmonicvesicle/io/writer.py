"""Writer stage: the netCDF output of a run, appended in chunks, crash-safe and resumable.

The run loop creates a :class:`RunWriter`, appends chunks of observables
(``theta``, ``A``, ``tension``, the flow segment of each record and, when
asked, the raw mode amplitudes) as the run goes on, and finally calls
:meth:`RunWriter.finish` with the per-segment analysis. This module knows
nothing of the integrator or the observers; it only stores arrays.

On-disk design (three files beside the output ``PATH`` while a run goes on)
--------------------------------------------------------------------------
* ``PATH.part``: the records, a classic netCDF file (64-bit offsets). Its
  header is written once, at creation; the records are appended along the
  unlimited ``time`` dimension. The file is readable (xarray, ncdump) at any
  time. A kill leaves a header and previously synced records intact (classic
  netCDF has no B-tree or free-space metadata that a kill can tear).
* ``PATH.part.state``: the resume state, JSON: a digest of the scene and of
  the file's layout, the sha256 of the header bytes and of every chunk's
  record bytes, and the state at the last chunk (step, time, ``u``, status,
  and every realisation's ``bit_generator.state``; JSON keeps the 128-bit
  PCG64 words and every float exactly). One append is: write and sync the
  records; write the new state beside the old one, sync it and rename it over
  the old one. A kill at any moment leaves the previous state valid. Resuming
  verifies the header and every chunk against their digests (flipped bytes
  are found, and the message says in which records), cuts the record file
  back to the state's record count, and continues; the result is the same file
  as an uninterrupted run. Resuming with another scene is refused, naming the
  fields that differ.
* ``PATH.lock``: held (``flock``) by the one process that writes ``PATH``; a
  second run on the same path is refused while the first holds it; the kernel
  releases it when the holder dies.

:meth:`RunWriter.finish` writes a fresh, tidy final file (netCDF4/HDF5 with
zlib compression, dimensions ordered ``(realization, time, ...)``, the
summary variables added, ``complete = 1``) under a temporary name, renames it
to ``PATH`` (atomic on POSIX) and only then removes the partial files. A crash
while finishing leaves the partial files untouched, so the run can be resumed.

Stage: io. The writer is split by concern: :mod:`~harmonicvesicle.io.schema` (names, units, the record
layout and the partial file's header), :mod:`~harmonicvesicle.io.resume` (the resume state and its
verification), :mod:`~harmonicvesicle.io.final` (the final file), :mod:`~harmonicvesicle.io.paths` (the
files beside ``PATH`` and its lock) and :mod:`~harmonicvesicle.io.errors`; this module holds
:class:`RunWriter`, which ties them together, and re-exports their public names. Imports
:mod:`harmonicvesicle.errors` and the io modules only.
"""

from __future__ import annotations

import math
import numbers
import os
from pathlib import Path

import netCDF4
import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.io.errors import (AlreadyCompleteError, CorruptPartialFileError, NothingToResumeError,
                                       OutputBusyError, SceneMismatchError, WriterError)
from harmonicvesicle.io.files import PathLock, atomic_write, fsync_directory
from harmonicvesicle.io.final import validate_summary, write_final
from harmonicvesicle.io.paths import (PARTIAL_SUFFIX, STATE_SUFFIX, TEMPORARY_SUFFIX, check_paths_for_create,
                                      is_complete_output, partial_path, state_path, take_lock, temporary_path)
from harmonicvesicle.io.resume import (ResumeState, check_scene, chunk_digest, cut_records, encode_json_value,
                                       read_state, resume_state_of, sha256, verify_records, write_state)
from harmonicvesicle.io.schema import (N_STATUS_FIELDS, PARTIAL_FORMAT, WRITER_FORMAT_VERSION, as_float_array,
                                       check_extra_records, define_partial, record_bytes, record_layout,
                                       validate_create)

__all__ = ["RunWriter", "ResumeState", "WriterError", "NothingToResumeError", "AlreadyCompleteError",
           "CorruptPartialFileError", "SceneMismatchError", "OutputBusyError", "partial_path", "state_path",
           "record_bytes", "PARTIAL_SUFFIX", "STATE_SUFFIX", "TEMPORARY_SUFFIX"]


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _start_partial(part: Path, spath: Path, *, n_real, lm, q_obs, write_modes, seg_table, stored_attrs, attrs,
                   r0_um, extra_records, fsync):
    """Write the header of a new partial file and its first resume state; returns (nc, state). On failure
    both files are removed and a :class:`WriterError` (or the ParameterError) is raised."""
    nc = None
    try:
        nc = netCDF4.Dataset(part, "w", format=PARTIAL_FORMAT, clobber=False)
        define_partial(nc, n_real=n_real, lm=lm, q_obs=q_obs, write_modes=bool(write_modes),
                       seg_table=seg_table, attrs=stored_attrs, r0_um=r0_um, extra_records=extra_records)
        nc.sync()
        if fsync:
            _fsync_file(part)
        # where the records start, from the header (the library may have written past it, e.g. a long
        # header's padding: the file's length is not the record section's start)
        begin, size = record_layout(part)
        if size != record_bytes(n_real, q_obs, int(lm.shape[0]), bool(write_modes), len(extra_records)):
            raise WriterError(f"{str(part)!r}: the netCDF library laid out {size} bytes per record, the writer "
                              "expects another size")
        with open(part, "rb") as fh:
            head = fh.read(begin)
        state = {
            "writer_format": WRITER_FORMAT_VERSION,
            "attrs": encode_json_value(dict(attrs)),
            "layout": {"n_realizations": n_real, "q_obs": q_obs, "n_modes": int(lm.shape[0]),
                       "mode_lm": lm.tolist(), "n_segments": int(seg_table.shape[0]),
                       "write_modes": bool(write_modes), "extra_records": [x[0] for x in extra_records]},
            "record_begin": begin,
            "record_size": record_bytes(n_real, q_obs, int(lm.shape[0]), bool(write_modes),
                                        len(extra_records)),
            "header_sha256": sha256(head[:4], head[8:]),
            "chunks": [],
            "resume": None,
        }
        write_state(spath, state, fsync)
    except BaseException as exc:
        if nc is not None:
            try:
                nc.close()
            except Exception:
                pass
        for p in (part, spath):
            try:
                p.unlink()
            except OSError:
                pass
        if isinstance(exc, (ParameterError, KeyboardInterrupt, SystemExit)):
            raise
        raise WriterError(f"cannot create the partial output file {str(part)!r}: {exc}") from exc
    return nc, state


def _encode_rng_states(rng_states, n_real: int) -> list:
    if not isinstance(rng_states, (list, tuple)) or len(rng_states) != n_real:
        raise ParameterError("rng_states", type(rng_states).__name__,
                             f"a list of {n_real} bit_generator.state dicts")
    rng = []
    for i, st in enumerate(rng_states):
        if not isinstance(st, dict):
            raise ParameterError(f"rng_states[{i}]", type(st).__name__, "a bit_generator.state dict")
        try:
            rng.append(encode_json_value(st))
        except TypeError as exc:
            raise ParameterError(f"rng_states[{i}]", st, f"a JSON-storable state dict ({exc})") from exc
    return rng


class RunWriter:
    """Chunked, crash-safe, resumable netCDF output of one run (see the module docstring for the design).

    Use :meth:`create` for a new run and :meth:`resume` for an interrupted one;
    never call the constructor directly.
    """

    def __init__(self, *, path: Path, nc: netCDF4.Dataset, lock: PathLock, state: dict, fsync: bool):
        self.path = Path(path)
        self.partial_path = partial_path(self.path)
        self.state_path = state_path(self.path)
        self._nc = nc
        self._lock = lock
        self._state = state
        self._fsync = fsync
        self._broken = False
        self._closed = False
        layout = state["layout"]
        self.n_realizations = int(layout["n_realizations"])
        self.q_obs = int(layout["q_obs"])
        self.n_modes = int(layout["n_modes"])
        self.n_segments = int(layout["n_segments"])
        self.write_modes = bool(layout["write_modes"])
        self.extra_records = tuple(layout.get("extra_records", ()))
        chunks = state["chunks"]
        self._n_records = chunks[-1]["end"] if chunks else 0
        self._last_time_s = chunks[-1]["t_last"] if chunks else -math.inf
        self._last_step = int(state["resume"]["step"]) if state["resume"] else 0

    # ------------------------------------------------------------------------------------------------ creation
    @classmethod
    def create(cls, path, *, n_realizations: int, mode_lm, q_obs: int, write_modes: bool, segments: list,
               attrs: dict, r0_um: float, overwrite: bool = False, fsync: bool = True,
               extra_records: tuple = ()) -> "RunWriter":
        """Create the partial files of a new run, with every dimension, variable and attribute.

        ``overwrite`` replaces an existing output (the old final file stays in place until the new
        one is finished) or the partial files of an interrupted run; without it either is refused.
        ``fsync`` also forces each chunk to the disk (survives power loss, not only a killed
        process). ``extra_records``: further per-realisation float record variables, each
        ``(name, units, long_name, comment)``, appended through ``append(extras={name: values})``.

        Raises :class:`~harmonicvesicle.errors.ParameterError` for bad values, :class:`OutputBusyError`
        when another process writes the path, and :class:`WriterError` for a bad path, before
        anything is written.
        """
        path = Path(path)
        n_real, lm, q_obs, seg_table, stored_attrs, r0_um = validate_create(
            n_realizations, mode_lm, q_obs, segments, attrs, r0_um)
        extra_records = check_extra_records(extra_records)
        check_paths_for_create(path, overwrite=True)          # directory and type checks
        lock = take_lock(path)
        try:
            part = check_paths_for_create(path, overwrite)
            spath = state_path(path)
            if overwrite:
                for p in (part, spath):
                    if p.exists():
                        p.unlink()
            elif spath.exists():
                raise WriterError(f"resume state {str(spath)!r} of an interrupted run exists; resume it or pass "
                                  "overwrite=True to start afresh")
            nc, state = _start_partial(part, spath, n_real=n_real, lm=lm, q_obs=q_obs, write_modes=write_modes,
                                       seg_table=seg_table, stored_attrs=stored_attrs, attrs=attrs, r0_um=r0_um,
                                       extra_records=extra_records, fsync=fsync)
        except BaseException:
            lock.release()
            raise
        return cls(path=path, nc=nc, lock=lock, state=state, fsync=fsync)

    # ------------------------------------------------------------------------------------------------ resume
    @classmethod
    def resume(cls, path, *, attrs: dict | None = None, fsync: bool = True) -> tuple["RunWriter", ResumeState]:
        """Reopen the partial file of an interrupted run at its last completely stored chunk.

        ``attrs`` are the attributes the resuming run would write (the scene above all): if they
        differ from the stored ones the resume is refused with :class:`SceneMismatchError`, naming
        what differs. The header and every chunk are checked against their sha256 digests
        (:class:`CorruptPartialFileError` names the damaged records). Records written after the last
        stored chunk are cut off, so that continuing from the returned state reproduces an
        uninterrupted run. Raises :class:`NothingToResumeError` when there is no partial file (or no
        completed chunk in it) and :class:`AlreadyCompleteError` when the run is complete.
        """
        path = Path(path)
        part, spath = partial_path(path), state_path(path)
        if not part.exists() and not spath.exists():
            if path.exists() and is_complete_output(path):
                raise AlreadyCompleteError(f"output file {str(path)!r} is complete already; nothing to resume")
            if path.exists():
                raise NothingToResumeError(f"no partial file {str(part)!r} to resume; {str(path)!r} exists but "
                                           "is not a complete run of this writer")
            raise NothingToResumeError(f"no partial file {str(part)!r} to resume (and no output {str(path)!r})")
        lock = take_lock(path)
        try:
            state = read_state(spath, part)
            if attrs is not None:
                check_scene(part, state, attrs)
            if state["resume"] is None:
                raise NothingToResumeError(f"partial file {str(part)!r} holds no completely stored chunk; start "
                                           "the run afresh (overwrite=True)")
            n_keep = verify_records(part, state)
            cut_records(part, state, n_keep)
            tmp = temporary_path(path)
            if tmp.exists():
                tmp.unlink()  # a final file left half-written by a crash during finish
            try:
                nc = netCDF4.Dataset(part, "a")
            except Exception as exc:
                raise CorruptPartialFileError(f"cannot reopen the partial file {str(part)!r}: {exc}") from exc
        except BaseException:
            lock.release()
            raise
        resume_state = resume_state_of(state, n_keep)
        return cls(path=path, nc=nc, lock=lock, state=state, fsync=fsync), resume_state

    # ------------------------------------------------------------------------------------------------ append
    @property
    def n_records(self) -> int:
        """Time records stored so far."""
        return self._n_records

    def _check_times(self, time_s) -> np.ndarray:
        time_s = np.asarray(time_s, dtype=np.float64)
        if time_s.ndim != 1:
            raise ParameterError("time_s", f"array of shape {time_s.shape}", "a 1-D array of record times")
        k = time_s.shape[0]
        if not np.all(np.isfinite(time_s)):
            raise ParameterError("time_s", time_s, "finite times")
        if k and (np.any(np.diff(time_s) <= 0) or not time_s[0] > self._last_time_s):
            raise ParameterError("time_s", time_s, f"strictly increasing and after the last stored time "
                                 f"{self._last_time_s!r} s")
        return time_s

    def _check_records(self, k, theta, A, tension, segment, modes, extras):
        """The k records to append, checked: (theta, A, tension, segment, modes, extras) as arrays."""
        n_real = self.n_realizations
        theta = as_float_array("theta", theta, (n_real, k))
        A = as_float_array("A", A, (n_real, k, self.q_obs + 1))
        tension = as_float_array("tension", tension, (n_real, k))
        extras = dict(extras or {})
        if set(extras) != set(self.extra_records):
            raise ParameterError("extras", sorted(extras), f"values for exactly {sorted(self.extra_records)}")
        extras = {n: as_float_array(f"extras[{n!r}]", v, (n_real, k)) for n, v in extras.items()}
        segment = np.asarray(segment)
        if segment.shape != (k,) or (k and not np.issubdtype(segment.dtype, np.integer)):
            raise ParameterError("segment", f"array of shape {segment.shape} and dtype {segment.dtype}",
                                 f"an integer array of shape ({k},)")
        if k and (segment.min() < 0 or segment.max() >= self.n_segments):
            raise ParameterError("segment", segment, f"indices 0..{self.n_segments - 1}")
        if self.write_modes:
            if modes is None:
                raise ParameterError("modes", None, "an array (the writer was created with write_modes=True)")
            modes = as_float_array("modes", modes, (n_real, k, self.n_modes))
        return theta, A, tension, segment, modes, extras

    def _check_resume_point(self, time_s, step, u, rng_states, status, state_time_s):
        """The resume state to store with the chunk: {step, time_s, u, status, rng}, checked."""
        n_real = self.n_realizations
        k = time_s.shape[0]
        if isinstance(step, bool) or not isinstance(step, numbers.Integral) or step < self._last_step:
            raise ParameterError("step", step, f"an integer >= the last stored step {self._last_step}")
        if step > 2 ** 53:
            raise ParameterError("step", step, "<= 2**53")
        u = as_float_array("u", u, (n_real, self.n_modes))
        status = as_float_array("status", status, (n_real, N_STATUS_FIELDS))
        if state_time_s is None:
            if k == 0:
                raise ParameterError("state_time_s", None, "a time (required when no records are appended)")
            state_time_s = float(time_s[-1])
        state_time_s = float(state_time_s)
        if not math.isfinite(state_time_s):
            raise ParameterError("state_time_s", state_time_s, "a finite time")
        rng = _encode_rng_states(rng_states, n_real)
        return {"step": int(step), "time_s": state_time_s, "u": u.tolist(), "status": status.tolist(), "rng": rng}

    def _write_records(self, n0, time_s, theta, A, tension, segment, modes, extras):
        """Write and sync k records from record n0 on; returns the chunk's entry of the resume state."""
        nc = self._nc
        k = time_s.shape[0]
        sl = slice(n0, n0 + k)
        nc.variables["time"][sl] = time_s
        nc.variables["theta"][sl, :] = theta.T
        nc.variables["A"][sl, :, :] = A.transpose(1, 0, 2)
        nc.variables["tension"][sl, :] = tension.T
        for name, values in extras.items():
            nc.variables[name][sl, :] = values.T
        nc.variables["flow_segment"][sl] = segment.astype(np.int32)
        if self.write_modes:
            nc.variables["modes"][sl, :, :] = modes.transpose(1, 0, 2)
        self._sync()  # records (and the header's record count) on disk before the resume point moves
        return {"start": n0, "end": n0 + k, "t_first": float(time_s[0]), "t_last": float(time_s[-1]),
                "sha256": chunk_digest(self.partial_path, self._state, n0, n0 + k)}

    def append(self, time_s, theta, A, tension, segment, modes=None, *, step: int, u, rng_states, status,
               state_time_s: float | None = None, extras: dict | None = None) -> None:
        """Append k records along ``time`` and store the resume state; the files are consistent on disk after.

        ``state_time_s`` is the time of the state ``u`` at ``step`` (default:
        the last record's time). ``modes`` is required when the writer was
        created with ``write_modes=True`` and ignored otherwise. ``extras`` holds
        a (n_realizations, k) array for every one of the writer's ``extra_records``. k = 0 only
        updates the resume state.
        """
        self._check_open()
        time_s = self._check_times(time_s)
        k = time_s.shape[0]
        theta, A, tension, segment, modes, extras = self._check_records(k, theta, A, tension, segment, modes,
                                                                        extras)
        resume = self._check_resume_point(time_s, step, u, rng_states, status, state_time_s)
        n0 = self._n_records
        try:
            chunk = None
            if k:
                chunk = self._write_records(n0, time_s, theta, A, tension, segment, modes, extras)
            self._store_resume_state(chunk, resume)
            if k:
                self._n_records = n0 + k
                self._last_time_s = float(time_s[-1])
            self._last_step = int(step)
        except BaseException as exc:
            self._broken = True
            if isinstance(exc, Exception):
                raise WriterError(f"appending to {str(self.partial_path)!r} failed: {exc}; the file stays at its "
                                  "last resume point (resume it)") from exc
            raise

    def _store_resume_state(self, chunk, resume):
        state = dict(self._state, chunks=self._state["chunks"] + ([chunk] if chunk else []), resume=resume)
        write_state(self.state_path, state, self._fsync)
        self._state = state

    def _sync(self):
        self._nc.sync()
        if self._fsync:
            _fsync_file(self.partial_path)

    # ------------------------------------------------------------------------------------------------ finish
    def finish(self, summary: dict, drop: tuple = ()) -> Path:
        """Write the final file with the summary variables, mark it complete and make it appear atomically.

        ``summary`` maps variable names to ``(dims, values, attrs)`` with dims
        among realization, segment, q and attrs holding at least ``units`` and
        ``long_name`` (summary-only dimensions ``snapshot``, ``phi``, ``regime_class``, ``window`` and
        ``dwell`` are sized by the values).
        ``drop`` names record variables kept in the partial file (for the analysis) but left out
        of the final file. The partial files are removed; returns the final path.
        """
        self._check_open()
        summary = validate_summary(summary, nc=self._nc, n_realizations=self.n_realizations,
                                   n_segments=self.n_segments, q_obs=self.q_obs)
        if self._n_records < 1:
            raise WriterError(f"cannot finish {str(self.path)!r}: no records were appended")
        if self.path.is_dir():
            raise WriterError(f"cannot finish {str(self.path)!r}: it is a directory")
        try:
            atomic_write(self.path, lambda tmp: self._write_final(tmp, summary, tuple(drop)), fsync=self._fsync)
        except BaseException as exc:
            if isinstance(exc, Exception):
                raise WriterError(f"finishing {str(self.path)!r} failed: {exc}; the partial file "
                                  f"{str(self.partial_path)!r} is kept (resume it)") from exc
            raise
        self._close_handles(release=False)
        for p in (self.partial_path, self.state_path):
            try:
                p.unlink()
            except OSError:
                pass
        fsync_directory(self.path.parent if str(self.path.parent) else Path("."))
        self._lock.release()
        return self.path

    def _write_final(self, tmp: Path, summary: dict, drop: tuple = ()) -> None:
        write_final(self._nc, tmp, summary, drop, n_rec=self._n_records, n_realizations=self.n_realizations)

    # ------------------------------------------------------------------------------------------------ closing
    def _check_open(self):
        if self._closed:
            raise WriterError(f"writer of {str(self.path)!r} is closed")
        if self._broken:
            raise WriterError(f"writer of {str(self.path)!r} failed during an append; resume the partial file")

    def _close_handles(self, release: bool = True):
        if self._closed:
            return
        self._closed = True
        try:
            self._nc.close()
        finally:
            if release:
                self._lock.release()

    def close(self) -> None:
        """Close without finishing: the partial files stay, at their last resume point, and can be resumed."""
        self._close_handles()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()
        return False

    def __repr__(self):
        state = "closed" if self._closed else f"{self._n_records} records"
        return f"RunWriter({str(self.path)!r}, {state})"
