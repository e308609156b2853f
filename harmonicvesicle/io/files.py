"""Files that are never half-written and output paths owned by one process at a time.

Stage: shared by the writer, the sweeps and the studies. Two mechanisms:

* :func:`atomic_write`: a file is written under a temporary name in the same
  directory, flushed to the disk and renamed over its final name (atomic on
  POSIX), so a reader or a crash sees either the old file or the new one;
* :class:`PathLock`: an advisory ``flock`` on ``PATH.lock`` held for as long as
  a run writes ``PATH``. The kernel releases it when the process ends, however
  it ends (SIGKILL included), so a killed run never leaves a stuck lock; a
  second run on the same path is refused while the first holds it.
"""

from __future__ import annotations

import errno
import fcntl
import os
import tempfile
from pathlib import Path
from typing import Callable

__all__ = ["atomic_write", "atomic_write_bytes", "fsync_directory", "PathLock", "PathBusyError", "lock_path"]

LOCK_SUFFIX = ".lock"


class PathBusyError(RuntimeError):
    """Another process holds the lock of an output path."""


def fsync_directory(directory) -> None:
    """Make a rename in ``directory`` durable (ignored where the platform does not allow it)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path, write: Callable[[str], None], *, fsync: bool = True) -> Path:
    """Call ``write(tmp)`` on a temporary path beside ``path``, then rename it to ``path``.

    The temporary file gets the permissions of an ordinary new file. On any failure it is removed
    and ``path`` is left as it was.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        os.unlink(tmp)          # writers such as netCDF4 refuse to clobber; the name stays reserved to us
        write(tmp)
        if fsync:
            _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    if fsync:
        fsync_directory(directory)
    return path


def atomic_write_bytes(path, data: bytes, *, fsync: bool = True) -> Path:
    def write(tmp):
        with open(tmp, "xb") as fh:
            fh.write(data)
    return atomic_write(path, write, fsync=fsync)


def lock_path(path) -> Path:
    path = Path(path)
    return path.with_name(path.name + LOCK_SUFFIX)


class PathLock:
    """Exclusive ownership of an output path for one process (``flock`` on ``PATH.lock``).

    ``acquire`` fails at once with :class:`PathBusyError` (naming the holder's process id) when
    another process holds it. ``release`` removes the lock file while still holding the lock; a
    contender that opened the old file notices that the name now points elsewhere and retries.
    """

    def __init__(self, path):
        self.target = Path(path)
        self.path = lock_path(path)
        self._fd = None

    def acquire(self) -> "PathLock":
        if self._fd is not None:
            return self
        for _ in range(100):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = ""
                try:
                    holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
                except OSError:
                    pass
                os.close(fd)
                if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    raise PathBusyError(f"{self.target} is being written by another run"
                                        + (f" (process {holder})" if holder else "")
                                        + "; wait for it to end or choose another output path") from None
                raise
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:            # released and removed by its previous holder between open and flock
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            self._fd = fd
            return self
        raise PathBusyError(f"cannot take the lock {self.path}: it keeps being replaced")

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self._fd)
        self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False
