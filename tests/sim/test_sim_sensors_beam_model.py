"""The simulated lidar and the grid ray caster report through one beam model (SPEC 12.2).

`walker.world.beam_model.reported_ranges` turns hit distances into REP 117 ranges for both; here a
scene with all three outcomes (too close, return, no return) must classify every beam the same
way in both and agree on the returns.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from walker.core.config import LidarConfig
from walker.core.messages import Pose2D
from walker.sim.sensors import SensorConfig
from walker.world.raycast import cast_scan

# range_min 2 m and range_max 4 m make a small room show every class: the wall ahead
# (1.2..1.6 m from the lidar) is too close, the wall on the left (2.6..3 m) returns, and the
# border (over 5.5 m) is no return.
LIDAR = LidarConfig(range_min_m=2.0, range_max_m=4.0, noise_std_m=0.0)


def test_too_close_return_and_no_return_match_cast_scan(sim, make_box_map):
    occ = make_box_map([(1.6, -1.0, 2.0, 1.0), (-1.0, 2.6, 1.0, 3.0)])
    with sim(occ, Pose2D(0.0, 0.0, 0.0), sensors=SensorConfig(lidar=LIDAR)) as robot:
        scan = robot.read_scan()
        reference = cast_scan(occ, robot.lidar_pose(), LIDAR)
    for kind in (np.isneginf, np.isposinf, np.isnan):
        np.testing.assert_array_equal(kind(scan.ranges), kind(reference.ranges))
    assert not np.isnan(scan.ranges).any()
    assert np.isneginf(scan.ranges).sum() > 100 and np.isposinf(scan.ranges).sum() > 100
    hit = np.isfinite(reference.ranges)
    assert hit.sum() > 50
    assert np.max(np.abs(scan.ranges[hit] - reference.ranges[hit])) < 0.02


def test_noise_never_turns_a_wall_within_range_into_no_return():
    from walker.world.beam_model import reported_ranges

    lidar = LidarConfig()
    # A wall 1 cm inside range_max with 5 cm noise: about 40 % of the draws land beyond it.
    distance = np.full(10_000, lidar.range_max_m - 0.01)
    out = reported_ranges(distance, dataclasses.replace(lidar, noise_std_m=0.05),
                          np.random.default_rng(0))
    assert np.all(np.isfinite(out)) and np.all(out < lidar.range_max_m)
    assert np.count_nonzero(out == np.nextafter(lidar.range_max_m, 0.0)) > 3000
