"""Differential-drive odometry from the rear-wheel encoders, and its inverse (SPEC 1, SPEC 11).

The i-Walk drives its two rear wheels; the front casters are passive. With wheel radius r and
track b (distance between the rear wheel contact points), wheel rates w_l, w_r (rad/s) give

    v     = r (w_l + w_r) / 2          (m/s, robot x forward)
    omega = r (w_r - w_l) / b          (rad/s, positive turns left)

and the inverse `w_l = (v - omega b / 2) / r`, `w_r = (v + omega b / 2) / r`.

Encoders count in fixed-width registers (32-bit on the RoboClaw and in CiA 402 object 0x6064)
that wrap; `EncoderUnwrapper` turns raw register values into a continuous count, assuming less
than half a register turn between two reads (true by many orders of magnitude at 100 Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from walker.errors import ConfigError, InputError
from walker.hardware.interfaces import EncoderReading
from walker.messages import Command, Odometry


@dataclass(frozen=True)
class WheelGeometry:
    """Geometry of the driven rear axle.

    Attributes:
        wheel_radius_m: rolling radius of each rear wheel, m.
        track_m: distance between the two rear wheels' contact points, m.
    """

    wheel_radius_m: float
    track_m: float

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "track_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"wheels.{name} must be a positive number, got {value!r}")


def wheels_to_twist(left_radps: float, right_radps: float,
                    geometry: WheelGeometry) -> tuple[float, float]:
    """Robot velocity from wheel rates.

    Args:
        left_radps, right_radps: wheel rates, rad/s, positive rolling forward.
        geometry: the rear axle.

    Returns:
        (v, omega): forward speed in m/s and yaw rate in rad/s (positive left).
    """
    r = geometry.wheel_radius_m
    return r * (left_radps + right_radps) / 2.0, r * (right_radps - left_radps) / geometry.track_m


def twist_to_wheels(v_mps: float, omega_radps: float, geometry: WheelGeometry,
                    max_wheel_radps: float | None = None) -> tuple[float, float]:
    """Wheel rates that realise a robot velocity (the inverse of `wheels_to_twist`).

    Args:
        v_mps: forward speed, m/s.
        omega_radps: yaw rate, rad/s, positive left.
        geometry: the rear axle.
        max_wheel_radps: if given, both rates are scaled down by the same factor so the faster
            wheel stays within it; the path curvature v/omega is kept (a uniform slow-down is
            safer for a walking user than a changed direction).

    Returns:
        (left_radps, right_radps).
    """
    if not (math.isfinite(v_mps) and math.isfinite(omega_radps)):
        raise InputError(f"velocity command must be finite, got v={v_mps}, omega={omega_radps}")
    half = omega_radps * geometry.track_m / 2.0
    left = (v_mps - half) / geometry.wheel_radius_m
    right = (v_mps + half) / geometry.wheel_radius_m
    if max_wheel_radps is not None:
        if not max_wheel_radps > 0:
            raise InputError(f"max_wheel_radps must be > 0, got {max_wheel_radps}")
        peak = max(abs(left), abs(right))
        if peak > max_wheel_radps:
            scale = max_wheel_radps / peak
            left, right = left * scale, right * scale
    return left, right


def command_to_wheels(command: Command, geometry: WheelGeometry,
                      max_wheel_radps: float | None = None) -> tuple[float, float]:
    """Wheel rates (rad/s) for a controller `Command`; see `twist_to_wheels`."""
    return twist_to_wheels(command.u_mps, command.omega_radps, geometry, max_wheel_radps)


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

    def __init__(self, geometry: WheelGeometry) -> None:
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
        r = self.geometry.wheel_radius_m
        d_left = (reading.left_rad - last.left_rad) * r
        d_right = (reading.right_rad - last.right_rad) * r
        ds = (d_left + d_right) / 2.0
        dyaw = (d_right - d_left) / self.geometry.track_m
        mid = self._odom.yaw_rad + dyaw / 2.0
        yaw = math.remainder(self._odom.yaw_rad + dyaw, math.tau)
        self._odom = Odometry(
            stamp_s=reading.stamp_s, v_mps=ds / dt, omega_radps=dyaw / dt,
            x_m=self._odom.x_m + ds * math.cos(mid), y_m=self._odom.y_m + ds * math.sin(mid),
            yaw_rad=yaw,
        )
        self._last = reading
        return self._odom
