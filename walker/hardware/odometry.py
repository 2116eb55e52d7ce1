"""Wheel odometry from the rear-wheel encoders, and wheel rates for commands (SPEC 1, SPEC 11).

The kinematics (twist <-> wheel rates, and the one saturation rule that keeps the curvature)
are `walker.core.kinematics.DiffDrive`; `WheelGeometry` is that class under the name the drivers
use, and `wheels_to_twist`, `twist_to_wheels` and `command_to_wheels` call it.

Encoders count in fixed-width registers (32-bit on the RoboClaw and in CiA 402 object 0x6064)
that wrap; `EncoderUnwrapper` turns raw register values into a continuous count, assuming less
than half a register turn between two reads (true by many orders of magnitude at 100 Hz).
"""

from __future__ import annotations

import math

from walker.core.kinematics import DiffDrive
from walker.core.messages import Command, Odometry
from walker.errors import InputError
from walker.hardware.interfaces import EncoderReading

WheelGeometry = DiffDrive
"""The driven rear axle (wheel radius, track): `walker.core.kinematics.DiffDrive`."""


def wheels_to_twist(left_radps: float, right_radps: float,
                    geometry: DiffDrive) -> tuple[float, float]:
    """(v, omega) in m/s and rad/s from wheel rates in rad/s: `DiffDrive.twist`."""
    return geometry.twist(left_radps, right_radps)


def twist_to_wheels(v_mps: float, omega_radps: float, geometry: DiffDrive,
                    max_wheel_radps: float | None = None) -> tuple[float, float]:
    """(left, right) wheel rates in rad/s for a twist: `DiffDrive.wheel_speeds` (with a limit,
    both wheels are scaled by one factor, keeping the curvature)."""
    return geometry.wheel_speeds(v_mps, omega_radps, max_wheel_radps)


def command_to_wheels(command: Command, geometry: DiffDrive,
                      max_wheel_radps: float | None = None) -> tuple[float, float]:
    """Wheel rates (rad/s) for a controller `Command`; see `DiffDrive.wheel_speeds`."""
    return geometry.wheel_speeds(command.u_mps, command.omega_radps, max_wheel_radps)


class EncoderUnwrapper:
    """Continuous count from a wrapping fixed-width encoder register.

    Args:
        bits: register width (32 for RoboClaw counters and CiA 402 0x6064).
    """

    def __init__(self, bits: int = 32) -> None:
        if not (isinstance(bits, int) and 2 <= bits <= 64):
            raise InputError(f"encoder width must be an integer in 2..64 bits, got {bits!r}")
        self._modulus = 1 << bits
        self._last: int | None = None
        self._count = 0

    def reset(self) -> None:
        """Forget the history; the next raw value starts the continuous count."""
        self._last = None
        self._count = 0

    def update(self, raw: int) -> int:
        """Feed one raw register value (signed or unsigned), get the continuous count.

        The first value is returned as read (interpreted as signed), so a drive that already
        counted keeps its absolute position.
        """
        raw %= self._modulus
        if self._last is None:
            half = self._modulus // 2
            self._count = raw - self._modulus if raw >= half else raw
        else:
            delta = (raw - self._last) % self._modulus
            if delta >= self._modulus // 2:  # the shorter way round is backwards
                delta -= self._modulus
            self._count += delta
        self._last = raw
        return self._count


class WheelOdometry:
    """Integrates encoder readings into robot velocity and pose (SPEC 1 "encoders -> odometry").

    Velocities are finite differences over consecutive readings; the pose uses the midpoint
    heading of each step, exact for straight segments and second order in the turned angle.
    A reading with the same or an older stamp than the previous one (a drive that has not sent
    a new sample yet) returns the previous estimate unchanged.

    Args:
        geometry: the rear axle.
    """

    def __init__(self, geometry: DiffDrive) -> None:
        self.geometry = geometry
        self.reset()

    def reset(self, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0) -> None:
        """Forget the last reading and restart the pose at (x, y, yaw) (m, m, rad)."""
        self._last: EncoderReading | None = None
        self._odom = Odometry(stamp_s=0.0, x_m=x_m, y_m=y_m, yaw_rad=yaw_rad)

    def update(self, reading: EncoderReading) -> Odometry:
        """Advance with one encoder reading and return the odometry at its stamp."""
        last = self._last
        if last is None:
            self._last = reading
            self._odom = Odometry(stamp_s=reading.stamp_s, x_m=self._odom.x_m,
                                  y_m=self._odom.y_m, yaw_rad=self._odom.yaw_rad)
            return self._odom
        dt = reading.stamp_s - last.stamp_s
        if dt <= 0:
            return self._odom
        ds, dyaw = self.geometry.twist(reading.left_rad - last.left_rad,
                                       reading.right_rad - last.right_rad)
        mid = self._odom.yaw_rad + dyaw / 2.0
        yaw = math.remainder(self._odom.yaw_rad + dyaw, math.tau)
        self._odom = Odometry(
            stamp_s=reading.stamp_s, v_mps=ds / dt, omega_radps=dyaw / dt,
            x_m=self._odom.x_m + ds * math.cos(mid), y_m=self._odom.y_m + ds * math.sin(mid),
            yaw_rad=yaw,
        )
        self._last = reading
        return self._odom
