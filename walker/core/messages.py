"""Sensor and command messages exchanged by the controller (SPEC 1).

Field names follow the ROS messages they stand for (`geometry_msgs/WrenchStamped`,
`sensor_msgs/LaserScan`, `nav_msgs/Odometry`, `geometry_msgs/Twist`) so bags map onto them
one to one. Units are SI; frames as in CONTRACTS.md (x forward, y left, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from walker.errors import InputError

WRENCH_AXES: tuple[str, ...] = ("fx", "fy", "fz", "tx", "ty", "tz")
"""The six axis names of a `Wrench`, in the order of `(*force_n, *torque_nm)`. Configuration
and robot profiles name the push and grip axes by these (SPEC 2 "axis mapping is
configuration")."""


@dataclass(frozen=True)
class Wrench:
    """One stamped 6-axis reading of a handle F/T sensor, in the sensor's own frame.

    Attributes:
        stamp_s: time of the reading, seconds.
        force_n: (fx, fy, fz) in N.
        torque_nm: (tx, ty, tz) in N·m.
    """

    stamp_s: float
    force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def axis(self, name: str) -> float:
        """Value of one axis by name: 'fx', 'fy', 'fz', 'tx', 'ty' or 'tz'."""
        try:
            group, idx = name[0], "xyz".index(name[1])
        except (IndexError, ValueError):
            raise InputError(
                f"unknown wrench axis {name!r}; expected one of fx fy fz tx ty tz") from None
        if group == "f":
            return self.force_n[idx]
        if group == "t":
            return self.torque_nm[idx]
        raise InputError(f"unknown wrench axis {name!r}; expected one of fx fy fz tx ty tz")

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (*self.force_n, *self.torque_nm))


_FLOAT32_RATIO_TOL = 1e-6
"""Relative slack on (angle_max - angle_min) / angle_increment when counting beams: the angle
fields of `sensor_msgs/LaserScan` are float32 (about 6e-8 relative each) and producers such as
pointcloud_to_laserscan divide them in float32."""


