"""`LaserScan.from_ros` on scans from other ROS producers (SPEC 12.2, REP 117).

Hand-made `sensor_msgs/LaserScan` fields: REP 117 -inf readings, the range_max sentinel,
pointcloud_to_laserscan's ceil beam count (with the message's float32 angles) and reversed
scans (negative increment).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.core.config import GridConfig, ShieldConfig
from walker.core.messages import LaserScan
from walker.core.scan_validity import assess_scan
from walker.errors import InputError

INF = math.inf


def test_rep117_minus_inf_is_kept_and_reads_as_too_close():
    scan = LaserScan.from_ros(0.0, -0.1, 0.1, 0.1, 0.05, 10.0, [-INF, 2.0, np.nan])
    assert np.isneginf(scan.ranges[0]) and scan.ranges[1] == 2.0 and np.isnan(scan.ranges[2])
    # Straight ahead of a lidar 0.4 m ahead of the axle, so 2 m is a return outside the footprint.
    q = assess_scan(scan, GridConfig(), ShieldConfig())
    assert q.too_close.tolist() == [True, False, False]
    assert q.returns.tolist() == [False, True, False]


def test_a_reading_at_range_max_is_no_return_not_an_obstacle():
    below = np.nextafter(10.0, 0.0)
    scan = LaserScan.from_ros(0.0, 0.0, 0.3, 0.1, 0.05, 10.0, [10.0, below, 12.0, 3.0])
    assert scan.ranges[0] == INF and scan.ranges[2] == INF  # the sentinel, and beyond it
    assert scan.ranges[1] == below and scan.ranges[3] == 3.0  # returns keep their values


@pytest.mark.parametrize("step_deg, n", [(1.0, 360), (0.5, 720), (0.25, 1440)])
def test_pointcloud_to_laserscan_ceil_count_with_float32_fields(step_deg, n):
    # pointcloud_to_laserscan publishes ceil((angle_max - angle_min) / angle_increment) beams
    # from float32 fields: -pi..pi at 1 deg is 360 beams, the last at pi - 1 deg. In float64 the
    # float32 ratio is 360.0000128, whose ceil would be 361.
    f32 = np.float32
    a_min, a_max = float(f32(-math.pi)), float(f32(math.pi))
    inc = float(f32(math.radians(step_deg)))
    scan = LaserScan.from_ros(0.0, a_min, a_max, inc, 0.1, 30.0, np.full(n, 5.0))
    assert scan.n_beams == n
    assert scan.angle_min == a_min and scan.angle_increment == inc
    assert scan.angle_max == pytest.approx(a_max - inc, abs=1e-6)
    # The inclusive count is still accepted.
    assert LaserScan.from_ros(0.0, a_min, a_max, inc, 0.1, 30.0, np.full(n + 1, 5.0)).n_beams \
        == n + 1


def test_a_count_matching_neither_rule_names_both():
    with pytest.raises(InputError, match=r"359 ranges .* gives 361 beams .* or 360 \(ceil"):
        LaserScan.from_ros(0.0, -math.pi, math.pi, 2 * math.pi / 360, 0.1, 30.0, np.ones(359))
    # The shipped UST-20LX geometry: 1081 beams; one too many is refused.
    with pytest.raises(InputError, match="1082 ranges but .* gives 1081 beams"):
        LaserScan.from_ros(0.0, -3 * math.pi / 4, 3 * math.pi / 4, math.radians(0.25), 0.06,
                           20.0, np.ones(1082))


def test_a_reversed_scan_gives_the_same_walker_scan():
    ranges = [1.0, 2.0, 3.0, 4.0, 5.0]
    inten = [10.0, 20.0, 30.0, 40.0, 50.0]
    fwd = LaserScan.from_ros(1.5, -0.2, 0.2, 0.1, 0.05, 10.0, ranges, inten)
    rev = LaserScan.from_ros(1.5, 0.2, -0.2, -0.1, 0.05, 10.0, ranges[::-1], inten[::-1])
    assert rev.angle_min == pytest.approx(-0.2) and rev.angle_increment == pytest.approx(0.1)
    assert rev.angle_max == pytest.approx(0.2)
    np.testing.assert_array_equal(rev.ranges, fwd.ranges)
    np.testing.assert_array_equal(rev.intensities, fwd.intensities)
    # The beam at +0.2 rad (the reversed message's first) keeps its 5 m.
    assert rev.angles[-1] == pytest.approx(0.2) and rev.ranges[-1] == 5.0


def test_a_reversed_pointcloud_to_laserscan_scan():
    # ceil count with a negative increment: 4 beams at 0.3, 0.2, 0.1, 0.0 (not -0.1).
    rev = LaserScan.from_ros(0.0, 0.3, -0.1, -0.1, 0.05, 10.0, [4.0, 3.0, 2.0, 1.0])
    assert rev.angle_min == pytest.approx(0.0) and rev.angle_max == pytest.approx(0.3)
    assert rev.ranges.tolist() == [1.0, 2.0, 3.0, 4.0]


def test_an_increment_against_the_span_is_refused():
    with pytest.raises(InputError, match="runs against angle_increment 0.1"):
        LaserScan.from_ros(0.0, 0.2, -0.2, 0.1, 0.05, 10.0, np.ones(5))
    with pytest.raises(InputError, match="angle_increment finite and non-zero"):
        LaserScan.from_ros(0.0, 0.0, 0.2, 0.0, 0.05, 10.0, np.ones(3))
