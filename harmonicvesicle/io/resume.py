"""The resume state of a partial run file and its verification.

The state (``PATH.part.state``, JSON) holds a digest of the scene and of the file's layout, the sha256 of
the header bytes and of every chunk's record bytes, and the state at the last chunk (step, time, ``u``,
status, every realisation's ``bit_generator.state``; JSON keeps the 128-bit PCG64 words and every float
exactly). It is written beside the old one and renamed over it, so a kill leaves the previous state
valid. This module encodes and decodes it, checks the record file against it, names the scene fields that
differ, and cuts the record file back to the state's record count.

Stage: io. Imports :mod:`harmonicvesicle.io.files` (atomic writes), :mod:`harmonicvesicle.io.errors` and
:mod:`harmonicvesicle.io.schema` (the format version) and :mod:`harmonicvesicle.io.paths` (the partial files' names).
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

import numpy as np

from harmonicvesicle.io.errors import CorruptPartialFileError, SceneMismatchError, WriterError
from harmonicvesicle.io.files import atomic_write_bytes
from harmonicvesicle.io.paths import partial_path, state_path
from harmonicvesicle.io.schema import WRITER_FORMAT_VERSION

__all__ = ["ResumeState", "encode_json_value", "decode_json_value", "sha256", "canonical", "differences",
           "field_differences", "briefly", "short_value", "can_resume",
           "check_scene", "write_state", "read_state", "numrecs", "chunk_digest", "verify_records", "cut_records",
           "resume_state_of"]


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


# ----------------------------------------------------------------------------------------------------------------
# JSON, exactly


def encode_json_value(obj):
    """bit_generator.state (nested dicts, Python/NumPy ints, arrays) -> JSON-able, exactly."""
    if isinstance(obj, dict):
        out = {}
        for key, value in obj.items():
            if not isinstance(key, str):
                raise TypeError(f"state dict keys must be str, got {key!r}")
            out[key] = encode_json_value(value)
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
        return [encode_json_value(v) for v in obj]
    raise TypeError(f"cannot store a value of type {type(obj).__name__} in a state dict")


def decode_json_value(obj):
    """The inverse of :func:`encode_json_value` (arrays come back as arrays of their dtype and shape)."""
    if isinstance(obj, dict):
        if "__ndarray__" in obj:
            return np.array(obj["__ndarray__"], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"])
        return {key: decode_json_value(value) for key, value in obj.items()}
    if isinstance(obj, list):
        return [decode_json_value(v) for v in obj]
    return obj


def sha256(*blobs: bytes) -> str:
    """Hex sha256 of the concatenated ``blobs``."""
    h = hashlib.sha256()
    for b in blobs:
        h.update(b)
    return h.hexdigest()


def canonical(obj) -> bytes:
    """``obj`` as canonical JSON bytes (sorted keys, no spaces): equal objects give equal bytes."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True).encode()


# ----------------------------------------------------------------------------------------------------------------
# what differs between two scenes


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


def short_value(value, width: int = 40) -> str:
    """``repr(value)``, cut to about ``width`` characters (a long text or JSON value ends in '...')."""
    text = repr(value)
    return text if len(text) <= width else text[:width - 3] + "..."


def _json_fields(name: str, value, bare: bool) -> dict:
    """An entry as {dotted name: value}: a table, a list, or a JSON text of one, is flattened under ``name.``
    (without the prefix where ``bare``: the run's scene fields are ``run.seed``), any other value stays whole."""
    parsed = value if isinstance(value, (dict, list)) else None
    if isinstance(value, str) and value[:1] in "{[":
        try:
            parsed = json.loads(value)
        except ValueError:
            parsed = None
    if isinstance(parsed, (dict, list)) and parsed:
        flat = _flat(parsed)
        return flat if bare else {f"{name}.{k}" if not k.startswith("[") else f"{name}{k}": v for k, v in flat.items()}
    return {name: value}


def field_differences(stored: dict, wanted: dict, *, stored_as: str = "in the file", wanted_as: str = "now",
                      first: tuple = ("scene",), bare: tuple = ("scene",)) -> list[str]:
    """The fields that differ between two dicts of values, one ``"dotted.name: old in the file, new now"`` each
    (values cut short, :func:`short_value`). A table, or a JSON text of one, is compared field by field under
    its name (the fields of the entries in ``bare`` without the prefix: the run's ``scene``); the fields of
    the entries named in ``first`` come first (the scene: what the user wrote), the others (derived from it)
    after, each group sorted by name (the flow's rates, derived from the vesicle's and the medium's fields,
    after the other fields of their entry)."""
    out_first, out_rest = [], []
    for name in sorted(set(stored) | set(wanted)):
        a, b = stored.get(name), wanted.get(name)
        if canonical(encode_json_value(a)) == canonical(encode_json_value(b)):
            continue
        fa, fb = _json_fields(name, a, name in bare), _json_fields(name, b, name in bare)
        lines = [f"{k}: {short_value(fa.get(k))} {stored_as}, {short_value(fb.get(k))} {wanted_as}"
                 for k in sorted(set(fa) | set(fb), key=lambda k: (k.startswith("flow["), k))   # rates: derived
                 if canonical(encode_json_value(fa.get(k))) != canonical(encode_json_value(fb.get(k)))]
        (out_first if name in first else out_rest).extend(lines or [f"{name}: differs"])
    return out_first + out_rest


