"""The safety layer every command passes, whichever controller made it (SPEC 12, SPEC 16).

Three parts, in this order:

* the scan's validity and the blind monitor (SPEC 12.2): a lidar that sees too little counts as
  blind, and no forward motion is allowed until it has seen well for `blind_clear_s`;
* the motion shield (SPEC 12.1): the commanded path is checked against the scan's points and
  its unseen space, and the speed scaled so the robot stops short of contact;
* the base's one command limiter (SPEC 9): speed limits, then acceleration on speeding up only.

The i-Walk `Controller` runs it inside its own step; a plugged controller
(`walker.control.shielded.Shielded`) runs through the same object, so no controller can
command past it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from walker.core.config import WalkerConfig
from walker.core.grid import SURFACE_NUDGE_M, scan_endpoints_of
from walker.core.limits import CommandLimiter
from walker.core.messages import Command, LaserScan, Odometry
from walker.core.scan_validity import BlindMonitor, ScanQuality, assess_scan
from walker.core.shield import MotionShield, ShieldResult


@dataclass(frozen=True)
class SeenScan:
    """One scan as the safety layer took it.

    Attributes:
        quality: its validity (REP 117 classes, forward-sector fractions).
        blind: the lidar counts as blind after it.
        points_m: its returns outside the footprint, robot frame (n, 2).
    """

    quality: ScanQuality
    blind: bool
    points_m: NDArray[np.float64]


class SafetyLayer:
    """Blind monitor, motion shield and limiter for one controller (module doc)."""

    def __init__(self, config: WalkerConfig) -> None:
        self.config = config
        self.shield = MotionShield(config.shield, config.grid, config.limits.u_max_mps,
                                   config.shared.backward_speed_limit_mps,
                                   config.shared.turn_in_place_speed_mps)
        self.blind = BlindMonitor(config.shield)
        self.limiter = CommandLimiter(config.limits)
        self._shield_range = self.shield.scan_range_m

    def reset(self) -> None:
        self.shield.reset()
        self.blind.reset()
        self.limiter.reset()

    def see(self, scan: LaserScan, odometry: Odometry,
            static_points_m: NDArray[np.float64] | None = None) -> SeenScan:
        """Take a new scan: its validity, the blind verdict and the shield's points."""
        cfg = self.config
        quality = assess_scan(scan, cfg.grid, cfg.shield)
        blind = self.blind.update(quality, scan.stamp_s)
        # Returns inside the footprint are left out: they make the lidar blind, and the grid
        # keeps the footprint free anyway.
        points = scan_endpoints_of(scan, cfg.grid, quality.returns, nudge_m=SURFACE_NUDGE_M)
        # The shield needs only the returns near enough to matter within one horizon.
        near = (scan.ranges <= self._shield_range)[quality.returns]
        self.shield.update_scan(points[near], scan, quality, odometry, static_points_m)
        return SeenScan(quality, blind, points)

    def limit(self, requested: Command, odometry: Odometry, dt: float | None,
              narrow: bool = False) -> tuple[ShieldResult, Command]:
        """The shield's verdict on a requested command, and the command after the limits.

        `dt = None`: a single planning cycle (`walker plan`): no acceleration limit and no
        backing budget.
        """
        shielded = self.shield.limit(requested, odometry, dt or 0.0, self.blind.blind,
                                     narrow=narrow)
        return shielded, self.limiter.limit(shielded.command, dt)
