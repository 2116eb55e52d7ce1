"""Independent simulator runs in worker processes (batteries, recorded demonstrations).

Each run owns its PyBullet client, so runs parallelise across processes, not threads. The
number of workers is capped at the number of tasks and at the CPUs this process may use:
more processes than cores only add memory and switching (a run is CPU-bound).

`run_tasks` gives the results in task order. A backend (`open_backend`, SPEC 16.5) gives them
as they finish, with their task's index: the process pool here, or a Ray cluster
(`walker.sim.ray_backend`). A backend keeps at most two tasks per worker submitted, so
results stream back while the rest wait in this process, and an interrupted battery leaves
little to cancel. The pool's workers leave Ctrl-C to this process, which stops them at once
(a run cut short is run again on resume), and on Linux they die with it: a battery killed
with SIGKILL leaves no worker behind.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import AbstractContextManager
from typing import Protocol, TypeVar

from walker.errors import InputError

T = TypeVar("T")
R = TypeVar("R")

BACKENDS = ("process", "ray")
IN_FLIGHT_PER_WORKER = 2
"""Tasks submitted per worker: one running, one ready to start the moment it ends."""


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


class Backend(Protocol):
    """Where a battery's runs execute: entered once, then `run_unordered` any number of times."""

    name: str
    workers: int
    """How many runs execute at once (known once entered)."""

    def run_unordered(self, fn: Callable[[T], R],
                      tasks: Sequence[T]) -> Iterator[tuple[int, R]]: ...

    def __enter__(self) -> Backend: ...

    def __exit__(self, *exc: object) -> None: ...


PR_SET_PDEATHSIG = 1
"""Linux prctl option: the signal a process gets when its parent dies."""


def _pool_worker_init(parent_pid: int) -> None:
    """In each pool worker (module doc): ignore Ctrl-C, die with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
    except (OSError, AttributeError):  # no prctl: orphans end when their run does
        return
    if os.getppid() != parent_pid:  # the parent died before the prctl took effect
        os._exit(1)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the running workers now."""
    terminate = getattr(pool, "terminate_workers", None)  # Python 3.14
    if terminate is not None:
        terminate()
        return
    # The executor forgets its processes on shutdown: take them first.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join()


class ProcessBackend:
    """The local process pool (the default backend); one run in this process for one worker."""

    name = "process"

    def __init__(self, jobs: int, n_tasks: int) -> None:
        self.workers = worker_count(jobs, n_tasks)

    def __enter__(self) -> ProcessBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def run_unordered(self, fn: Callable[[T], R],
                      tasks: Sequence[T]) -> Iterator[tuple[int, R]]:
        """(index, fn(task)) as each finishes (module doc)."""
        if self.workers == 1 or len(tasks) <= 1:
            for i, task in enumerate(tasks):
                yield i, fn(task)
            return
        # The workers are forked (Linux) from the thread that submits first, which the
        # parent-death signal follows: that thread lives while this generator runs.
        pool = ProcessPoolExecutor(max_workers=self.workers, initializer=_pool_worker_init,
                                   initargs=(os.getpid(),))
        pending: dict[Future[R], int] = {}
        queued = iter(enumerate(tasks))
        finished = False
        try:
            for i, task in queued:
                pending[pool.submit(fn, task)] = i
                if len(pending) >= self.workers * IN_FLIGHT_PER_WORKER:
                    break
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    index = pending.pop(future)
                    result = future.result()
                    for i, task in queued:  # keep the workers fed before handing this one out
                        pending[pool.submit(fn, task)] = i
                        break
                    yield index, result
            finished = True
        finally:
            if finished:
                pool.shutdown(wait=True)
            else:  # interrupted, failed, or the caller stopped asking: nothing more is wanted
                _stop_pool(pool)


def open_backend(name: str, jobs: int, n_tasks: int,
                 address: str | None = None) -> AbstractContextManager[Backend]:
    """The backend `name` (`BACKENDS`), not yet entered; `address` is a Ray cluster's."""
    if name not in BACKENDS:
        raise InputError(f"--backend {name!r}: expected one of {', '.join(BACKENDS)}")
    if name == "process":
        if address is not None:
            raise InputError("--address is the address of a Ray cluster: it needs --backend ray")
        return ProcessBackend(jobs, n_tasks)
    from walker.sim.ray_backend import RayBackend

    return RayBackend(jobs, n_tasks, address)
