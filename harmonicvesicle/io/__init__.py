"""I/O stage: crash-safe files, the run writer and reader."""

from harmonicvesicle.io.files import (PathBusyError, PathLock, atomic_write, atomic_write_bytes, fsync_directory)
from harmonicvesicle.io.writer import (RunWriter, WriterError, partial_path, record_bytes, state_path)

__all__ = ['PathBusyError', 'PathLock', 'RunWriter', 'WriterError', 'atomic_write', 'atomic_write_bytes',
           'fsync_directory', 'partial_path', 'record_bytes', 'state_path']
