"""The run writer's paths: the partial, state and temporary files beside an output ``PATH``, its lock, and
the checks that a new run may write there.

Stage: io. Imports :mod:`harmonicvesicle.io.files` (the lock) and :mod:`harmonicvesicle.io.errors`.
"""

from __future__ import annotations

import os
from pathlib import Path

import netCDF4

from harmonicvesicle.io.errors import OutputBusyError, WriterError
from harmonicvesicle.io.files import PathBusyError, PathLock

__all__ = ["PARTIAL_SUFFIX", "STATE_SUFFIX", "TEMPORARY_SUFFIX", "partial_path", "state_path", "temporary_path",
           "take_lock", "is_complete_output", "check_paths_for_create"]

PARTIAL_SUFFIX = ".part"
STATE_SUFFIX = ".part.state"
TEMPORARY_SUFFIX = ".tmp"


def partial_path(path) -> Path:
    """The partial record file of the run whose final output is ``path``."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


def state_path(path) -> Path:
    """The resume state of the run whose final output is ``path``."""
    path = Path(path)
    return path.with_name(path.name + STATE_SUFFIX)


def temporary_path(path) -> Path:
    """The name under which the final file of ``path`` is written before it is renamed to ``path``."""
    path = Path(path)
    return path.with_name(path.name + TEMPORARY_SUFFIX)


def take_lock(path: Path) -> PathLock:
    """The lock of the output ``path`` (:class:`OutputBusyError` while another process holds it)."""
    try:
        return PathLock(path).acquire()
    except PathBusyError as exc:
        raise OutputBusyError(str(exc)) from None
    except OSError as exc:
        raise WriterError(f"cannot lock the output path {str(path)!r}: {exc}") from None


def is_complete_output(path: Path) -> bool:
    """Whether ``path`` is a finished output of this writer (``complete`` = 1)."""
    try:
        with netCDF4.Dataset(path, "r") as nc:
            return int(nc.getncattr("complete")) == 1 and "harmonicvesicle_writer_format" in nc.ncattrs()
    except Exception:
        return False


def check_paths_for_create(path: Path, overwrite: bool) -> Path:
    """Check that a new run may write ``path`` (and its partial file); returns the partial file's path."""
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
        what = "a complete run" if is_complete_output(path) else "a file"
        raise WriterError(f"output file {str(path)!r} exists already ({what}); choose another path or pass "
                          "overwrite=True")
    if part.exists() and not overwrite:
        raise WriterError(f"partial file {str(part)!r} of an interrupted run exists; resume it or pass "
                          "overwrite=True to start afresh")
    return part
