"""What the real-time loop needs from a robot, real or simulated (SPEC 1 data flow, SPEC 11).

`RobotIO` is the one interface `walker.runtime.loop.ControlLoop` drives: the hardware
implementation (`walker.runtime.hardware_io.HardwareIO`, the device drivers of
`walker.hardware` behind a robot profile) and the simulated one
(`walker.sim.realtime_io.SimIO`, the PyBullet layer in real time) both satisfy it, so the same
loop, safety rules and run log serve both.

Conventions:

- Every stamp is `time.monotonic()` seconds on this computer, taken when the sample arrived
  (the lidar's is its measurement time mapped onto that clock, never later than its arrival).
  The loop judges staleness from these stamps.
- Reads never block and return the newest sample, or None before the first one.
- A device that is lost or faulted raises `walker.errors.HardwareError` (or reports itself
  through `fault()`); the loop then stops the robot and exits with code 3.
- Handle wrenches come out in the canonical handle frame the controller is configured for:
  push on `fz` (positive forward), grip on `fy` (positive when held), whatever the mounting of
  each sensor (the robot profile's axis mapping, applied by the IO).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.hardware.interfaces import SensorCounters


@runtime_checkable
class RobotIO(Protocol):
    """A robot the control loop can run."""

    def open(self) -> None:
        """Connect every device and check that it answers; motors stay disabled.

        Raises:
            HardwareError: a device cannot be opened or does not answer.
        """

    def close(self) -> None:
        """Release every device (motors off); safe to call twice."""

    def read_wrenches(self) -> tuple[Wrench | None, Wrench | None]:
        """Newest (left, right) handle wrenches, canonical handle frame, N and N·m."""

    def read_scan(self) -> LaserScan | None:
        """Newest lidar scan (lidar frame, m)."""

    def read_odometry(self) -> Odometry | None:
        """Newest wheel odometry (robot frame, m/s and rad/s; pose in the odometry frame)."""

    def send_command(self, command: Command) -> None:
        """Send a base velocity command (m/s, rad/s); also feeds the device watchdog.

        Raises:
            HardwareError: the drives are not enabled, faulted or unreachable.
        """

    def enable(self) -> None:
        """Power the drives with zero speed."""

    def disable(self) -> None:
        """Command zero speed and remove drive power."""

    def fault(self) -> str | None:
        """The active fault (drive error, lost link), or None."""

    def set_watchdog(self, timeout_s: float) -> None:
        """Make the drives stop on their own when commands stop for `timeout_s` s."""

    def counters(self) -> dict[str, SensorCounters]:
        """Health counters of the streaming sensors, by device name."""


@runtime_checkable
class SupportsGroundTruth(Protocol):
    """A simulated robot that knows its true pose (logged to `/ground_truth/odom`)."""

    def ground_truth(self) -> tuple[float, Pose2D, float, float] | None:
        """(stamp_s, pose in the map frame, v m/s, omega rad/s) of the newest sample, or None."""
