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
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import netCDF4
import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.io.files import PathBusyError, PathLock, atomic_write, atomic_write_bytes, fsync_directory

__all__ = ["RunWriter", "ResumeState", "WriterError", "NothingToResumeError", "AlreadyCompleteError",
           "CorruptPartialFileError", "SceneMismatchError", "OutputBusyError", "partial_path", "state_path",
           "record_bytes", "PARTIAL_SUFFIX", "STATE_SUFFIX", "TEMPORARY_SUFFIX"]

PARTIAL_SUFFIX = ".part"
STATE_SUFFIX = ".part.state"
TEMPORARY_SUFFIX = ".tmp"
WRITER_FORMAT_VERSION = 2
PARTIAL_FORMAT = "NETCDF3_64BIT_OFFSET"
COMPLEVEL = 4                  # zlib level of the final (netCDF4/HDF5) file
SUMMARY_DIMS = ("realization", "segment", "q", "snapshot", "phi", "regime_class", "window", "dwell")
SEGMENT_KEYS = ("start_s", "end_s", "strain_rate_per_s", "vorticity_per_s", "S", "Lambda")
OPTIONAL_SEGMENT_KEYS = ("S", "Lambda")      # NaN where the segment has no strain
RESERVED_ATTRS = ("Conventions", "complete", "status", "r0_um", "harmonicvesicle_writer_format")
N_STATUS_FIELDS = 3
_INT32_MIN, _INT32_MAX = -2 ** 31, 2 ** 31 - 1
_COPY_BLOCK_ELEMENTS = 1 << 21  # values copied per block when writing the final file


class WriterError(RuntimeError):
    """The output file cannot be created, appended to, resumed or finished; the message names the path."""


class NothingToResumeError(WriterError):
    """There is no partial file to resume, or it holds no completed chunk yet (start the run afresh)."""


class AlreadyCompleteError(WriterError):
    """The run's output file is complete already; there is nothing to resume."""


class CorruptPartialFileError(WriterError):
    """The partial file cannot be read, is not a partial file of this writer, or fails its checksums."""


class SceneMismatchError(WriterError):
    """The partial file belongs to another scene (or another layout) than the run that tries to resume it."""


class OutputBusyError(WriterError):
    """Another process is writing the same output path."""


@dataclass(frozen=True)
class ResumeState:
    """Where an interrupted run stands: the state at its last completely stored chunk.

    ``u`` is (n_realizations, n_modes), ``status`` (n_realizations, 3) and
    ``rng_states`` one ``bit_generator.state`` dict per realisation (assign it
    to ``Generator.bit_generator.state``). ``n_records`` is the number of
    time records kept in the file.
    """

    step: int
    time_s: float
    u: np.ndarray
    rng_states: list
    status: np.ndarray
    n_records: int


def partial_path(path) -> Path:
    """The partial record file of the run whose final output is ``path``."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


def state_path(path) -> Path:
    """The resume state of the run whose final output is ``path``."""
    path = Path(path)
    return path.with_name(path.name + STATE_SUFFIX)


def _temporary_path(path) -> Path:
    path = Path(path)
    return path.with_name(path.name + TEMPORARY_SUFFIX)


RECORD_NAMES = ("time", "theta", "A", "tension", "flow_segment", "modes")


def record_bytes(n_realizations: int, q_obs: int, n_modes: int, write_modes: bool, n_extra: int = 0) -> int:
    """Bytes of one time record in the partial file (the final file is at most as large, uncompressed)."""
    per = 8 + 4 + n_realizations * 8 * (1 + (q_obs + 1) + 1 + (n_modes if write_modes else 0) + n_extra)
    return per + (-per) % 4


# ----------------------------------------------------------------------------------------------------------------
# small helpers


def _encode_json_value(obj):
    """bit_generator.state (nested dicts, Python/NumPy ints, arrays) -> JSON-able, exactly."""
    if isinstance(obj, dict):
        out = {}
        for key, value in obj.items():
            if not isinstance(key, str):
                raise TypeError(f"state dict keys must be str, got {key!r}")
            out[key] = _encode_json_value(value)
        return out
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": obj.tolist(), "dtype": obj.dtype.str, "shape": list(obj.shape)}
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, numbers.Integral):
        return int(obj)
    if isinstance(obj, numbers.Real):
        value = float(obj)
        if not math.isfinite(value):
            raise TypeError(f"non-finite float {value!r} in a state dict")
        return value
    if isinstance(obj, (str, type(None))):
        return obj
    if isinstance(obj, (list, tuple)):
        return [_encode_json_value(v) for v in obj]
    raise TypeError(f"cannot store a value of type {type(obj).__name__} in a state dict")


def _decode_json_value(obj):
    if isinstance(obj, dict):
        if "__ndarray__" in obj:
            return np.array(obj["__ndarray__"], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"])
        return {key: _decode_json_value(value) for key, value in obj.items()}
    if isinstance(obj, list):
        return [_decode_json_value(v) for v in obj]
    return obj



def _sha256(*blobs: bytes) -> str:
    h = hashlib.sha256()
    for b in blobs:
        h.update(b)
    return h.hexdigest()


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True).encode()


def _flat(obj, prefix=""):
    """Nested dicts and lists as {dotted.key[i]: value} (for naming what differs between two scenes)."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    if isinstance(obj, list):
        out = {}
        for i, v in enumerate(obj):
            out.update(_flat(v, f"{prefix[:-1]}[{i}]."))
        return out
    return {prefix[:-1]: obj}


