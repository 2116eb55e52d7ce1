"""Worker processes for batteries and recordings (walker.sim.parallel)."""

from __future__ import annotations

import pytest

from walker.errors import InputError
from walker.sim import parallel
from walker.sim.parallel import run_tasks, worker_count


def _square(x: int) -> int:
    return x * x


def test_workers_are_capped_at_the_tasks_and_the_cpus(monkeypatch):
    monkeypatch.setattr(parallel, "usable_cpus", lambda: 2)
    assert worker_count(100_000, 40) == 2
    assert worker_count(8, 1) == 1
    assert worker_count(1, 40) == 1
    assert worker_count(3, 0) == 1  # nothing to do: no pool


@pytest.mark.parametrize("jobs", [0, -3, 1.5, True])
def test_bad_jobs_are_refused(jobs):
    with pytest.raises(InputError, match="--jobs must be an integer >= 1"):
        worker_count(jobs, 4)


def test_results_come_in_task_order_whatever_the_workers():
    tasks = list(range(7))
    assert list(run_tasks(_square, tasks, 1)) == [t * t for t in tasks]
    assert list(run_tasks(_square, tasks, 100_000)) == [t * t for t in tasks]
