"""The run log's fan-out: what each control cycle writes, off the real-time thread.

`LogThread` serialises and writes in a background thread, in call order (a full disk counts
errors and never stops the loop). `LogFanOut` decides per cycle what is new: the F/T pair, the
scan, the odometry, the simulator's ground truth, the controller's record and the command.
"""

from __future__ import annotations

import math
import queue
import threading
from typing import Any

from walker.core.messages import Command
from walker.core.record import ControllerRecord
from walker.runtime.intake import CycleInputs
from walker.runtime.robot_io import RobotIO, SupportsGroundTruth


class LogThread:
    """Writes run log calls in a background thread, in the order they were made."""

    def __init__(self, log: Any) -> None:
        self._log = log
        self._queue: queue.SimpleQueue[tuple[str, tuple[Any, ...]] | None] = queue.SimpleQueue()
        self.errors = 0
        self.first_error: str | None = None
        self._thread = threading.Thread(target=self._run, name="walker-runlog", daemon=True)
        self._thread.start()

    def put(self, method: str, *args: Any) -> None:
        self._queue.put((method, args))

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            method, args = item
            try:
                getattr(self._log, method)(*args)
            except Exception as exc:  # noqa: BLE001 - a full disk must not stop the robot loop
                self.errors += 1
                if self.first_error is None:
                    self.first_error = f"{type(exc).__name__}: {exc}"

    def close(self, timeout_s: float = 30.0) -> None:
        """Write what is queued, then close the log."""
        self._queue.put(None)
        self._thread.join(timeout=timeout_s)
        self._log.close()


class LogFanOut:
    """Writes each new message of a cycle once (frames, scans and odometry by their stamps)."""

    def __init__(self, writer: LogThread, io: RobotIO) -> None:
        self._writer = writer
        self._truth = io.ground_truth if isinstance(io, SupportsGroundTruth) else None
        self._ft = -math.inf
        self._scan = math.nan
        self._odom = -math.inf
        self._truth_stamp = -math.inf

    def cycle(self, k: int, start: float, inputs: CycleInputs, rec: ControllerRecord | None,
              gate: str | None, cmd: Command) -> None:
        put = self._writer.put
        left, right, scan, odom = inputs.left, inputs.right, inputs.scan, inputs.odom
        newest = inputs.newest_ft_stamp
        if inputs.fresh and left is not None and right is not None and newest > self._ft:
            put("wrenches", newest, left, right)
            self._ft = newest
        if scan is not None and scan.stamp_s != self._scan:
            put("scan", scan)
            self._scan = scan.stamp_s
        if odom is not None and odom.stamp_s > self._odom:
            put("odometry", odom)
            self._odom = odom.stamp_s
        if self._truth is not None:
            truth = self._truth()
            if truth is not None and truth[0] > self._truth_stamp:
                put("ground_truth", *truth)
                self._truth_stamp = truth[0]
        if rec is not None:
            put("record", rec, {"gate": gate, "cycle": k})
        put("command", start, cmd)
