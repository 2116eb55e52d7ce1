"""The run log's fan-out: what each control cycle writes, off the real-time thread.

`LogThread` serialises and writes in a background thread, in call order (a full disk counts
errors and never stops the loop). `LogFanOut` decides per cycle what is new: the F/T pair, the
scan, the odometry, the simulator's ground truth, the controller's record, the paths of its
plan when it planned (`paths`, for viewers: SPEC 17.2) and the command.
"""

from __future__ import annotations

import math
import queue
import threading
from typing import Any

from walker.io.runlog import wrench_row
from walker.runtime.cycle import CycleOutcome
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

    def accepts(self, method: str) -> bool:
        """Whether the log has `method` (a stand-in log may lack the optional ones)."""
        return callable(getattr(self._log, method, None))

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


def stepped_on(out: CycleOutcome) -> dict[str, Any]:
    """What the controller was stepped on, exact (JSON keeps every float64 digit), so a replay
    steps it on the same (SPEC 17.1): both F/T frames `[stamp, fx, fy, fz, tx, ty, tz]` (the
    log's wrench topics carry a pair at one stamp), the scan's stamp (its message is in the
    log), the odometry `[stamp, v, omega, x, y, yaw]` and the map pose (null: none)."""
    inputs, pose = out.inputs, out.map_pose
    return {
        "left": wrench_row(inputs.left) if inputs.left is not None else None,
        "right": wrench_row(inputs.right) if inputs.right is not None else None,
        "scan": inputs.scan.stamp_s if inputs.scan is not None else None,
        # The odometry whole: its yaw does not survive a quaternion bit for bit.
        "odom": ([odom.stamp_s, odom.v_mps, odom.omega_radps, odom.x_m, odom.y_m, odom.yaw_rad]
                 if (odom := inputs.odom) is not None else None),
        "map_pose": [pose.x_m, pose.y_m, pose.yaw_rad] if pose is not None else None,
    }


PATHS_PERIOD_S = 0.1
"""The planner's paths are written at most this often (and whenever the state or the selected
cluster changes): 10 Hz is plenty to watch, and building the markers is the log's dearest
message (about 1.4 ms each)."""


class LogFanOut:
    """Writes each new message of a cycle once (frames, scans and odometry by their stamps)."""

    def __init__(self, writer: LogThread, io: RobotIO) -> None:
        self._writer = writer
        self._truth = io.ground_truth if isinstance(io, SupportsGroundTruth) else None
        self._ft = -math.inf
        self._scan = math.nan
        self._odom = -math.inf
        self._truth_stamp = -math.inf
        self._seq = 0  # cycles run (k counts deadlines, and skips those an overrun missed)
        self._paths = writer.accepts("paths")
        self._paths_at = -math.inf
        self._paths_key: tuple[Any, ...] | None = None

    def _paths_due(self, rec: Any) -> bool:
        key = (rec.state, rec.selected)
        if rec.stamp_s - self._paths_at < PATHS_PERIOD_S and key == self._paths_key:
            return False
        self._paths_at, self._paths_key = rec.stamp_s, key
        return True

    def cycle(self, k: int, start: float, dt: float, out: CycleOutcome) -> None:
        put = self._writer.put
        inputs, rec, gate, cmd = out.inputs, out.record, out.gate, out.command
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
            put("record", rec, {"gate": gate, "cycle": k, "seq": self._seq, "dt": dt,
                                "in": stepped_on(out)})
            if self._paths and rec.planned and self._paths_due(rec):
                put("paths", rec)
        put("command", start, cmd)
        self._seq += 1
