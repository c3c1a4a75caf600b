"""The local worker pool: both backends run tasks and deliver errors; bad worker counts are errors."""

from __future__ import annotations

import math
import os

import pytest

from bayesval import parallel
from bayesval.errors import ParameterError


@pytest.mark.parametrize("fork", [True, False])
def test_pool_runs_tasks_in_other_processes_and_delivers_errors(monkeypatch, fork):
    if fork and not parallel._can_fork():
        pytest.skip("no fork on this platform")
    monkeypatch.setattr(parallel, "_can_fork", lambda: fork)
    with parallel.local_pool(2, 4) as pool:
        values = [pool.submit(math.factorial, k) for k in range(6)]
        pids = {pool.submit(os.getpid).result() for _ in range(4)}
        bad = pool.submit(math.factorial, -1)
        assert [f.result() for f in values] == [1, 1, 2, 6, 24, 120]
        assert os.getpid() not in pids
        with pytest.raises(ValueError):
            bad.result()


def test_one_worker_runs_in_this_process():
    with parallel.local_pool(1) as pool:
        assert pool.submit(os.getpid).result() == os.getpid()
        with pytest.raises(ValueError):
            pool.submit(math.factorial, -1).result()
    with parallel.local_pool(8, n_tasks=1) as pool:        # one task: no pool worth starting
        assert isinstance(pool, parallel.InProcessExecutor)


@pytest.mark.parametrize("bad", [-1, 1.5, "2", True])
def test_bad_worker_count_names_the_option(bad):
    with pytest.raises(ParameterError, match="workers"):
        parallel.resolve_workers(bad)


def test_auto_worker_count_is_the_cores_capped_by_tasks():
    assert parallel.resolve_workers(None) == min(os.cpu_count() or 1, parallel.MAX_AUTO_WORKERS)
    assert parallel.resolve_workers(None, n_tasks=1) == 1
    assert parallel.resolve_workers(0) == 1
