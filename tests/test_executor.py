"""The shared executor: in-process and on a Dask LocalCluster, failures as results."""
from __future__ import annotations

import os

import pytest

from parallel_dyn.errors import ParallelDynError
from parallel_dyn.studies.executor import TaskFailure, run_tasks


def square_or_fail(x: int) -> tuple[int, int]:
    if x == 3:
        raise ValueError("three is refused")
    return x * x, os.getpid()


@pytest.mark.parametrize("workers", [1, 2])
def test_every_task_once_and_failures_are_rows(workers):
    got = dict(run_tasks(square_or_fail, list(range(6)), workers=workers))
    assert sorted(got) == list(range(6))
    assert isinstance(got[3], TaskFailure) and "three is refused" in str(got[3])
    assert [got[i][0] for i in (0, 1, 2, 4, 5)] == [0, 1, 4, 16, 25]
    pids = {got[i][1] for i in (0, 1, 2, 4, 5)}
    if workers == 1:
        assert pids == {os.getpid()}
    else:
        assert os.getpid() not in pids  # really ran in worker processes


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_worker_count(bad):
    with pytest.raises(ParallelDynError, match="workers"):
        list(run_tasks(square_or_fail, [1], workers=bad))
