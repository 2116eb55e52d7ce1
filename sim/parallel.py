"""Independent simulator runs in worker processes (batteries, recorded demonstrations).

Each run owns its PyBullet client, so runs parallelise across processes, not threads. The
number of workers is capped at the number of tasks and at the CPUs this process may use:
more processes than cores only add memory and switching (a run is CPU-bound).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

from walker.errors import InputError

T = TypeVar("T")
R = TypeVar("R")


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def worker_count(jobs: int, n_tasks: int) -> int:
    """`jobs` capped at the tasks and the usable CPUs; `jobs` < 1 is refused."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"--jobs must be an integer >= 1, got {jobs!r}")
    return max(1, min(jobs, n_tasks, usable_cpus()))


def run_tasks(fn: Callable[[T], R], tasks: Sequence[T], jobs: int) -> Iterator[R]:
    """fn over tasks, in order, in up to `jobs` processes (in this process for one worker)."""
    workers = worker_count(jobs, len(tasks))
    if workers == 1:
        yield from map(fn, tasks)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        yield from pool.map(fn, tasks)
