"""Local process pools for the study's independent pieces of work (analyses, report figures).

The 24 analyses of a study (test case × metric) and the report's figure grids are independent and
single-threaded numpy/scipy/matplotlib work, so on a machine with C cores they run up to C times
faster in C processes.

Where the platform offers ``fork`` (Linux), the workers are forked from this process when the pool
opens: they start in milliseconds with every module this process has imported, and they do not
re-run the caller's ``__main__`` (a script without an ``if __name__ == "__main__"`` guard works).
The study opens the pool after its campaign, before any progress bar runs; the workers never call the
models' parallel numba kernels (whose thread pool does not survive a fork). Elsewhere the pool is
joblib's loky executor, whose workers start fresh interpreters (also without re-running
``__main__``).

``workers``: ``None`` = one process per core (capped at :data:`MAX_AUTO_WORKERS`), ``0`` or ``1`` = in
this process (no pool). The Monte Carlo campaign has its own execution backends
(:mod:`bayesval.campaign.execution`, Dask); this module is only for the analysis side.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Any

from bayesval.errors import ParameterError

#: default number of worker processes at most (more rarely pays for the start-up of each)
MAX_AUTO_WORKERS = 8
#: seconds an idle loky worker waits for more work before it exits
IDLE_TIMEOUT = 120
#: one compute thread per loky worker: the pool already uses every core
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "NUMBA_NUM_THREADS": "1"}


class InProcessExecutor(Executor):
    """An :class:`~concurrent.futures.Executor` that runs each task when it is submitted."""

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # delivered through the future, as a pool would
            future.set_exception(exc)
        return future


def resolve_workers(
    workers: int | None, n_tasks: int | None = None, source: str = "--analysis-workers"
) -> int:
    """Number of processes to use: ``workers`` checked, ``None`` → cores (capped), at most ``n_tasks``."""
    if workers is None:
        n = min(os.cpu_count() or 1, MAX_AUTO_WORKERS)
    elif isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ParameterError("workers", workers, "must be an integer >= 0 (0 or 1: in this process)", source)
    else:
        n = max(workers, 1)
    if n_tasks is not None:
        n = min(n, max(n_tasks, 1))
    return n


def _can_fork() -> bool:
    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


def _noop() -> int:
    return os.getpid()


@contextmanager
def local_pool(workers: int | None, n_tasks: int | None = None) -> Iterator[Executor]:
    """A pool of :func:`resolve_workers` worker processes, or an in-process executor when that is 1.

    Leaving the block waits for the tasks submitted in it; a forked pool is then shut down, a loky
    pool stays for reuse (:data:`IDLE_TIMEOUT`)."""
    n = resolve_workers(workers, n_tasks)
    if n <= 1:
        yield InProcessExecutor()
        return
    if _can_fork():
        pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("fork"))
        try:
            # fork every worker now, while this process runs no other Python thread of ours
            for f in [pool.submit(_noop) for _ in range(n)]:
                f.result()
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    from joblib.externals.loky import get_reusable_executor

    loky = get_reusable_executor(max_workers=n, timeout=IDLE_TIMEOUT, env=_WORKER_ENV)
    futures: list[Future] = []

    class _Tracked(Executor):
        def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
            f = loky.submit(fn, *args, **kwargs)
            futures.append(f)
            return f

    try:
        yield _Tracked()
    finally:
        for f in futures:
            if not f.done():
                f.cancel()
        for f in futures:
            if not f.cancelled():
                f.exception()  # wait; errors were already delivered through the futures


__all__ = ["IDLE_TIMEOUT", "MAX_AUTO_WORKERS", "InProcessExecutor", "as_completed", "local_pool",
           "resolve_workers"]
