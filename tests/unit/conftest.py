"""Helpers for driving the controller with real (cast) scans and gripped handles."""

from __future__ import annotations

import numpy as np
import pytest

from walker.core.config import WalkerConfig
from walker.core.controller import Controller
from walker.core.messages import Odometry, Pose2D, Wrench
from walker.world.maps import OccupancyMap
from walker.world.raycast import cast_scan, lidar_pose_in_map

GRIP_N = 4.0  # grip load on the sensor Y axis while the hand holds the handle


def box_map(walls, size_m=20.0, res=0.05):
    """A square map centred on the origin with axis-aligned wall rectangles (x0, y0, x1, y1)."""
    n = int(round(size_m / res))
    occ = np.zeros((n, n), dtype=bool)
    half = size_m / 2
    for x0, y0, x1, y1 in walls:
        c0, c1 = int(round((x0 + half) / res)), int(round((x1 + half) / res))
        r0, r1 = int(round((y0 + half) / res)), int(round((y1 + half) / res))
        occ[r0:r1, c0:c1] = True
    return OccupancyMap(occ, np.zeros_like(occ), res, Pose2D(-half, -half, 0.0))


class Driver:
    """Feeds a controller gripped handles and scans cast at a fixed pose."""

    def __init__(self, occ_map, pose, config=None, controller=None):
        self.config = config or WalkerConfig()
        self.controller = controller or Controller(self.config)
        self.map = occ_map
        self.pose = pose
        self.t = 0.0
        self.scan_period = 1.0 / self.config.lidar.rate_hz
        self.next_scan = 0.0
        self.scan = None
        rest = [Wrench(0.0)] * 40
        self.controller.tare(rest, rest)

    def step(self, push_left=0.0, push_right=0.0, dt=0.01, grip=True):
        if self.map is not None and self.t >= self.next_scan - 1e-9:
            lidar = lidar_pose_in_map(self.pose, self.config.grid)
            self.scan = cast_scan(self.map, lidar, self.config.lidar, stamp_s=self.t)
            self.next_scan += self.scan_period
        g = GRIP_N if grip else 0.0
        left = Wrench(self.t, (0.0, g, push_left), (0.0, 0.0, 0.0))
        right = Wrench(self.t, (0.0, g, push_right), (0.0, 0.0, 0.0))
        rec = self.controller.step(left, right, self.scan, Odometry(self.t), dt)
        self.t += dt
        return rec

    def grip(self):
        """Hold the handles without pushing until the grip bias is captured (0.3 s)."""
        rec = None
        for _ in range(30):
            rec = self.step()
        assert rec.inputs.hands_on
        return rec

    def push(self, force_n, torque_nm=0.0, seconds=1.0, dt=0.01):
        """Push with a total force and torque: F_R - F_L = tau / d (T-5, T-6)."""
        d = self.config.wrench.handle_offset_m
        diff = torque_nm / d
        left, right = (force_n - diff) / 2, (force_n + diff) / 2
        records = [self.step(left, right, dt) for _ in range(int(round(seconds / dt)))]
        return records


@pytest.fixture
def driver():
    return Driver


@pytest.fixture
def make_box_map():
    return box_map


