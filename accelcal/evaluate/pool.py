"""The one process pool the campaigns fan out on: the demo, the paper table, stress sweeps, ladders.

:class:`WorkerPool` is a ``concurrent.futures.ProcessPoolExecutor`` whose workers

* are forked from a fork server that imported the calibrator and the simulator once
  (:func:`pool_context`, :data:`WORKER_PRELOAD`); ``spawn`` where the platform has no fork server;
* start with the caller's environment (:func:`worker_init`: a cache folder a test or user set after the
  fork server started), one BLAS/OpenMP thread (:data:`THREAD_ENV`) and one torch thread, so a
  reduction never changes order with the number of workers and a pooled result is the serial one;
* die with the process that opened the pool, ``kill -9`` included (:func:`die_with_parent`);
* are all up before the first task (a short campaign would otherwise start on fewer workers than asked)
  and are shut down, with anything queued cancelled, by :meth:`WorkerPool.close` (or ``with``).

A task function must be importable by name (module level): the pool pickles it.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from typing import Callable, Iterable, Sequence

#: the environment every worker (and the fork server) runs with: one BLAS/OpenMP thread each
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}

#: how often a worker checks that the process that started it is still there (s)
PARENT_POLL_S = 0.5

#: what every pool's fork server imports before the first fork (the calibration and the simulator):
#: 4-5 s per process on these cores (CPU: torch 1.7 s, scipy.signal 1.0 s, highway-env 0.9 s; tests/test_layers.py). Imported once,
#: each worker is then a fork of it, ready in milliseconds. A pool adds its own module (``preload``).
WORKER_PRELOAD = ("accelcal.calib.api", "accelcal.sim.pipeline")


def pool_context(preload: Sequence[str] = ()):
    """The pools' start method: ``forkserver`` with :data:`WORKER_PRELOAD` and ``preload`` imported in
    the server.

    Not ``fork``: the caller may hold threads (torch, a progress bar) and a fork copies their locks
    mid-use. The fork server is a fresh single-threaded process started from this one's ``__main__``,
    as ``spawn`` would start each worker, and lives as long as this process (it exits when this
    process's end of its pipe closes), so a second pool in the same run forks from the same warm server;
    what the server imports is set by the first pool of a run (a later pool's ``preload`` is imported
    by its workers, where their tasks need it). A worker's environment is this process's at the pool's
    start, passed by :func:`worker_init`, not the server's. ``spawn`` where the platform has no fork
    server (Windows)."""
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(dict.fromkeys(["__main__", *WORKER_PRELOAD, *preload])))
    return ctx


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:     # someone else's process now holds the number
        return False
    return True


def die_with_parent(parent: int) -> None:
    """End this process when ``parent`` (the campaign) ends, however it ends (``kill -9`` included, where
    no handler of the parent runs). A worker's own parent is the fork server (:func:`pool_context`), or
    ``parent`` itself under ``spawn``; the fork server exits when ``parent`` does. On Linux the kernel
    sends SIGKILL at the direct parent's death (prctl(2) PR_SET_PDEATHSIG); everywhere a daemon thread
    also sees the process reparented (``os.getppid()`` changes) or ``parent`` gone within
    :data:`PARENT_POLL_S` and exits. Without this a killed sweep left its workers (about 400 MB each)
    and the resource tracker alive for good (issue 23)."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)   # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):
            pass
    lifeline = os.getppid()
    if not _alive(parent) or not _alive(lifeline) or lifeline == 1:   # gone before the signal was armed
        os._exit(1)

    def watch():
        while os.getppid() == lifeline and _alive(parent):
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="accelcal-parent-watch", daemon=True).start()


def worker_init(parent: int | None = None, environ: dict | None = None, setup: Callable | None = None,
                setup_args: tuple = ()) -> None:
    """Pool worker start-up: tied to ``parent``'s life (:func:`die_with_parent`), ``parent``'s environment
    (``environ``), one BLAS/OpenMP thread, then ``setup(*setup_args)`` (a pool's own warm-up, so a
    worker's one-off start-up cost lands on no task), then one torch thread."""
    if parent is not None:
        die_with_parent(parent)
    if environ is not None:
        os.environ.clear()
        os.environ.update(environ)
    os.environ.update(THREAD_ENV)
    if setup is not None:
        setup(*setup_args)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


@contextlib.contextmanager
def thread_environment():
    """The environment a pool starts with (the fork server's, when this starts it; every worker's,
    through :func:`worker_init`): one BLAS/OpenMP thread each. Restored on exit."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update(THREAD_ENV)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _hello(delay_s: float) -> int:
    time.sleep(delay_s)
    return os.getpid()


class WorkerPool:
    """``workers`` processes (module docstring); ``executor`` is the ``ProcessPoolExecutor``.

    ``preload``: modules the fork server imports besides :data:`WORKER_PRELOAD` (the caller's own, whose
    task functions the workers unpickle); ``setup(*setup_args)``: run once in each worker at its start
    (module level, picklable)."""

    def __init__(self, workers: int, *, preload: Sequence[str] = (), setup: Callable | None = None,
                 setup_args: tuple = ()):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = workers
        self._env = thread_environment()
        self._env.__enter__()
        try:
            self.executor = cf.ProcessPoolExecutor(
                max_workers=workers, mp_context=pool_context(preload), initializer=worker_init,
                initargs=(os.getpid(), dict(os.environ), setup, tuple(setup_args)))
            self._wait_for_workers(workers)
        except BaseException:
            self.close()
            raise

    def _wait_for_workers(self, workers: int, tries: int = 50) -> None:
        """Return once every worker has started and run its initializer.

        The pool starts children on demand, and the first pool of a run waits seconds for its fork
        server to import torch/MuJoCo/highway-env (each ``spawn`` worker imports them itself); without
        this the first tasks of a short campaign run on fewer workers than asked.
        """
        seen: set[int] = set()
        for _ in range(tries):
            seen |= {f.result() for f in [self.executor.submit(_hello, 0.02) for _ in range(workers)]}
            if len(seen) >= workers:
                return

    def submit(self, fn: Callable, *args, **kwargs) -> cf.Future:
        return self.executor.submit(fn, *args, **kwargs)

    def map(self, fn: Callable, tasks: Iterable):
        """``fn`` of every task, in the tasks' order (as ``Executor.map``)."""
        return self.executor.map(fn, tasks)

    def close(self) -> None:
        """Cancel what has not started, wait for the workers to exit, restore the environment."""
        try:
            executor = getattr(self, "executor", None)
            if executor is not None:
                executor.shutdown(wait=True, cancel_futures=True)
        finally:
            self._env.__exit__(None, None, None)

    def __enter__(self) -> "WorkerPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
