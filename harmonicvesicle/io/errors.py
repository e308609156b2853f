"""The run writer's errors: one base class (:class:`WriterError`) and what went wrong, by kind.

Stage: io. Imports nothing of harmonicvesicle; every module of the writer raises these.
"""

from __future__ import annotations

__all__ = ["WriterError", "NothingToResumeError", "AlreadyCompleteError", "CorruptPartialFileError",
           "SceneMismatchError", "OutputBusyError"]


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
