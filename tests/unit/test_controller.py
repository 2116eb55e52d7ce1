"""The controller facade (SPEC 1-9) on scans cast from small hand-made maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from walker.core.config import WalkerConfig
from walker.core.controller import Controller
from walker.core.messages import LaserScan, Odometry, Pose2D, Wrench
from walker.errors import InputError


def test_dt_must_be_positive():
    c = Controller()
    w = Wrench(0.0)
    for dt in (0.0, -0.01, float("nan")):
        with pytest.raises(InputError, match="dt must be a finite number > 0"):
            c.step(w, w, None, Odometry(0.0), dt)


def test_scan_validation():
    with pytest.raises(InputError, match="1081 ranges but .* gives 1080 beams"):
        LaserScan.from_ros(0.0, -2.356194490192345, 2.356194490192345 - 0.004363323129985824,
                           0.004363323129985824, 0.06, 20.0, np.ones(1081))
    with pytest.raises(InputError, match="3 ranges but 2 intensities"):
        LaserScan(0.0, 0.0, 0.1, 0.0, 10.0, np.ones(3), intensities=np.ones(2))
    with pytest.raises(InputError, match="angle_min must be finite"):
        LaserScan(0.0, float("nan"), 0.1, 0.0, 10.0, np.ones(3))
    all_nan = LaserScan(0.0, 0.0, 0.1, 0.0, 10.0, np.full(3, np.nan))
    c = Controller()
    rest = [Wrench(0.0)] * 40
    c.tare(rest, rest)
    grip = Wrench(0.0, (0.0, 4.0, 0.0))
    for _ in range(30):
        c.step(grip, grip, None, Odometry(0.0), 0.01)
    # An all-NaN scan is a blind lidar (SPEC 12.2), not an error: no forward motion.
    push = Wrench(0.0, (0.0, 4.0, 20.0))
    for i in range(30):
        rec = c.step(push, push, all_nan, Odometry(0.3 + 0.01 * i), 0.01)
        assert rec.mode == "blind" and rec.blind and rec.command.u_mps == 0.0
    assert rec.u_d > 0.05 and rec.shield.reason == "blind"


def test_hands_off_gives_zero(driver):
    d = driver(None, Pose2D(0, 0, 0))
    rec = d.step(10.0, 10.0, grip=False)
    assert rec.mode == "hands_off" and rec.command.u_mps == 0.0 and rec.command.omega_radps == 0.0


def test_free_mode_is_pure_admittance(driver):
    d = driver(None, Pose2D(0, 0, 0))
    d.grip()
    rec = d.push(20.0, seconds=0.01)[0]
    # ZOH with the identified b_l = 33.33, m = 24.03, dt = 0.01, from rest:
    # u = 20/33.33 * (1 - exp(-33.33*0.01/24.03)) = 0.0082659
    assert rec.mode == "free"
    assert rec.u_d == pytest.approx(20 / 33.33 * (1 - math.exp(-33.33 * 0.01 / 24.03)), rel=1e-9)
    # Without a scan nothing is known ahead: the shield allows no forward motion (SPEC 12.2).
    assert rec.command.u_mps == 0.0 and rec.shield.reason == "no_scan"


def test_wall_ahead_is_idle_and_stops(driver, make_box_map):
    # Wall face at x = 0.8: 0.4 m in front of the lidar (mounted 0.4 m ahead of the axle).
    m = make_box_map([(0.8, -5.0, 1.0, 5.0)])
    d = driver(m, Pose2D(0.0, 0.0, 0.0))
    d.grip()
    recs = d.push(20.0, torque_nm=3.0, seconds=3.0)
    last = recs[-1]
    assert last.state == "idle" and last.selected is None
    assert last.damping_ns_per_m == pytest.approx(1033.33)
    # Idle damping holds u_d at F / b = 20 / 1033.33 = 0.019355 m/s (T-3 steady state, T-37);
    # from 0.1 m/s it decays with time constant m / b = 24.03 / 1033.33 = 23 ms.
    assert last.u_d == pytest.approx(20.0 / 1033.33, rel=1e-3)
    assert last.command.omega_radps == pytest.approx(0.6 * last.omega_d, rel=1e-6)


def test_open_space_is_normal_and_passes_human_omega(driver, make_box_map):
    m = make_box_map([])
    d = driver(m, Pose2D(0.0, 0.0, 0.0))
    d.grip()
    recs = d.push(20.0, torque_nm=3.0, seconds=2.0)
    last = recs[-1]
    assert last.state == "normal" and last.selected.span_m > 4.0 and last.beta == 1.0
    assert last.command.omega_radps == pytest.approx(last.omega_d, rel=1e-9)
    assert last.command.u_mps == pytest.approx(last.u_d, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-200, 200), st.floats(-200, 200)), min_size=5, max_size=40))
def test_commands_stay_within_limits(pushes):
    cfg = WalkerConfig()
    c = Controller(cfg)
    rest = [Wrench(0.0)] * 40
    c.tare(rest, rest)
    t = 0.0
    prev = None
    for fl, fr in [(0.0, 0.0)] * 25 + pushes:
        rec = c.step(Wrench(t, (0, 4.0, fl)), Wrench(t, (0, 4.0, fr)), None, Odometry(t), 0.01)
        t += 0.01
        cmd = rec.command
        assert abs(cmd.u_mps) <= cfg.limits.u_max_mps + 1e-12
        assert abs(cmd.omega_radps) <= cfg.limits.omega_max_radps + 1e-12
        adm = cfg.admittance
        assert -adm.v_max_backward_mps - 1e-12 <= rec.u_d <= adm.v_max_forward_mps + 1e-12
        if prev is not None and cmd.u_mps * prev.u_mps >= 0:
            # Speeding up is limited; slowing down never is (SPEC 9, walker.core.limits).
            assert abs(cmd.u_mps) - abs(prev.u_mps) <= cfg.limits.accel_max_mps2 * 0.01 + 1e-12
        prev = cmd
