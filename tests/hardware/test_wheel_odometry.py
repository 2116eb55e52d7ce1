"""Wheel odometry and its inverse (walker.hardware.odometry; SPEC 1 encoders -> odometry)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from walker.core.messages import Command
from walker.errors import ConfigError, InputError
from walker.hardware.interfaces import EncoderReading
from walker.hardware.odometry import (
    EncoderUnwrapper,
    WheelGeometry,
    WheelOdometry,
    command_to_wheels,
    twist_to_wheels,
    wheels_to_twist,
)

GEOM = WheelGeometry(wheel_radius_m=0.1, track_m=0.5)


def test_forward_and_turn_by_hand():
    # v = r (wl + wr) / 2 = 0.1 * 20 / 2; omega = r (wr - wl) / b = 0.1 * 4 / 0.5
    assert wheels_to_twist(10.0, 10.0, GEOM) == pytest.approx((1.0, 0.0))
    assert wheels_to_twist(-2.0, 2.0, GEOM) == pytest.approx((0.0, 0.8))
    assert wheels_to_twist(4.0, 6.0, GEOM) == pytest.approx((0.5, 0.4))


def test_inverse_by_hand():
    # wl = (v - omega b / 2) / r = (0.5 - 0.1) / 0.1; wr = (0.5 + 0.1) / 0.1
    assert twist_to_wheels(0.5, 0.4, GEOM) == pytest.approx((4.0, 6.0))
    assert command_to_wheels(Command(0.0, 0.8), GEOM) == pytest.approx((-2.0, 2.0))


@given(v=st.floats(-2, 2), w=st.floats(-3, 3))
def test_round_trip(v, w):
    left, right = twist_to_wheels(v, w, GEOM)
    assert wheels_to_twist(left, right, GEOM) == pytest.approx((v, w), abs=1e-9)


@given(v=st.floats(-2, 2), w=st.floats(-3, 3), cap=st.floats(0.5, 30))
def test_saturation_keeps_curvature_and_limit(v, w, cap):
    left, right = twist_to_wheels(v, w, GEOM, max_wheel_radps=cap)
    assert max(abs(left), abs(right)) <= cap * (1 + 1e-12)
    free_l, free_r = twist_to_wheels(v, w, GEOM)
    # Same direction: the saturated pair is a positive multiple of the free one.
    assert left * free_r == pytest.approx(right * free_l, abs=1e-9)
    assert left * free_l >= 0 and right * free_r >= 0


def test_bad_inputs():
    with pytest.raises(ConfigError, match="wheel_radius_m"):
        WheelGeometry(wheel_radius_m=0.0, track_m=0.5)
    with pytest.raises(InputError):
        twist_to_wheels(math.nan, 0.0, GEOM)


def test_unwrapper_crosses_the_register_both_ways():
    u = EncoderUnwrapper(32)
    assert u.update(2**32 - 10) == -10  # first value read as signed
    assert u.update(5) == 5  # +15 across the wrap
    assert u.update(2**32 - 3) == -3  # -8 back across it
    u16 = EncoderUnwrapper(16)
    values = [u16.update(v % 2**16) for v in range(0, 200_000, 1000)]
    assert values == list(range(0, 200_000, 1000))


def test_odometry_straight_then_turn_in_place():
    odo = WheelOdometry(GEOM)
    odo.update(EncoderReading(0.0, 0.0, 1.0))
    o = odo.update(EncoderReading(10.0, 10.0, 2.0))  # 1 m in 1 s
    assert (o.v_mps, o.omega_radps, o.x_m, o.y_m) == pytest.approx((1.0, 0.0, 1.0, 0.0))
    # Turn in place by pi/2: each wheel travels b/2 * pi/2 = 0.3927 m = 3.927 rad.
    q = math.pi / 2 * 0.25 / 0.1
    o = odo.update(EncoderReading(10.0 - q, 10.0 + q, 3.0))
    assert o.yaw_rad == pytest.approx(math.pi / 2)
    assert (o.x_m, o.y_m, o.v_mps) == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    # A reading that is not newer leaves the estimate alone.
    assert odo.update(EncoderReading(99.0, 99.0, 3.0)) is o
