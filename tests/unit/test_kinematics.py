"""Differential-drive kinematics and its one saturation rule (walker.core.kinematics), by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.core.kinematics import DiffDrive, saturate
from walker.errors import ConfigError, InputError

AXLE = DiffDrive(wheel_radius_m=0.1, track_m=0.5)


def test_wheel_speeds_by_hand():
    # w_l = (u - omega b / 2) / r = (0.5 - 0.4 * 0.25) / 0.1 = 4; w_r = (0.5 + 0.1) / 0.1 = 6
    assert AXLE.wheel_speeds(0.5, 0.4) == pytest.approx((4.0, 6.0))
    assert AXLE.wheel_speeds(1.0, 0.0) == pytest.approx((10.0, 10.0))
    # Turning in place: each wheel rolls omega b / 2 = 0.2 m/s, 2 rad/s.
    assert AXLE.wheel_speeds(0.0, 0.8) == pytest.approx((-2.0, 2.0))


def test_twist_by_hand():
    # u = r (w_l + w_r) / 2 = 0.1 * 10 / 2; omega = r (w_r - w_l) / b = 0.1 * 2 / 0.5
    assert AXLE.twist(4.0, 6.0) == pytest.approx((0.5, 0.4))
    assert AXLE.twist(-2.0, 2.0) == pytest.approx((0.0, 0.8))
    assert AXLE.twist(-10.0, -10.0) == pytest.approx((-1.0, 0.0))


def test_twist_works_on_arrays_and_on_angle_increments():
    u, omega = AXLE.twist(np.array([4.0, -2.0]), np.array([6.0, 2.0]))
    np.testing.assert_allclose(u, [0.5, 0.0])
    np.testing.assert_allclose(omega, [0.4, 0.8])
    # Angle increments: a quarter turn in place, each wheel b/2 * pi/2 / r = 3.927 rad.
    q = math.pi / 2 * 0.25 / 0.1
    assert AXLE.twist(-q, q) == pytest.approx((0.0, math.pi / 2))


@pytest.mark.parametrize("u, omega", [(0.5, 0.4), (-0.3, 1.1), (0.0, -2.0), (1.3, 0.0)])
def test_round_trip(u, omega):
    assert AXLE.twist(*AXLE.wheel_speeds(u, omega)) == pytest.approx((u, omega), abs=1e-12)


def test_saturation_scales_both_wheels_and_keeps_the_curvature():
    # u = 1.2, omega = 3: w_l = (1.2 - 0.75) / 0.1 = 4.5, w_r = (1.2 + 0.75) / 0.1 = 19.5.
    # Limit 15: both scaled by 15 / 19.5 = 10/13: (45/13, 15); clipping would give (4.5, 15).
    left, right = AXLE.wheel_speeds(1.2, 3.0, max_wheel_radps=15.0)
    assert (left, right) == pytest.approx((45 / 13, 15.0))
    assert right == 15.0  # the faster wheel lands exactly on the limit
    u, omega = AXLE.twist(left, right)
    # u = 0.1 (45/13 + 15) / 2 = 12/13, omega = 0.1 (15 - 45/13) / 0.5 = 30/13
    assert (u, omega) == pytest.approx((12 / 13, 30 / 13))
    assert u / omega == pytest.approx(1.2 / 3.0)


def test_saturation_keeps_signs_either_wheel_and_backwards():
    assert AXLE.wheel_speeds(1.2, -3.0, 15.0) == pytest.approx((15.0, 45 / 13))
    assert AXLE.wheel_speeds(-1.2, -3.0, 15.0) == pytest.approx((-45 / 13, -15.0))
    assert AXLE.wheel_speeds(0.0, 12.0, 15.0) == pytest.approx((-15.0, 15.0))
    assert AXLE.wheel_speeds(3.0, 0.0, 15.0) == (15.0, 15.0)


def test_a_wheel_at_exactly_the_limit_is_untouched():
    # r = 0.125 and b = 0.5 are exact in binary: u = 1.5, omega = 2 gives (8, 16) exactly.
    axle = DiffDrive(wheel_radius_m=0.125, track_m=0.5)
    assert axle.wheel_speeds(1.5, 2.0, max_wheel_radps=16.0) == (8.0, 16.0)
    assert saturate(-15.0, 3.0, 15.0) == (-15.0, 3.0)
    assert saturate(4.0, -6.0, 15.0) == (4.0, -6.0)


def test_bad_inputs():
    with pytest.raises(ConfigError, match="wheel_radius_m"):
        DiffDrive(wheel_radius_m=0.0, track_m=0.5)
    with pytest.raises(ConfigError, match="track_m"):
        DiffDrive(wheel_radius_m=0.1, track_m=math.inf)
    with pytest.raises(InputError, match="finite"):
        AXLE.wheel_speeds(math.nan, 0.0)
    with pytest.raises(InputError, match="max_wheel_radps"):
        AXLE.wheel_speeds(0.1, 0.0, max_wheel_radps=0.0)