def _differences(stored: dict, wanted: dict) -> list[str]:
    """Human-readable differences of two attribute dicts (the scene JSON compared field by field)."""
    out = []
    for name in sorted(set(stored) | set(wanted)):
        a, b = stored.get(name), wanted.get(name)
        if name == "scene" and isinstance(a, str) and isinstance(b, str):
            try:
                fa, fb = _flat(json.loads(a)), _flat(json.loads(b))
            except ValueError:
                fa, fb = {"scene": a}, {"scene": b}
            out += [f"scene {k}: {fa.get(k)!r} in the file, {fb.get(k)!r} now" for k in sorted(set(fa) | set(fb))
                    if fa.get(k) != fb.get(k)]
        elif _canonical(_encode_json_value(a)) != _canonical(_encode_json_value(b)):
            out.append(f"{name}: {a!r} in the file, {b!r} now")
    return out


def _check_attr_value(name: str, value):
    """Global attribute values: str or numbers (netCDF3 has no 64-bit integers); returns the stored value."""
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        value = int(value)
        if not _INT32_MIN <= value <= _INT32_MAX:
            raise ParameterError(f"attrs[{name!r}]", value, "integers within 32 bits (netCDF3 has no 64-bit "
                                 "integers); store larger integers as a string")
        return np.int32(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype.kind in "iuf":
        # 1-d numeric arrays (CF flag_values); integers as int32 (netCDF3 has no 64-bit integers)
        if value.dtype.kind in "iu":
            if value.size and (value.min() < _INT32_MIN or value.max() > _INT32_MAX):
                raise ParameterError(f"attrs[{name!r}]", value, "integers within 32 bits")
            return value.astype(np.int32)
        return value.astype(np.float64)
    raise ParameterError(f"attrs[{name!r}]", value, "a str, a number or a 1-d numeric array; store nested "
                         "parameters as a JSON string (json.dumps)")


def _as_float_array(name: str, value, shape) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, type(value).__name__, f"a float array of shape {shape}") from exc
    if arr.shape != tuple(shape):
        raise ParameterError(name, f"array of shape {arr.shape}", f"shape {tuple(shape)}")
    return arr



