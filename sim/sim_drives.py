"""The drive controller's side of a simulated `RobotIO`: enable, command, device watchdog.

Both simulated robots (`SimClockIO` on simulated time, `SimIO` paced to the wall clock) keep
their command here. As on the real drives, the watchdog replaces a command older than its
timeout by zero while the drives are enabled (counted in `watchdog_trips` when it stopped a
motion), and a disabled drive holds zero.
"""

from __future__ import annotations

import math

from walker.core.messages import Command
from walker.errors import SimulationError
from walker.hardware.interfaces import SensorCounters

ZERO = Command(0.0, 0.0)


class SimDrives:
    """Enable state, the last command and its time, and the device-side watchdog."""

    def __init__(self) -> None:
        self.enabled = False
        self.watchdog_s = 0.0
        self.watchdog_trips = 0
        self._command = ZERO
        self._command_at = 0.0

    def enable(self, now: float) -> None:
        self._command, self._command_at = ZERO, now
        self.enabled = True

    def disable(self) -> None:
        self._command = ZERO
        self.enabled = False

    def send(self, command: Command, now: float) -> None:
        """A command from the loop; refused before `enable()` or when not finite."""
        if not self.enabled:
            raise SimulationError("simulated drives: command before enable()")
        if not (math.isfinite(command.u_mps) and math.isfinite(command.omega_radps)):
            raise SimulationError(f"simulated drives: non-finite command {command}")
        self._command, self._command_at = command, now

    @property
    def current(self) -> Command:
        """What the drives run: the last command, or zero (disabled, watchdog)."""
        return self._command if self.enabled else ZERO

    def expired(self, now: float) -> bool:
        """Apply the watchdog at `now`: True (and the command zero) while the drives are enabled
        and the last command is older than the timeout."""
        if not (self.enabled and self.watchdog_s > 0
                and now - self._command_at > self.watchdog_s + 1e-12):
            return False
        if self._command.u_mps or self._command.omega_radps:
            self.watchdog_trips += 1
        self._command = ZERO
        return True


class FrameCounts:
    """Sensor messages a simulated robot produced, as the drivers' health counters."""

    def __init__(self) -> None:
        self.ft = self.odometry = self.scans = 0

    def count(self, obs: object) -> None:
        """Count the messages of one `SimEnv.step()` observation."""
        self.ft += getattr(obs, "wrenches", None) is not None
        self.odometry += getattr(obs, "odometry", None) is not None
        self.scans += getattr(obs, "scan", None) is not None

    def counters(self) -> dict[str, SensorCounters]:
        return {"left_ft": SensorCounters(frames_ok=self.ft),
                "right_ft": SensorCounters(frames_ok=self.ft),
                "lidar": SensorCounters(frames_ok=self.scans)}
