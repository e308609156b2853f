"""A pool worker's stderr once the sweep that started it is gone (killed): the broken-pipe traceback that
multiprocessing prints when it writes a finished task's result into the dead parent's pipe is dropped; with
the parent alive every write goes through."""

import io
import os
import threading

import pytest

from harmonicvesicle.runtime import executor

HEADER = "Process SpawnPoolWorker-1:\n"
TRACE = "Traceback (most recent call last):\n  ...\nBrokenPipeError: [Errno 32] Broken pipe\n"


@pytest.fixture
def stream(monkeypatch):
    buf = io.StringIO()
    monkeypatch.setattr(executor, "_PARENT", os.getppid())
    return buf, executor._OrphanQuietStderr(buf)


def test_parent_alive_everything_goes_through(stream, monkeypatch):
    buf, err = stream
    monkeypatch.setattr(executor, "ORPHAN_GRACE_S", 0.05)
    err.write("a warning\n")
    err.write(HEADER)               # held for the grace only, then written: the parent is alive
    err.write(TRACE)
    assert buf.getvalue() == "a warning\n" + HEADER + TRACE


def test_parent_gone_nothing_is_written(stream, monkeypatch):
    buf, err = stream
    monkeypatch.setattr(executor, "_PARENT", os.getppid() + 1)      # as after re-parenting
    err.write(HEADER)
    err.write(TRACE)
    assert buf.getvalue() == ""


def test_parent_seen_gone_during_the_header_grace(stream, monkeypatch):
    """The race of a killed sweep: the pipe breaks a moment before the worker is re-parented."""
    buf, err = stream
    monkeypatch.setattr(executor, "ORPHAN_GRACE_S", 5.0)
    t = threading.Timer(0.1, lambda: setattr(executor, "_PARENT", os.getppid() + 1))
    t.start()
    err.write(HEADER)
    err.write(TRACE)
    t.join()
    assert buf.getvalue() == ""


def test_other_attributes_are_the_streams(stream):
    buf, err = stream
    assert err.getvalue is not None and err.getvalue() == buf.getvalue()
