"""Differential-drive kinematics of the rollator's rear axle (SPEC 1, SPEC 11, SPEC 12.1).

The i-Walk drives its two rear wheels; the front casters are passive (SPEC 11). With wheel
radius r and track b (distance between the rear wheels' contact points), wheel rates w_l, w_r
(rad/s, positive rolling forward) and the robot's twist (u forward in m/s, omega in rad/s,
positive turning left) are related by

    u     = r (w_l + w_r) / 2            w_l = (u - omega b / 2) / r
    omega = r (w_r - w_l) / b            w_r = (u + omega b / 2) / r

The relation is linear, so the same formulas turn wheel angle increments (rad) into the
distance travelled and the heading change of the step (SPEC 1 "encoders -> odometry").

Saturation, the one rule: when a wheel would exceed the drives' speed limit, both wheels are
scaled down by the same factor, so the faster one runs at the limit and the ratio u / omega,
i.e. the path's curvature, is kept. Clipping each wheel on its own would change the arc: the
motion shield (SPEC 12.1) checks the arc of the command it lets through, and scaling a command
keeps its arc, so the arc it checked is the arc the base drives; a uniform slow-down is also
safer for a walking user than a changed direction. A wheel at exactly the limit is left as is.

Every place that converts between the twist and wheel rates uses `DiffDrive`: the hardware
drives and odometry (`walker.hardware.odometry`, `walker.runtime.hardware_io`), the simulated
rollator's drive and encoders (`walker.sim.rollator`, `walker.sim.sensors`) and JointState
demonstrations (`walker.learn.recordings`). Standard library and numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from walker.errors import ConfigError, InputError

Rate = TypeVar("Rate", float, np.ndarray)


@dataclass(frozen=True)
class DiffDrive:
    """The driven rear axle: wheel radius and track.

    Attributes:
        wheel_radius_m: rolling radius r of each driven wheel, m.
        track_m: distance b between the two driven wheels' contact points, m.
    """

    wheel_radius_m: float
    track_m: float

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "track_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"wheels.{name} must be a positive number, got {value!r}")

    def twist(self, left: Rate, right: Rate) -> tuple[Rate, Rate]:
        """(u, omega) from wheel rates; works element-wise on numpy arrays too.

        Args:
            left, right: wheel rates in rad/s, positive rolling forward (or wheel angle
                increments in rad: the result is then the distance in m and the heading change
                in rad of the step).

        Returns:
            (u, omega): forward speed in m/s and yaw rate in rad/s (positive left).
        """
        r = self.wheel_radius_m
        return r * (left + right) / 2.0, r * (right - left) / self.track_m

    def wheel_speeds(self, u_mps: float, omega_radps: float,
                     max_wheel_radps: float | None = None) -> tuple[float, float]:
        """Wheel rates that realise a twist (the inverse of `twist`), optionally saturated.

        Args:
            u_mps: forward speed, m/s.
            omega_radps: yaw rate, rad/s, positive left.
            max_wheel_radps: the drives' wheel speed limit; with it, the rates go through
                `saturate` (the curvature is kept).

        Returns:
            (left_radps, right_radps).

        Raises:
            InputError: a non-finite twist, or a limit that is not > 0.
        """
        if not (math.isfinite(u_mps) and math.isfinite(omega_radps)):
            raise InputError(
                f"velocity command must be finite, got u={u_mps}, omega={omega_radps}")
        half = omega_radps * self.track_m / 2.0
        left = (u_mps - half) / self.wheel_radius_m
        right = (u_mps + half) / self.wheel_radius_m
        if max_wheel_radps is None:
            return left, right
        return saturate(left, right, max_wheel_radps)


def saturate(left_radps: float, right_radps: float,
             max_wheel_radps: float) -> tuple[float, float]:
    """Scale both wheel rates by one factor so that neither exceeds the limit (module docstring).

    The faster wheel ends exactly at the limit (same sign), the other keeps its ratio to it;
    rates within the limit, one at exactly the limit included, are returned unchanged.

    Raises:
        InputError: the limit is not > 0.
    """
    if not max_wheel_radps > 0:
        raise InputError(f"max_wheel_radps must be > 0, got {max_wheel_radps}")
    peak = max(abs(left_radps), abs(right_radps))
    if peak <= max_wheel_radps:
        return left_radps, right_radps
    scale = max_wheel_radps / peak
    if abs(left_radps) >= abs(right_radps):
        return math.copysign(max_wheel_radps, left_radps), right_radps * scale
    return left_radps * scale, math.copysign(max_wheel_radps, right_radps)
