"""What the control loop reads from the robot each cycle (`walker.runtime.loop` safety rules).

F/T frames with a NaN/inf value or beyond the sensor's range are dropped and counted, and the
last good frame of each handle stays; the ages of the newest F/T frames (the older handle) and
of the scan decide whether they are stale (`SafetyConfig.ft_stale_s`, `lidar_stale_s`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from walker.core.messages import LaserScan, Odometry, Wrench
from walker.runtime.loop_config import SafetyConfig
from walker.runtime.robot_io import RobotIO
from walker.runtime.run_stats import SafetyCounters


def _f32(x: float) -> float:
    return float(np.float32(x))


def as_published(scan: LaserScan) -> LaserScan:
    """The scan at float32, as `sensor_msgs/LaserScan` carries it (ranges, intensities, angles
    and range limits): the controller sees exactly what the run log keeps, so a replay
    reproduces the run bit for bit (SPEC 17.1). Float32 moves a range by at most 1 um at 20 m
    and an angle by at most 0.2 urad."""
    ranges = scan.ranges.astype(np.float32).astype(np.float64)
    intensities = (None if scan.intensities is None
                   else np.asarray(scan.intensities).astype(np.float32).astype(np.float64))
    return dataclasses.replace(scan, angle_min=_f32(scan.angle_min),
                               angle_increment=_f32(scan.angle_increment),
                               range_min=_f32(scan.range_min), range_max=_f32(scan.range_max),
                               ranges=ranges, intensities=intensities)


def frame_problem(w: Wrench, max_force: float, max_torque: float) -> str | None:
    """"nan", "over_range" or None (a usable frame)."""
    values = (*w.force_n, *w.torque_nm)
    if not all(math.isfinite(v) for v in values):
        return "nan"
    if any(abs(v) > max_force for v in w.force_n) or any(abs(v) > max_torque
                                                          for v in w.torque_nm):
        return "over_range"
    return None


@dataclass(frozen=True, slots=True)
class CycleInputs:
    """One cycle's sensor data and its health.

    Attributes:
        left, right: the last good frame of each handle (None: none yet).
        fresh: a new good frame arrived this cycle.
        ft_age_s: age of the older handle's last good frame, s (inf: none).
        ft_stale: the F/T frames are older than `ft_stale_s`.
        ft_stale_began: they became stale in this cycle.
        scan: the newest scan (None: none yet); lidar_age_s its age, s.
        lidar_stale: the scan is missing or older than `lidar_stale_s`.
        odom: the newest odometry (None: none yet).
    """

    left: Wrench | None
    right: Wrench | None
    fresh: bool
    ft_age_s: float
    ft_stale: bool
    ft_stale_began: bool
    scan: LaserScan | None
    lidar_age_s: float
    lidar_stale: bool
    odom: Odometry | None

    @property
    def newest_ft_stamp(self) -> float:
        """Stamp of the newer handle's last good frame, s (-inf: none)."""
        return max(self.left.stamp_s if self.left is not None else -math.inf,
                   self.right.stamp_s if self.right is not None else -math.inf)


class SensorIntake:
    """Reads the robot's sensors once per cycle and applies the frame rules, counting them."""

    def __init__(self, io: RobotIO, safety: SafetyConfig, counters: SafetyCounters) -> None:
        self._io = io
        self._safety = safety
        self._counters = counters
        self._good: list[Wrench | None] = [None, None]  # last good frame per handle
        self._seen = [math.nan, math.nan]  # stamp of the last frame looked at per handle
        self._ft_stale = False
        self._lidar_stale = False
        self._raw_scan: LaserScan | None = None  # the IO's newest scan, and as published:
        self._scan: LaserScan | None = None

    def read(self, now: float) -> CycleInputs:
        io, s, counters = self._io, self._safety, self._counters
        fresh = False
        for i, w in enumerate(io.read_wrenches()):
            if w is None or w.stamp_s == self._seen[i]:
                continue
            self._seen[i] = w.stamp_s
            problem = frame_problem(w, s.max_force_n, s.max_torque_nm)
            if problem == "nan":
                counters.ft_dropped_nan += 1
            elif problem == "over_range":
                counters.ft_dropped_over_range += 1
            else:
                self._good[i] = w
                fresh = True
        left, right = self._good
        ft_age = (now - min(left.stamp_s, right.stamp_s)
                  if left is not None and right is not None else math.inf)
        ft_stale = ft_age > s.ft_stale_s
        began = ft_stale and not self._ft_stale
        if began:
            counters.ft_stale_events += 1
            counters.safety_stops += 1
        self._ft_stale = ft_stale
        counters.ft_stale_cycles += ft_stale

        scan = io.read_scan()
        if scan is not None and scan is not self._raw_scan:
            self._raw_scan, self._scan = scan, as_published(scan)
        scan = self._scan if scan is not None else None
        lidar_age = now - scan.stamp_s if scan is not None else math.inf
        lidar_stale = lidar_age > s.lidar_stale_s
        if lidar_stale and not self._lidar_stale:
            counters.lidar_stale_events += 1
        self._lidar_stale = lidar_stale
        counters.lidar_stale_cycles += lidar_stale
        return CycleInputs(left, right, fresh, ft_age, ft_stale, began, scan, lidar_age,
                           lidar_stale, io.read_odometry())