@dataclass(frozen=True)
class LaserScan:
    """A planar lidar scan with the fields of `sensor_msgs/LaserScan`.

    Beam i points at `angle_min + i * angle_increment` (rad, lidar frame, counter-clockwise).
    `ranges` holds metres with the REP 117 meanings (`walker.core.scan_validity`): `inf` (or a value
    at range_max) is no return within range (free along the beam), `-inf` (or a value below
    range_min) an object too close to measure, NaN an invalid reading.
    """

    stamp_s: float
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: NDArray[np.float64] = field(repr=False)
    intensities: NDArray[np.float64] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        r = np.asarray(self.ranges, dtype=np.float64)
        if r.ndim != 1 or r.size == 0:
            raise InputError(f"scan ranges must be a non-empty 1-D array, got shape {r.shape}")
        if not math.isfinite(self.angle_min):
            raise InputError(f"scan angle_min must be finite, got {self.angle_min}")
        if not (math.isfinite(self.angle_increment) and self.angle_increment > 0):
            raise InputError(f"scan angle_increment must be > 0, got {self.angle_increment}")
        if not (0 <= self.range_min < self.range_max):
            raise InputError(
                f"scan needs 0 <= range_min < range_max, got {self.range_min}, {self.range_max}"
            )
        negative = np.isfinite(r) & (r < 0)
        if negative.any():
            i = int(np.flatnonzero(negative)[0])
            raise InputError(f"scan range {i} is negative ({r[i]}); REP 117 uses -inf for too "
                             "close, inf for no return and NaN for an invalid reading")
        if self.intensities is not None:
            inten = np.asarray(self.intensities, dtype=np.float64)
            if inten.shape != r.shape:
                raise InputError(
                    f"scan has {r.size} ranges but {inten.size} intensities; lengths must match"
                )
            object.__setattr__(self, "intensities", inten)
        object.__setattr__(self, "ranges", r)

    @classmethod
    def from_ros(
        cls,
        stamp_s: float,
        angle_min: float,
        angle_max: float,
        angle_increment: float,
        range_min: float,
        range_max: float,
        ranges: ArrayLike,
        intensities: ArrayLike | None = None,
    ) -> LaserScan:
        """Build from all `sensor_msgs/LaserScan` fields, checking the beam count (SPEC 12.2).

        Beam i of the message points at `angle_min + i * angle_increment`; `angle_max` only
        checks the count. Two counts are accepted: the inclusive one,
        `round((angle_max - angle_min) / angle_increment) + 1` (drivers, walker's own scans),
        and `ceil((angle_max - angle_min) / angle_increment)`, which `pointcloud_to_laserscan`
        publishes (its last beam stops short of angle_max).

        A reversed scan (`angle_increment < 0`, angle_min > angle_max) is turned into walker's
        increasing-angle convention: the ranges and intensities are reversed and angle_min
        becomes the last beam's angle, so the same physical scan gives the same `LaserScan`.

        Ranges keep the REP 117 meanings; `-inf` (too close), NaN (invalid) and readings below
        range_min stay as they are. A reading at or above range_max is "no return" (Stage reports
        a beam that hits nothing as range_max, `laser_geometry` drops such readings, and
        `walker.core.scan_validity` reads them so) and becomes `+inf`, so no consumer can take
        the range_max sentinel for an obstacle.

        Args:
            stamp_s: time of the scan, s.
            angle_min, angle_max, angle_increment: rad, lidar frame, counter-clockwise.
            range_min, range_max: m.
            ranges: m, shape (n,).
            intensities: shape (n,) or None.

        Raises:
            InputError: a non-finite or zero increment, an increment whose sign disagrees with
                angle_max - angle_min, or a beam count that is neither of the two above (the
                message names both).
        """
        if not (math.isfinite(angle_min) and math.isfinite(angle_max)
                and math.isfinite(angle_increment) and angle_increment != 0):
            raise InputError(
                f"scan angle_min/angle_max must be finite and angle_increment finite and "
                f"non-zero, got {angle_min}, {angle_max}, {angle_increment}"
            )
        span = angle_max - angle_min
        if span != 0 and (span > 0) != (angle_increment > 0):
            raise InputError(
                f"scan angle_min {angle_min} .. angle_max {angle_max} runs against "
                f"angle_increment {angle_increment}; a scan from angle_min to angle_max needs an "
                f"increment of the sign of angle_max - angle_min"
            )
        r = np.array(ranges, dtype=np.float64)
        inten = None if intensities is None else np.array(intensities, dtype=np.float64)
        n = int(r.size)
        ratio = span / angle_increment
        inclusive = int(round(ratio)) + 1
        # The message's angles are float32 and pointcloud_to_laserscan divides in float32, so a
        # span of exactly k increments can come out a hair above k: allow that rounding.
        ceil_count = int(math.ceil(ratio - _FLOAT32_RATIO_TOL * max(1.0, abs(ratio))))
        if n not in (inclusive, ceil_count):
            ceil_text = ("" if ceil_count == inclusive else
                         f" or {ceil_count} (ceil((angle_max - angle_min) / angle_increment), "
                         f"as pointcloud_to_laserscan counts)")
            raise InputError(
                f"scan has {n} ranges but angle_min..angle_max at angle_increment gives "
                f"{inclusive} beams (round((angle_max - angle_min) / angle_increment) + 1)"
                f"{ceil_text}"
            )
        if angle_increment < 0:
            # Walker's beams go counter-clockwise: start from the message's last beam.
            angle_min = angle_min + angle_increment * (n - 1)
            angle_increment = -angle_increment
            r = r[::-1].copy()
            if inten is not None:
                inten = inten[::-1].copy()
        r[r >= range_max] = np.inf
        return cls(stamp_s, angle_min, angle_increment, range_min, range_max, r, inten)

    @property
    def n_beams(self) -> int:
        return int(self.ranges.size)

    @property
    def angles(self) -> NDArray[np.float64]:
        return self.angle_min + self.angle_increment * np.arange(self.n_beams)

    @property
    def angle_max(self) -> float:
        return self.angle_min + self.angle_increment * (self.n_beams - 1)


@dataclass(frozen=True)
class Odometry:
    """Robot velocity (and optionally pose) from the wheel encoders, robot frame.

    Attributes:
        stamp_s: time, seconds.
        v_mps: forward speed, m/s.
        omega_radps: yaw rate, rad/s (positive turns left).
        x_m, y_m, yaw_rad: integrated pose in the odometry frame.
    """

    stamp_s: float
    v_mps: float = 0.0
    omega_radps: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Command:
    """Base velocity command (`geometry_msgs/Twist` linear.x, angular.z)."""

    u_mps: float
    omega_radps: float


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in a map frame: position in metres, heading in radians."""

    x_m: float
    y_m: float
    yaw_rad: float
