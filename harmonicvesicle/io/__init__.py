"""I/O stage: crash-safe files, the run writer and reader.

Modules: ``files`` (atomic writes, path locks), ``writer`` (:class:`RunWriter`), and the writer's parts
``schema`` (names, units, record layout), ``resume`` (the resume state), ``final`` (the final file),
``paths`` and ``errors``. Other packages import from here only.
"""

from harmonicvesicle.io.errors import (AlreadyCompleteError, CorruptPartialFileError, NothingToResumeError,
                                       OutputBusyError, SceneMismatchError, WriterError)
from harmonicvesicle.io.files import (PathBusyError, PathLock, atomic_write, atomic_write_bytes, fsync_directory)
from harmonicvesicle.io.paths import partial_path, state_path
from harmonicvesicle.io.resume import ResumeState, briefly, can_resume, field_differences
from harmonicvesicle.io.schema import record_bytes
from harmonicvesicle.io.writer import RunWriter

__all__ = ['AlreadyCompleteError', 'CorruptPartialFileError', 'NothingToResumeError', 'OutputBusyError',
           'PathBusyError', 'PathLock', 'ResumeState', 'RunWriter', 'SceneMismatchError', 'WriterError',
           'atomic_write', 'atomic_write_bytes', 'briefly', 'can_resume', 'field_differences', 'fsync_directory',
           'partial_path',
           'record_bytes', 'state_path']
