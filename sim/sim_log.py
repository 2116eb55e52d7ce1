"""`walker sim --log`: a simulated run written as the same MCAP run log as `walker run --log`.

Topics (walker.runlog): both handle wrenches, encoder odometry, the scan, the command, the
ground-truth pose and the controller record, so the run opens in Foxglove and `walker identify`
reads it like a bag from the robot.
"""

from __future__ import annotations

from pathlib import Path

from walker.runlog import RunLog
from walker.sim.harness import Tick


class SimLogger:
    """Writes every control tick of a `SimRun` into a run log (a new bag folder)."""

    def __init__(self, directory: Path) -> None:
        self.log = RunLog(directory)

    def tick(self, tick: Tick) -> None:
        log = self.log
        log.wrenches(tick.t_s, tick.left, tick.right)
        log.odometry(tick.odometry)
        if tick.new_scan and tick.scan is not None:
            log.scan(tick.scan)
        log.command(tick.t_s, tick.record.command)
        truth = tick.truth
        log.ground_truth(tick.t_s, truth.pose, truth.v_mps, truth.omega_radps)
        log.record(tick.record, {"user_force_n": tick.hands.force_n,
                                 "user_torque_nm": tick.hands.torque_nm})

    def close(self) -> None:
        self.log.close()
