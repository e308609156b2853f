"""Reading the package's TOML input files (scenes, sweeps) with errors that name the file."""

from __future__ import annotations

import os
from pathlib import Path

from harmonicvesicle.errors import ParameterError

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore


def read_toml(path: str | os.PathLike, kind: str) -> tuple[dict, str]:
    """The parsed table and the raw text of a TOML file; ``kind`` ("scene file", "sweep file") names it."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ParameterError(kind, str(path), None, f"cannot read {kind} {path}: {e.strerror}") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(kind, str(path), None, f"{path} is not valid TOML: {e}") from None
