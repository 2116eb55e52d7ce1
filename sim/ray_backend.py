"""Batteries on a Ray cluster (SPEC 16.5): the process pool's tasks, on Ray workers.

`--backend ray` without an address starts a local cluster of `--jobs` CPUs (capped at the
CPUs this process may use and at the runs), quietly (no dashboard, no worker output on this
terminal) and shuts it down when the battery ends, fails or is interrupted. With `--address`
it connects to a running cluster (`ray.init(address=...)`; walker must be installed on its
nodes), uses all its CPUs and only disconnects at the end. A process already connected to a
cluster (a notebook, a test) has it used as found and left running.

Every task is the same function of the same task as on the process pool, and a run depends
only on its task (SPEC 14: same seed, same run), so the runs are the same on either backend;
only their finishing order differs, which `ray.wait` hands back as it comes. Ray is an
optional extra, imported only here.
"""

from __future__ import annotations

import logging
import socket
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from walker.errors import InputError, WalkerError
from walker.sim.parallel import IN_FLIGHT_PER_WORKER, worker_count

T = TypeVar("T")
R = TypeVar("R")

RAY_MISSING = 'the ray backend needs Ray, which is not installed: pip install "walker[ray]"'
OBJECT_STORE_BYTES = 128 * 1024**2
"""The local cluster's object store: a run's result is a few kilobytes, and Ray's default
reserves 30 % of the machine's memory."""
CONNECT_TIMEOUT_S = 5.0
"""How long `--address` may take to accept a TCP connection (`check_reachable`)."""


def import_ray() -> Any:
    """The `ray` module, or an InputError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise InputError(RAY_MISSING) from None
    return ray


class RayBackend:
    """Runs tasks on a Ray cluster (module doc); a context manager around the connection."""

    name = "ray"

    def __init__(self, jobs: int, n_tasks: int, address: str | None = None) -> None:
        self._ray = import_ray()  # before anything runs: a missing extra is a one-line error
        self.local_cpus = worker_count(jobs, n_tasks)
        self.address = address
        self.workers = self.local_cpus
        self._connected_here = False

    def __enter__(self) -> RayBackend:
        ray = self._ray
        if not ray.is_initialized():
            quiet: dict[str, Any] = {"logging_level": logging.ERROR, "log_to_driver": False}
            if self.address is None:
                ray.init(num_cpus=self.local_cpus, include_dashboard=False,
                         object_store_memory=OBJECT_STORE_BYTES, **quiet)
            else:
                check_reachable(self.address)
                try:
                    ray.init(address=self.address, **quiet)
                except (ConnectionError, RuntimeError, ValueError) as exc:
                    raise InputError(f"--address {self.address}: cannot connect to a Ray "
                                     f"cluster ({exc})") from None
            self._connected_here = True
        try:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self._connected_here:
            self._connected_here = False
            self._ray.shutdown()  # stops a cluster started here; only disconnects from one joined

    def run_unordered(self, fn: Callable[[T], R],
                      tasks: Sequence[T]) -> Iterator[tuple[int, R]]:
        """(index, fn(task)) as each finishes (`ray.wait`), at most two per CPU submitted."""
        ray = self._ray
        remote = ray.remote(num_cpus=1)(fn)
        pending: dict[Any, int] = {}
        queued = iter(enumerate(tasks))

        def submit_next() -> None:
            for i, task in queued:
                pending[remote.remote(task)] = i
                return

        try:
            for _ in range(self.workers * IN_FLIGHT_PER_WORKER):
                submit_next()
            while pending:
                (ref,), _ = ray.wait(list(pending), num_returns=1)
                index = pending.pop(ref)
                result = _result(ray, ref)
                submit_next()  # keep the workers fed before handing this one out
                yield index, result
        finally:
            for ref in pending:  # interrupted or failed: end what nobody will collect
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - cleanup must not hide what ended the run
                    pass


def check_reachable(address: str) -> None:
    """Refuse a `host:port` (or `ray://host:port`) address nothing listens at, at once: Ray
    itself retries for minutes. Other forms (`auto`, `local`) are left to Ray."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise InputError(f"--address {address}: no Ray cluster answers there "
                         f"({exc.strerror or exc}); start one with `ray start --head` or "
                         "leave out --address for a local one") from None


def _result(ray: Any, ref: Any) -> Any:
    """`ray.get`, with an error a user caused (a WalkerError in the task) raised as itself,
    so the CLI prints its one line; any other keeps Ray's remote traceback."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, WalkerError):
            raise cause from None
        raise
