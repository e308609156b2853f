"""One executor of independent tasks: in this process, in a local process pool, or on a dask.distributed cluster.

Stage: runtime (the sweeps hand it their points or chunks; the measured pipeline may hand it its frame
ranges). Tasks go in, results come out through a callback as each finishes. May import: the standard
library, :mod:`harmonicvesicle.errors` and :mod:`harmonicvesicle.runtime.progress`; numba and
dask.distributed are imported only where used (in the workers, with a scheduler address).

* In this process (``workers <= 1``, no scheduler): each task is tried up to ``retries + 1`` times.
* Local pool: ``multiprocessing.Pool`` of spawned workers (``numba_threads`` numba threads each). Every
  task sends a start notice (its index, its attempt, the worker's pid) before it runs; the pool replaces a
  worker that dies, and the task it was running (known from the notice) is submitted again, up to
  ``retries`` times, as is a task that raised. The workers ignore SIGINT (the parent handles Ctrl-C) and
  exit quietly when the parent is gone (a watch thread, and a stderr that is silent once the parent is
  gone: no broken-pipe tracebacks).
* dask.distributed (a scheduler address): ``Client.submit(..., retries=retries)``; a task whose worker
  died is rescheduled by the scheduler (``distributed.scheduler.allowed-failures``).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

from harmonicvesicle.errors import ParameterError

SCHEDULER_TIMEOUT_S = 10.0


def one_line(e: BaseException) -> str:
    """The message of an exception on one line (its type name where it has none)."""
    text = " ".join(str(e).split())
    return text or type(e).__name__


def error_message(e: BaseException) -> str:
    """``Type: message`` on one line: what ``on_result`` is told of a task that failed."""
    return f"{type(e).__name__}: {' '.join(str(e).split())}"


def connect_scheduler(scheduler: str, timeout: float = SCHEDULER_TIMEOUT_S):
    """A dask.distributed Client of the scheduler at ``scheduler``, or a one-line ParameterError."""
    try:
        from distributed import Client
    except ImportError:
        raise ParameterError("--scheduler", scheduler, None,
                             "a scheduler address needs dask.distributed: pip install 'harmonicvesicle[distributed]'") \
            from None
    try:        # a malformed address is told apart before a Client is made (a failed Client lingers)
        from distributed.comm import get_address_host_port, parse_address
        from distributed.comm.registry import get_backend

        scheme, _ = parse_address(scheduler)
        get_backend(scheme)
        if scheme in ("tcp", "tls", "ws", "wss"):
            get_address_host_port(scheduler)
    except Exception as e:
        raise ParameterError("--scheduler", scheduler, None,
                             f"--scheduler {scheduler}: not a dask.distributed scheduler address ({one_line(e)}); "
                             f"allowed: e.g. tcp://host:8786") from None
    try:
        return Client(scheduler, timeout=timeout, set_as_default=False)
    except Exception as e:      # refused, timed out, unresolvable host
        raise ParameterError("--scheduler", scheduler, None,
                             f"--scheduler {scheduler}: cannot connect to a dask.distributed scheduler there "
                             f"within {timeout:g} s ({one_line(e)})") from None


# ------------------------------------------------------------------ in the workers
def _set_numba_threads(n):
    if n:
        import numba

        numba.set_num_threads(n)


def _pool_init(queue, numba_threads, parent):
    _set_numba_threads(numba_threads)
    global _START_QUEUE, _PARENT
    _START_QUEUE = queue
    # the parent's pid as the parent knows it: a worker still starting when the parent was killed is
    # re-parented already, and its own getppid() would not tell it
    _PARENT = parent
    # Ctrl-C reaches the whole process group: the parent handles it (and terminates the pool); a worker
    # that raised KeyboardInterrupt would print a traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.stderr = _OrphanQuietStderr(sys.stderr)
    threading.Thread(target=_exit_with_parent, daemon=True, name="hv-parent-watch").start()


_START_QUEUE = None
_PARENT = None
PARENT_POLL_S = 0.2


def _parent_gone() -> bool:
    return _PARENT is not None and os.getppid() != _PARENT       # reparented: the parent died


ORPHAN_GRACE_S = 1.0


class _OrphanQuietStderr:
    """A worker's stderr that says nothing once the parent is gone.

    The pool's own plumbing writes a finished task's result into the pipe to the parent, after
    :func:`_pool_task` has checked the parent; a parent killed in between breaks that write, and
    ``multiprocessing`` prints the worker's broken-pipe traceback under a ``Process <name>:`` header. The
    kernel closes a dying parent's pipes a moment before it re-parents its children, so a header is held
    for up to ``ORPHAN_GRACE_S`` until the parent is seen gone (then it and everything after it is
    dropped); with the parent alive, every write goes through unchanged."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        if _parent_gone():
            return len(text)
        if text.startswith("Process ") and text.rstrip().endswith(":"):
            t0 = time.monotonic()
            while time.monotonic() - t0 < ORPHAN_GRACE_S:
                if _parent_gone():
                    return len(text)
                time.sleep(0.01)
        return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _exit_with_parent():
    """A worker's watch: when the parent is gone (killed), exit at once and quietly (its result could only
    be written into a broken pipe, with a traceback)."""
    while True:
        time.sleep(PARENT_POLL_S)
        if _parent_gone():
            os._exit(0)


def _pool_task(fn, i, attempt, task):
    if _START_QUEUE is not None:
        try:
            _START_QUEUE.put((i, attempt, os.getpid()))
        except OSError:             # the parent is gone (broken pipe)
            os._exit(0)
    result = fn(task)
    if _parent_gone():
        os._exit(0)
    return result