def briefly(items: list[str], limit: int = 4) -> str:
    """The first ``limit`` items joined by '; ', then 'and N more' for the rest."""
    more = len(items) - limit
    return "; ".join(items[:limit]) + (f"; and {more} more" if more > 0 else "")


def differences(stored: dict, wanted: dict) -> list[str]:
    """Human-readable differences of two attribute dicts (the scene JSON compared field by field, first)."""
    return field_differences(stored, wanted)


def check_scene(part: Path, state: dict, attrs: dict) -> None:
    """Refuse (:class:`SceneMismatchError`) to resume ``part`` with attributes other than the stored ones,
    naming the first few fields that differ (dotted names, the scene's first)."""
    diff = differences(decode_json_value(state["attrs"]), dict(attrs))
    if diff:
        raise SceneMismatchError(f"{str(part)!r} was written by another scene than the one resumed ("
                                 + briefly(diff) + "); resume with the original scene, or start afresh with "
                                 "overwrite")


# ----------------------------------------------------------------------------------------------------------------
# the state file


def write_state(spath: Path, state: dict, fsync: bool) -> None:
    """Write the state with its checksum under a temporary name and rename it over ``spath``."""
    body = canonical(state)
    atomic_write_bytes(spath, canonical({"sha256": sha256(body), "state": state}), fsync=fsync)


def read_state(spath: Path, part: Path) -> dict:
    """The state of the partial file ``part``, checked against its checksum and the writer format."""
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
        ok = doc["sha256"] == sha256(canonical(state))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CorruptPartialFileError(f"cannot read the resume state {str(spath)!r}: {exc}") from None
    if not ok:
        raise CorruptPartialFileError(f"the resume state {str(spath)!r} does not match its checksum (damaged); "
                                      "start the run afresh (overwrite)")
    if state.get("writer_format") != WRITER_FORMAT_VERSION:
        raise CorruptPartialFileError(f"{str(spath)!r} was written by writer format {state.get('writer_format')}, "
                                      f"this version reads {WRITER_FORMAT_VERSION}")
    return state


def can_resume(path) -> bool:
    """Whether the output ``path`` has a partial file with a readable state and at least one stored chunk
    (what ``--resume`` needs; the chunks' checksums are not read)."""
    try:
        return read_state(state_path(path), partial_path(path)).get("resume") is not None
    except (WriterError, OSError):
        return False


def resume_state_of(state: dict, n_keep: int) -> ResumeState:
    """The :class:`ResumeState` stored in ``state`` (its last chunk), with ``n_keep`` records kept."""
    r = state["resume"]
    return ResumeState(step=int(r["step"]), time_s=float(r["time_s"]),
                       u=np.array(r["u"], dtype=np.float64), rng_states=decode_json_value(r["rng"]),
                       status=np.array(r["status"], dtype=np.float64), n_records=n_keep)


# ----------------------------------------------------------------------------------------------------------------
# the record file against the state


def numrecs(part: Path) -> int:
    """The record count in the header of the classic netCDF file ``part`` (-1 if it is too short)."""
    with open(part, "rb") as fh:
        head = fh.read(8)
    return struct.unpack(">i", head[4:8])[0] if len(head) == 8 else -1


def chunk_digest(part: Path, state: dict, start: int, end: int) -> str:
    """sha256 of the bytes of records ``start .. end - 1`` of ``part``."""
    size = state["record_size"]
    with open(part, "rb") as fh:
        fh.seek(state["record_begin"] + start * size)
        data = fh.read((end - start) * size)
    if len(data) != (end - start) * size:
        raise WriterError(f"{str(part)!r} is shorter than its records {start}..{end - 1}")
    return sha256(data)


def verify_records(part: Path, state: dict) -> int:
    """Check the header and every stored chunk against their digests; returns the records to keep."""
    begin = state["record_begin"]
    try:
        with open(part, "rb") as fh:
            head = fh.read(begin)
    except OSError as exc:
        raise CorruptPartialFileError(f"cannot read the partial file {str(part)!r}: {exc}") from None
    if len(head) != begin or sha256(head[:4], head[8:]) != state["header_sha256"]:
        raise CorruptPartialFileError(f"the header of {str(part)!r} does not match its checksum (damaged); start "
                                      "the run afresh (overwrite)")
    for i, c in enumerate(state["chunks"]):
        try:
            digest = chunk_digest(part, state, c["start"], c["end"])
        except WriterError:
            digest = None
        if digest != c["sha256"]:
            raise CorruptPartialFileError(
                f"chunk {i} of {str(part)!r} (records {c['start']}..{c['end'] - 1}, t = {c['t_first']:g} .. "
                f"{c['t_last']:g} s) {'is missing' if digest is None else 'does not match its checksum'} (damaged "
                "on disk); its data cannot be trusted: start the run afresh (overwrite)")
    return state["chunks"][-1]["end"] if state["chunks"] else 0


def cut_records(part: Path, state: dict, n_keep: int) -> None:
    """Cut ``part`` back to ``n_keep`` records (records written after the last stored chunk are dropped)."""
    size_keep = state["record_begin"] + n_keep * state["record_size"]
    if part.stat().st_size > size_keep or numrecs(part) != n_keep:
        with open(part, "r+b") as fh:
            fh.seek(4)
            fh.write(struct.pack(">i", n_keep))  # numrecs of the classic/64-bit-offset formats
            fh.truncate(size_keep)
            fh.flush()
            os.fsync(fh.fileno())
