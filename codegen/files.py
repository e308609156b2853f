"""The build stage's one file primitive: an artefact appears whole or not at all.

codegen imports nothing of the runtime (harmonicvesicle); the runtime has its own crash-safe
files (``harmonicvesicle.io.files``) with locks and callbacks that a build artefact does not need.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def write_artefact(path, data: bytes) -> Path:
    """Write ``data`` to a temporary file beside ``path``, flush it to the disk and rename it over ``path``."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    with tempfile.NamedTemporaryFile(dir=directory, prefix=f".{path.name}.", suffix=".tmp", delete=False) as fh:
        tmp = fh.name
        try:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        except BaseException:
            fh.close()
            os.unlink(tmp)
            raise
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)
    return path