def _dask_task(fn, task, numba_threads):
    _set_numba_threads(numba_threads)
    return fn(task)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:        # a zombie (dead, not yet reaped by the pool) counts as dead
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


class TaskFailedError(RuntimeError):
    """Every attempt of a task failed without an exception to re-raise (its worker died)."""


# ------------------------------------------------------------------ the executor
def run_tasks(fn, tasks: list, on_result, *, workers: int = 1, scheduler=None, retries: int = 0,
              raise_errors: bool = False, progress: bool = False, unit: str = "task", desc: str = "run",
              scheduler_timeout: float = SCHEDULER_TIMEOUT_S, stop_after: int | None = None, dask_key=None,
              numba_threads: int | None = 1):
    """``fn(task)`` for every task; ``on_result(i, result_or_None, message)`` as each finishes (i: its index).

    ``fn`` must be a module-level function (it is pickled by reference for the workers). A task whose every
    attempt failed is reported with ``None`` and a one-line message, or, with ``raise_errors``, its last
    exception is raised (:class:`TaskFailedError` when its worker died). ``stop_after``: return after that
    many results (the rest cancelled). ``dask_key(i, task)``: the dask key of a task (default: dask's).
    ``numba_threads``: numba threads of each pool or dask worker (None: left as they are). A scheduler
    address where none answers within ``scheduler_timeout`` s raises :class:`ParameterError` before any
    task is sent; ``scheduler`` may also be a Client made by :func:`connect_scheduler` beforehand (a caller
    that must know the scheduler answers before it creates anything; the Client is closed at the end)."""
    if isinstance(scheduler, (str, os.PathLike)):
        client = connect_scheduler(str(scheduler), scheduler_timeout) if scheduler else None   # before any work
    else:
        client = scheduler
    from harmonicvesicle.runtime.progress import progress_bar

    bar = progress_bar(progress, len(tasks), unit, desc)
    finished = 0

    def report(i, result, msg):
        nonlocal finished
        on_result(i, result, msg)
        finished += 1
        if bar:
            bar.update()

    def stop():
        return stop_after is not None and finished >= stop_after

    try:
        if client is not None:
            _run_dask(client, fn, tasks, report, retries, raise_errors, stop, dask_key, numba_threads)
        elif workers <= 1:
            _run_here(fn, tasks, report, retries, raise_errors, stop)
        else:
            _run_pool(fn, tasks, report, workers, retries, raise_errors, stop, numba_threads)
    finally:
        if bar:
            bar.close()


def _run_here(fn, tasks, report, retries, raise_errors, stop):
    for i, t in enumerate(tasks):
        result, msg = None, ""
        for attempt in range(retries + 1):
            try:
                result = fn(t)
                break
            except Exception as e:
                if raise_errors and attempt == retries:
                    raise
                msg = error_message(e)
        report(i, result, msg)
        if stop():
            return


def _run_dask(client, fn, tasks, report, retries, raise_errors, stop, dask_key, numba_threads):
    from distributed import as_completed

    with client, client.as_current():
        futs = {}
        for i, t in enumerate(tasks):
            key = {} if dask_key is None else {"key": dask_key(i, t)}
            f = client.submit(_dask_task, fn, t, numba_threads, pure=False, retries=retries, **key)
            futs[f] = i
        for f in as_completed(list(futs)):
            i = futs[f]
            try:
                result = f.result()
                report(i, result, "")
            except Exception as e:              # retries spent, or the worker died too often
                if raise_errors:
                    raise
                report(i, None, error_message(e))
            if stop():
                for g in futs:
                    g.cancel()
                return


def _run_pool(fn, tasks, report, workers, retries, raise_errors, stop, numba_threads):
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    q = ctx.SimpleQueue()       # put() writes at once: the notice is out before the task can die
    attempts = {i: 0 for i in range(len(tasks))}
    running = {}            # i -> (attempt, pid)
    pending = {}            # (i, attempt) -> AsyncResult
    errors = {}

    def again(i):
        if attempts[i] < retries:
            attempts[i] += 1
            pending[i, attempts[i]] = pool.apply_async(_pool_task, (fn, i, attempts[i], tasks[i]))
        elif raise_errors:
            e = errors.get(i)
            raise e if isinstance(e, BaseException) else TaskFailedError(e or "failed")
        else:
            e = errors.get(i, "failed")
            report(i, None, error_message(e) if isinstance(e, BaseException) else e)

    pool = ctx.Pool(processes=workers, initializer=_pool_init, initargs=(q, numba_threads, os.getpid()))
    try:
        for i, t in enumerate(tasks):
            pending[i, 0] = pool.apply_async(_pool_task, (fn, i, 0, t))
        while pending:
            while not q.empty():
                i, a, pid = q.get()
                if (i, a) in pending:
                    running[i] = (a, pid)
            progressed = False
            for key in list(pending):
                ar = pending[key]
                if not ar.ready():
                    continue
                progressed = True
                del pending[key]
                i, a = key
                running.pop(i, None)
                try:
                    result = ar.get()
                    report(i, result, "")
                except Exception as e:
                    errors[i] = e
                    again(i)
                if stop():
                    return
            for i, (a, pid) in list(running.items()):
                if (i, a) in pending and not _alive(pid):       # its worker died: the pool replaces it
                    del pending[i, a]
                    del running[i]
                    errors[i] = f"its worker (process {pid}) died"
                    again(i)
            if not progressed:
                time.sleep(0.05)
    finally:
        pool.terminate()
        pool.join()