# ----------------------------------------------------------------------------------------------------------------
# the writer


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
        n_real, lm, q_obs, seg_table, stored_attrs, r0_um = cls._validate_create(
            n_realizations, mode_lm, q_obs, segments, attrs, r0_um)
        extra_records = tuple(tuple(x) for x in extra_records)
        for x in extra_records:
            if len(x) != 4 or not all(isinstance(v, str) for v in x) or not x[0].isidentifier() \
                    or x[0] in RECORD_NAMES:
                raise ParameterError("extra_records", x, "(name, units, long_name, comment) strings with a new "
                                     "identifier as name")
        cls._check_paths_for_create(path, overwrite=True)          # directory and type checks
        lock = _take_lock(path)
        try:
            part = cls._check_paths_for_create(path, overwrite)
            spath = state_path(path)
            if overwrite:
                for p in (part, spath):
                    if p.exists():
                        p.unlink()
            elif spath.exists():
                raise WriterError(f"resume state {str(spath)!r} of an interrupted run exists; resume it or pass "
                                  "overwrite=True to start afresh")
            nc = None
            try:
                nc = netCDF4.Dataset(part, "w", format=PARTIAL_FORMAT, clobber=False)
                cls._define(nc, n_real=n_real, lm=lm, q_obs=q_obs, write_modes=bool(write_modes),
                            seg_table=seg_table, attrs=stored_attrs, r0_um=r0_um, extra_records=extra_records)
                nc.sync()
                if fsync:
                    fd = os.open(part, os.O_RDONLY)
                    try:
                        os.fsync(fd)
                    finally:
                        os.close(fd)
                begin = part.stat().st_size
                with open(part, "rb") as fh:
                    head = fh.read(begin)
                state = {
                    "writer_format": WRITER_FORMAT_VERSION,
                    "attrs": _encode_json_value(dict(attrs)),
                    "layout": {"n_realizations": n_real, "q_obs": q_obs, "n_modes": int(lm.shape[0]),
                               "mode_lm": lm.tolist(), "n_segments": int(seg_table.shape[0]),
                               "write_modes": bool(write_modes), "extra_records": [x[0] for x in extra_records]},
                    "record_begin": begin,
                    "record_size": record_bytes(n_real, q_obs, int(lm.shape[0]), bool(write_modes),
                                                len(extra_records)),
                    "header_sha256": _sha256(head[:4], head[8:]),
                    "chunks": [],
                    "resume": None,
                }
                _write_state(spath, state, fsync)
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
        except BaseException:
            lock.release()
            raise
        return cls(path=path, nc=nc, lock=lock, state=state, fsync=fsync)

    @staticmethod
    def _validate_create(n_realizations, mode_lm, q_obs, segments, attrs, r0_um):
        if not isinstance(n_realizations, numbers.Integral) or isinstance(n_realizations, bool) \
                or n_realizations < 1:
            raise ParameterError("n_realizations", n_realizations, "an integer >= 1")
        lm = np.asarray(mode_lm)
        if lm.ndim != 2 or lm.shape[1] != 2 or lm.shape[0] < 1 or not np.issubdtype(lm.dtype, np.integer):
            raise ParameterError("mode_lm", f"array of shape {lm.shape} and dtype {lm.dtype}",
                                 "an integer array of shape (n_modes >= 1, 2) holding (l, m)")
        if np.any(lm[:, 0] < 0) or np.any(np.abs(lm[:, 1]) > lm[:, 0]):
            bad = lm[(lm[:, 0] < 0) | (np.abs(lm[:, 1]) > lm[:, 0])][0]
            raise ParameterError("mode_lm", tuple(int(v) for v in bad), "l >= 0 and -l <= m <= l")
        if len({(int(a), int(b)) for a, b in lm}) != len(lm):
            raise ParameterError("mode_lm", "repeated (l, m)", "each (l, m) once")
        if not isinstance(q_obs, numbers.Integral) or isinstance(q_obs, bool) or q_obs < 0:
            raise ParameterError("q_obs", q_obs, "an integer >= 0")
        if not isinstance(segments, (list, tuple)) or len(segments) < 1:
            raise ParameterError("segments", segments, "a non-empty list of dicts with keys " + ", ".join(SEGMENT_KEYS))
        seg_table = np.empty((len(segments), len(SEGMENT_KEYS)))
        for i, seg in enumerate(segments):
            if not isinstance(seg, dict):
                raise ParameterError(f"segments[{i}]", seg, "a dict with keys " + ", ".join(SEGMENT_KEYS))
            missing = [k for k in SEGMENT_KEYS if k not in seg]
            unknown = [k for k in seg if k not in SEGMENT_KEYS]
            if missing:
                raise ParameterError(f"segments[{i}].{missing[0]}", None, "a finite number (field is missing)")
            if unknown:
                raise ParameterError(f"segments[{i}].{unknown[0]}", seg[unknown[0]],
                                     "only the keys " + ", ".join(SEGMENT_KEYS))
            for j, key in enumerate(SEGMENT_KEYS):
                value = seg[key]
                missing_ok = key in OPTIONAL_SEGMENT_KEYS and isinstance(value, float) and math.isnan(value)
                if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
                        not (math.isfinite(value) or missing_ok):
                    raise ParameterError(f"segments[{i}].{key}", value, "a finite number"
                                         + (" (or NaN: no strain)" if key in OPTIONAL_SEGMENT_KEYS else ""))
                seg_table[i, j] = float(value)
            if not seg_table[i, 1] > seg_table[i, 0]:
                raise ParameterError(f"segments[{i}].end_s", seg_table[i, 1], f"> start_s = {seg_table[i, 0]!r}")
        if not isinstance(attrs, dict):
            raise ParameterError("attrs", attrs, "a dict of str or number values")
        stored_attrs = {}
        for name, value in attrs.items():
            if not isinstance(name, str) or not name or name.startswith("_"):
                raise ParameterError("attrs", name, "attribute names are non-empty str not starting with '_'")
            if name in RESERVED_ATTRS:
                raise ParameterError(f"attrs[{name!r}]", value, "any name except " + ", ".join(RESERVED_ATTRS)
                                     + " (set by the writer)")
            stored_attrs[name] = _check_attr_value(name, value)
        if isinstance(r0_um, bool) or not isinstance(r0_um, numbers.Real) or not (math.isfinite(r0_um) and r0_um > 0):
            raise ParameterError("r0_um", r0_um, "a finite number > 0")
        return int(n_realizations), lm.astype(np.int32), int(q_obs), seg_table, stored_attrs, float(r0_um)


    @staticmethod
    def _check_paths_for_create(path: Path, overwrite: bool) -> Path:
        part = partial_path(path)
        parent = path.parent if str(path.parent) else Path(".")
        if path.name in ("", ".", ".."):
            raise WriterError(f"output path {str(path)!r} does not name a file")
        if not parent.exists():
            raise WriterError(f"cannot write the output file {str(path)!r}: directory {str(parent)!r} does not exist")
        if not parent.is_dir():
            raise WriterError(f"cannot write the output file {str(path)!r}: {str(parent)!r} is not a directory")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise WriterError(f"cannot write the output file {str(path)!r}: directory {str(parent)!r} is not writable")
        for p in (path, part):
            if p.is_dir():
                raise WriterError(f"cannot write the output file {str(path)!r}: {str(p)!r} is a directory")
        if path.exists() and not overwrite:
            what = "a complete run" if _is_complete_output(path) else "a file"
            raise WriterError(f"output file {str(path)!r} exists already ({what}); choose another path or pass "
                              "overwrite=True")
        if part.exists() and not overwrite:
            raise WriterError(f"partial file {str(part)!r} of an interrupted run exists; resume it or pass "
                              "overwrite=True to start afresh")
        return part


    @staticmethod
    def _define(nc, *, n_real, lm, q_obs, write_modes, seg_table, attrs, r0_um, extra_records=()):
        n_modes = lm.shape[0]
        n_seg = seg_table.shape[0]
        nc.set_fill_on()
        # global attributes: written once, never changed while the file is partial (the header must not grow)
        nc.setncattr("Conventions", "CF-1.10")
        if "title" not in attrs:
            nc.setncattr("title", "harmonicvesicle run: observables of the equatorial contour")
        nc.setncattr("complete", np.int32(0))
        nc.setncattr("status", "incomplete: run in progress or interrupted (resume it to finish the file)")
        nc.setncattr("r0_um", r0_um)
        nc.setncattr("harmonicvesicle_writer_format", np.int32(WRITER_FORMAT_VERSION))
        for name, value in attrs.items():
            nc.setncattr(name, value)

        nc.createDimension("time", None)
        nc.createDimension("realization", n_real)
        nc.createDimension("q", q_obs + 1)
        if write_modes:
            nc.createDimension("mode", n_modes)
        nc.createDimension("segment", n_seg)

        def var(name, dtype, dims, units, long_name, fill=None, **more):
            v = nc.createVariable(name, dtype, dims, fill_value=fill)
            v.setncattr("units", units)
            v.setncattr("long_name", long_name)
            for key, value in more.items():
                v.setncattr(key, value)
            return v

        nan = np.float64(np.nan)
        var("time", "f8", ("time",), "s", "time since the start of the run", standard_name="time", axis="T")
        var("realization", "i4", ("realization",), "1", "index of the realisation in the ensemble")[:] = \
            np.arange(n_real, dtype=np.int32)
        var("q", "i4", ("q",), "1", "azimuthal wavenumber of the equatorial contour")[:] = \
            np.arange(q_obs + 1, dtype=np.int32)
        var("segment", "i4", ("segment",), "1", "index of the flow segment")[:] = np.arange(n_seg, dtype=np.int32)
        seg_meta = {"start_s": ("s", "start time of the flow segment"),
                    "end_s": ("s", "end time of the flow segment"),
                    "strain_rate_per_s": ("s-1", "strain rate of the planar linear flow"),
                    "vorticity_per_s": ("s-1", "vorticity of the planar linear flow"),
                    "S": ("1", "dimensionless strain rate S of the flow segment"),
                    "Lambda": ("1", "dimensionless Lambda (vorticity over strain, viscosity contrast and "
                                    "excess area combined) of the flow segment")}
        for j, key in enumerate(SEGMENT_KEYS):
            units, long_name = seg_meta[key]
            v = var(f"segment_{key}", "f8", ("segment",), units, long_name, fill=nan)
            if key in OPTIONAL_SEGMENT_KEYS:
                v.setncattr("comment", "missing (NaN) for a segment without strain")
            v[:] = seg_table[:, j]
        if write_modes:
            var("mode", "i4", ("mode",), "1", "index of the spherical-harmonic mode")[:] = \
                np.arange(n_modes, dtype=np.int32)
            var("mode_l", "i4", ("mode",), "1", "spherical-harmonic degree l of the mode")[:] = lm[:, 0]
            var("mode_m", "i4", ("mode",), "1", "spherical-harmonic order m of the real mode")[:] = lm[:, 1]

        # record variables (netCDF3: the unlimited dimension comes first; the final file is (realization, time, ...))
        var("theta", "f8", ("time", "realization"), "rad",
            "inclination of the equatorial contour's inertia ellipse from the flow direction", fill=nan,
            valid_range=np.array([-np.pi / 2, np.pi / 2]))
        a_comment = ("modulus of the q-th Fourier coefficient of the contour radius measured from the centroid "
                     "of its area")
        var("A", "f8", ("time", "realization", "q"), "um",
            "Fourier amplitude A_q of the equatorial contour", fill=nan, comment=a_comment)
        var("tension", "f8", ("time", "realization"), "1",
            "dimensionless membrane tension sigma r0^2 / kappa", fill=nan)
        var("flow_segment", "i4", ("time",), "1", "index of the flow segment in force at the record",
            comment="index into the segment dimension")
        if write_modes:
            var("modes", "f8", ("time", "realization", "mode"), "1", "real spherical-harmonic shape amplitude u_lm",
                fill=nan, coordinates="mode_l mode_m", comment=f"in units of r0 = {r0_um!r} um")
        for name, units, long_name, comment in extra_records:
            var(name, "f8", ("time", "realization"), units, long_name, fill=nan, comment=comment)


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
            if path.exists() and _is_complete_output(path):
                raise AlreadyCompleteError(f"output file {str(path)!r} is complete already; nothing to resume")
            if path.exists():
                raise NothingToResumeError(f"no partial file {str(part)!r} to resume; {str(path)!r} exists but "
                                           "is not a complete run of this writer")
            raise NothingToResumeError(f"no partial file {str(part)!r} to resume (and no output {str(path)!r})")
        lock = _take_lock(path)
        try:
            state = _read_state(spath, part)
            if attrs is not None:
                diff = _differences(_decode_json_value(state["attrs"]), dict(attrs))
                if diff:
                    raise SceneMismatchError(f"{str(part)!r} was written by another scene than the one resumed ("
                                             + "; ".join(diff[:6]) + ("; ..." if len(diff) > 6 else "")
                                             + "); resume with the original scene, or start afresh with overwrite")
            if state["resume"] is None:
                raise NothingToResumeError(f"partial file {str(part)!r} holds no completely stored chunk; start "
                                           "the run afresh (overwrite=True)")
            n_keep = _verify_records(part, state)
            size_keep = state["record_begin"] + n_keep * state["record_size"]
            if part.stat().st_size > size_keep or _numrecs(part) != n_keep:
                with open(part, "r+b") as fh:
                    fh.seek(4)
                    fh.write(struct.pack(">i", n_keep))  # numrecs of the classic/64-bit-offset formats
                    fh.truncate(size_keep)
                    fh.flush()
                    os.fsync(fh.fileno())
            tmp = _temporary_path(path)
            if tmp.exists():
                tmp.unlink()  # a final file left half-written by a crash during finish
            try:
                nc = netCDF4.Dataset(part, "a")
            except Exception as exc:
                raise CorruptPartialFileError(f"cannot reopen the partial file {str(part)!r}: {exc}") from exc
        except BaseException:
            lock.release()
            raise
        r = state["resume"]
        resume_state = ResumeState(step=int(r["step"]), time_s=float(r["time_s"]),
                                   u=np.array(r["u"], dtype=np.float64), rng_states=_decode_json_value(r["rng"]),
                                   status=np.array(r["status"], dtype=np.float64), n_records=n_keep)
        return cls(path=path, nc=nc, lock=lock, state=state, fsync=fsync), resume_state

    # ------------------------------------------------------------------------------------------------ append
    @property
    def n_records(self) -> int:
        """Time records stored so far."""
        return self._n_records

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
        n_real = self.n_realizations
        time_s = np.asarray(time_s, dtype=np.float64)
        if time_s.ndim != 1:
            raise ParameterError("time_s", f"array of shape {time_s.shape}", "a 1-D array of record times")
        k = time_s.shape[0]
        if not np.all(np.isfinite(time_s)):
            raise ParameterError("time_s", time_s, "finite times")
        if k and (np.any(np.diff(time_s) <= 0) or not time_s[0] > self._last_time_s):
            raise ParameterError("time_s", time_s, f"strictly increasing and after the last stored time "
                                 f"{self._last_time_s!r} s")
        theta = _as_float_array("theta", theta, (n_real, k))
        A = _as_float_array("A", A, (n_real, k, self.q_obs + 1))
        tension = _as_float_array("tension", tension, (n_real, k))
        extras = dict(extras or {})
        if set(extras) != set(self.extra_records):
            raise ParameterError("extras", sorted(extras), f"values for exactly {sorted(self.extra_records)}")
        extras = {n: _as_float_array(f"extras[{n!r}]", v, (n_real, k)) for n, v in extras.items()}
        segment = np.asarray(segment)
        if segment.shape != (k,) or (k and not np.issubdtype(segment.dtype, np.integer)):
            raise ParameterError("segment", f"array of shape {segment.shape} and dtype {segment.dtype}",
                                 f"an integer array of shape ({k},)")
        if k and (segment.min() < 0 or segment.max() >= self.n_segments):
            raise ParameterError("segment", segment, f"indices 0..{self.n_segments - 1}")
        if self.write_modes:
            if modes is None:
                raise ParameterError("modes", None, "an array (the writer was created with write_modes=True)")
            modes = _as_float_array("modes", modes, (n_real, k, self.n_modes))
        if isinstance(step, bool) or not isinstance(step, numbers.Integral) or step < self._last_step:
            raise ParameterError("step", step, f"an integer >= the last stored step {self._last_step}")
        if step > 2 ** 53:
            raise ParameterError("step", step, "<= 2**53")
        u = _as_float_array("u", u, (n_real, self.n_modes))
        status = _as_float_array("status", status, (n_real, N_STATUS_FIELDS))
        if state_time_s is None:
            if k == 0:
                raise ParameterError("state_time_s", None, "a time (required when no records are appended)")
            state_time_s = float(time_s[-1])
        state_time_s = float(state_time_s)
        if not math.isfinite(state_time_s):
            raise ParameterError("state_time_s", state_time_s, "a finite time")
        if not isinstance(rng_states, (list, tuple)) or len(rng_states) != n_real:
            raise ParameterError("rng_states", type(rng_states).__name__,
                                 f"a list of {n_real} bit_generator.state dicts")
        rng = []
        for i, st in enumerate(rng_states):
            if not isinstance(st, dict):
                raise ParameterError(f"rng_states[{i}]", type(st).__name__, "a bit_generator.state dict")
            try:
                rng.append(_encode_json_value(st))
            except TypeError as exc:
                raise ParameterError(f"rng_states[{i}]", st, f"a JSON-storable state dict ({exc})") from exc
        nc = self._nc
        n0 = self._n_records
        try:
            chunk = None
            if k:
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
                chunk = {"start": n0, "end": n0 + k, "t_first": float(time_s[0]), "t_last": float(time_s[-1]),
                         "sha256": _chunk_digest(self.partial_path, self._state, n0, n0 + k)}
            self._store_resume_state(chunk, {"step": int(step), "time_s": state_time_s, "u": u.tolist(),
                                             "status": status.tolist(), "rng": rng})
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
        _write_state(self.state_path, state, self._fsync)
        self._state = state

    def _sync(self):
        self._nc.sync()
        if self._fsync:
            fd = os.open(self.partial_path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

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
        summary = self._validate_summary(summary)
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

    def _validate_summary(self, summary):
        if not isinstance(summary, dict):
            raise ParameterError("summary", type(summary).__name__, "a dict name -> (dims, values, attrs)")
        sizes = {"realization": self.n_realizations, "segment": self.n_segments, "q": self.q_obs + 1}
        extra = {}            # summary-only dimensions (snapshot, phi, ...): sized by the first variable using them
        out = {}
        for name, item in summary.items():
            field = f"summary[{name!r}]"
            if not isinstance(name, str) or not name or name.startswith("_") or name in self._nc.variables \
                    or name in self._nc.dimensions:
                raise ParameterError(field, name, "a new variable name (not an existing variable or dimension, "
                                     "not starting with '_')")
            if not (isinstance(item, tuple) and len(item) == 3):
                raise ParameterError(field, type(item).__name__, "a tuple (dims, values, attrs)")
            dims, values, attrs = item
            dims = (dims,) if isinstance(dims, str) else tuple(dims)
            if any(d not in SUMMARY_DIMS for d in dims) or len(set(dims)) != len(dims):
                raise ParameterError(f"{field} dims", dims, "distinct names among " + ", ".join(SUMMARY_DIMS))
            values = np.asarray(values)
            for d, n in zip(dims, values.shape):
                if d not in sizes:
                    extra.setdefault(d, n)
            shape = tuple(sizes.get(d, extra.get(d)) for d in dims)
            if values.shape != shape:
                raise ParameterError(f"{field} values", f"array of shape {values.shape}",
                                     f"shape {shape} for dims {dims}")
            if values.dtype.kind == "O":
                if not all(isinstance(v, str) for v in values.ravel()):
                    raise ParameterError(f"{field} values", values.dtype, "numbers, booleans or strings")
                values = values.astype(str)
            if values.dtype.kind not in "biufU":
                raise ParameterError(f"{field} values", values.dtype, "numbers, booleans or strings")
            if not isinstance(attrs, dict) or not isinstance(attrs.get("units"), str) \
                    or not isinstance(attrs.get("long_name"), str):
                raise ParameterError(f"{field} attrs", attrs, "a dict with str 'units' and 'long_name'")
            checked = {}
            for key, value in attrs.items():
                if key == "_FillValue":
                    raise ParameterError(f"{field} attrs", key, "attributes other than _FillValue")
                checked[key] = _check_attr_value(f"{name}.{key}", value)
            out[name] = (dims, values, checked)
        return out

    def _write_final(self, tmp: Path, summary: dict, drop: tuple = ()) -> None:
        src = self._nc
        src.set_auto_mask(False)
        n_rec = self._n_records
        dst = netCDF4.Dataset(tmp, "w", format="NETCDF4", clobber=False)
        try:
            dst.set_fill_off()
            for name in src.ncattrs():
                dst.setncattr(name, src.getncattr(name))
            dst.setncattr("complete", np.int32(1))
            dst.setncattr("status", f"complete: {n_rec} records of {self.n_realizations} realisations")
            kept = [v for n, v in src.variables.items() if n not in drop]
            used = {d for v in kept for d in v.dimensions}
            if "mode" in used and not any("mode" in v.dimensions and v.dimensions[:1] == ("time",) for v in kept):
                used.discard("mode")       # only the mode labels are left: drop them with the modes
                kept = [v for v in kept if "mode" not in v.dimensions]
            kept_names = {v.name for v in kept}
            for dim in ("realization", "time", "q", "mode", "segment"):
                if dim in src.dimensions and dim in used:
                    dst.createDimension(dim, n_rec if dim == "time" else len(src.dimensions[dim]))
            for name, (dims, values, _) in summary.items():
                for d, n in zip(dims, values.shape):
                    if d not in dst.dimensions:
                        dst.createDimension(d, n)
            compress = dict(zlib=True, complevel=COMPLEVEL, shuffle=True)
            for name, var in src.variables.items():
                if name not in kept_names:
                    continue
                dims = var.dimensions
                record = dims[:1] == ("time",)
                out_dims = ("realization", "time") + dims[2:] if record and len(dims) >= 2 else dims
                attrs = {a: var.getncattr(a) for a in var.ncattrs()}
                fill = attrs.pop("_FillValue", None)
                big = record and len(dims) >= 2
                ov = dst.createVariable(name, var.dtype, out_dims, fill_value=fill, **(compress if big else {}))
                for key, value in attrs.items():
                    ov.setncattr(key, value)
                if not record:
                    ov[...] = var[...]
                    continue
                per_record = int(np.prod([len(src.dimensions[d]) for d in dims[1:]], dtype=np.int64)) or 1
                block = max(1, _COPY_BLOCK_ELEMENTS // per_record)
                for t0 in range(0, n_rec, block):
                    t1 = min(n_rec, t0 + block)
                    data = np.asarray(var[t0:t1])
                    if len(dims) == 1:
                        ov[t0:t1] = data
                    else:
                        ov[:, t0:t1, ...] = np.swapaxes(data, 0, 1)
            for name, (dims, values, attrs) in summary.items():
                if values.dtype.kind == "U":
                    ov = dst.createVariable(name, str, dims)
                    ov[...] = values.astype(object)
                else:
                    if values.dtype.kind == "b":
                        values = values.astype(np.int8)
                        attrs = {**attrs}
                        attrs.setdefault("flag_values", np.array([0, 1], dtype=np.int8))
                        attrs.setdefault("flag_meanings", "false true")
                    elif values.dtype.kind in "iu":
                        values = values.astype(np.int32 if values.size == 0 or (
                            values.min() >= _INT32_MIN and values.max() <= _INT32_MAX) else np.int64)
                    ov = dst.createVariable(name, values.dtype, dims)
                    ov[...] = values
                for key, value in attrs.items():
                    ov.setncattr(key, value)
            dst.sync()
        finally:
            dst.close()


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


# ----------------------------------------------------------------------------------------------------------------
# the resume state and its checks


def _take_lock(path: Path) -> PathLock:
    try:
        return PathLock(path).acquire()
    except PathBusyError as exc:
        raise OutputBusyError(str(exc)) from None
    except OSError as exc:
        raise WriterError(f"cannot lock the output path {str(path)!r}: {exc}") from None


def _write_state(spath: Path, state: dict, fsync: bool) -> None:
    body = _canonical(state)
    atomic_write_bytes(spath, _canonical({"sha256": _sha256(body), "state": state}), fsync=fsync)


def _read_state(spath: Path, part: Path) -> dict:
    if not part.exists():
        raise CorruptPartialFileError(f"the resume state {str(spath)!r} has no record file {str(part)!r}; "
                                      "start the run afresh (overwrite)")
    if not spath.exists():
        raise CorruptPartialFileError(f"partial file {str(part)!r} has no resume state {str(spath)!r} (not a "
                                      "partial file of this writer version, or its state was removed); start the "
                                      "run afresh (overwrite)")
    try:
        doc = json.loads(spath.read_bytes())
        state = doc["state"]
        ok = doc["sha256"] == _sha256(_canonical(state))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CorruptPartialFileError(f"cannot read the resume state {str(spath)!r}: {exc}") from None
    if not ok:
        raise CorruptPartialFileError(f"the resume state {str(spath)!r} does not match its checksum (damaged); "
                                      "start the run afresh (overwrite)")
    if state.get("writer_format") != WRITER_FORMAT_VERSION:
        raise CorruptPartialFileError(f"{str(spath)!r} was written by writer format {state.get('writer_format')}, "
                                      f"this version reads {WRITER_FORMAT_VERSION}")
    return state


def _numrecs(part: Path) -> int:
    with open(part, "rb") as fh:
        head = fh.read(8)
    return struct.unpack(">i", head[4:8])[0] if len(head) == 8 else -1


def _chunk_digest(part: Path, state: dict, start: int, end: int) -> str:
    size = state["record_size"]
    with open(part, "rb") as fh:
        fh.seek(state["record_begin"] + start * size)
        data = fh.read((end - start) * size)
    if len(data) != (end - start) * size:
        raise WriterError(f"{str(part)!r} is shorter than its records {start}..{end - 1}")
    return _sha256(data)


def _verify_records(part: Path, state: dict) -> int:
    """Check the header and every stored chunk against their digests; returns the records to keep."""
    begin = state["record_begin"]
    try:
        with open(part, "rb") as fh:
            head = fh.read(begin)
    except OSError as exc:
        raise CorruptPartialFileError(f"cannot read the partial file {str(part)!r}: {exc}") from None
    if len(head) != begin or _sha256(head[:4], head[8:]) != state["header_sha256"]:
        raise CorruptPartialFileError(f"the header of {str(part)!r} does not match its checksum (damaged); start "
                                      "the run afresh (overwrite)")
    for i, c in enumerate(state["chunks"]):
        try:
            digest = _chunk_digest(part, state, c["start"], c["end"])
        except WriterError:
            digest = None
        if digest != c["sha256"]:
            raise CorruptPartialFileError(
                f"chunk {i} of {str(part)!r} (records {c['start']}..{c['end'] - 1}, t = {c['t_first']:g} .. "
                f"{c['t_last']:g} s) {'is missing' if digest is None else 'does not match its checksum'} (damaged "
                "on disk); its data cannot be trusted: start the run afresh (overwrite)")
    return state["chunks"][-1]["end"] if state["chunks"] else 0


def _is_complete_output(path: Path) -> bool:
    """Whether ``path`` is a finished output of this writer (``complete`` = 1)."""
    try:
        with netCDF4.Dataset(path, "r") as nc:
            return int(nc.getncattr("complete")) == 1 and "harmonicvesicle_writer_format" in nc.ncattrs()
    except Exception:
        return False

