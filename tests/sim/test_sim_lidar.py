"""Simulated UST-20LX against the exact grid ray caster (SPEC 5, 11)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from walker.core.config import GridConfig, LidarConfig
from walker.core.messages import Pose2D
from walker.sim.sensors import SensorConfig
from walker.world.maps import load_map, shipped_map, shipped_map_names
from walker.world.raycast import cast_scan, lidar_pose_in_map

EXACT = SensorConfig(lidar=LidarConfig(noise_std_m=0.0))


def assert_scans_match(scan, reference, tol_m=0.02):
    np.testing.assert_array_equal(np.isinf(scan.ranges), np.isinf(reference.ranges))
    np.testing.assert_array_equal(np.isnan(scan.ranges), np.isnan(reference.ranges))
    hit = np.isfinite(reference.ranges)
    assert hit.any()
    assert np.max(np.abs(scan.ranges[hit] - reference.ranges[hit])) < tol_m


def roomiest_pose(occ_map, yaw_rad):
    """The free cell farthest from any obstacle or unknown cell (room for the whole robot)."""
    clearance = distance_transform_edt(occ_map.free)
    row, col = np.unravel_index(np.argmax(clearance), clearance.shape)
    x, y = occ_map.cell_to_world(row, col)
    return Pose2D(float(x), float(y), yaw_rad)


@pytest.mark.parametrize("name", shipped_map_names())
def test_lidar_matches_cast_scan_on_shipped_maps(sim, name):
    occ_map = load_map(shipped_map(name))
    with sim(occ_map, roomiest_pose(occ_map, 0.4), sensors=EXACT) as robot:
        scan = robot.read_scan()
        reference = cast_scan(occ_map, robot.lidar_pose(), EXACT.lidar)
        assert not robot.in_collision()
    assert scan.n_beams == 1081
    assert_scans_match(scan, reference)


@pytest.mark.parametrize("wall_shape", ["mesh", "boxes"])
def test_lidar_matches_cast_scan_with_rotated_map_and_open_sides(sim, make_box_map, wall_shape):
    # A map whose frame is rotated and that ends without a border on one side: beams that
    # leave it return inf in both.
    occ = make_box_map([(1.0, -1.0, 1.4, 2.0), (-2.0, 1.5, 0.5, 1.8)], size_m=8.0,
                       origin=Pose2D(-3.5, -4.5, 0.3))
    occupied = occ.occupied.copy()
    occupied[:, -2:] = False
    from walker.world.maps import OccupancyMap
    occ = OccupancyMap(occupied, occ.unknown, occ.resolution_m, occ.origin)
    with sim(occ, Pose2D(-0.5, -0.5, 0.1), sensors=EXACT, wall_shape=wall_shape) as robot:
        scan = robot.read_scan()
        reference = cast_scan(occ, robot.lidar_pose(), EXACT.lidar)
    assert np.isinf(reference.ranges).any()
    assert_scans_match(scan, reference)


def test_lidar_sits_on_the_controller_mount(sim):
    pose = Pose2D(0.5, -0.3, 2.0)
    with sim(pose=pose) as robot:
        truth = robot.ground_truth().pose
        lidar = robot.lidar_pose()
    expected = lidar_pose_in_map(truth, GridConfig())
    assert math.hypot(lidar.x_m - expected.x_m, lidar.y_m - expected.y_m) < 1e-3
    assert abs(math.remainder(lidar.yaw_rad - expected.yaw_rad, math.tau)) < 1e-3
    assert math.hypot(truth.x_m - pose.x_m, truth.y_m - pose.y_m) < 2e-3


def test_lidar_noise_has_the_configured_spread(sim):
    with sim(sensors=SensorConfig(), rng=np.random.default_rng(5)) as robot:
        noisy = np.stack([robot.read_scan().ranges for _ in range(20)])
        exact = cast_scan(robot.world.occ_map, robot.lidar_pose(), LidarConfig(noise_std_m=0.0))
    hit = np.isfinite(exact.ranges)
    residual = noisy[:, hit] - exact.ranges[hit]
    assert abs(residual.mean()) < 0.002
    assert residual.std() == pytest.approx(LidarConfig().noise_std_m, rel=0.1)
    assert not np.array_equal(noisy[0], noisy[1])
