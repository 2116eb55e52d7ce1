"""Drive, odometry, slip and the unmotorised passive dynamics (SPEC 10-11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.core.messages import Command, Pose2D
from walker.errors import InputError
from walker.sim.engine import SimEngine
from walker.sim.rollator import SimRollator
from walker.sim.rollator_params import RollatorParams, passive_dynamics
from walker.sim.world import FrictionPatch, SimWorld

TAU_S = RollatorParams().velocity_loop_time_constant_s


def pose_error(odom, truth):
    return math.hypot(odom.x_m - truth.pose.x_m, odom.y_m - truth.pose.y_m)


def test_constant_command_is_reached_within_a_few_time_constants(sim):
    with sim() as robot:
        engine = robot.engine
        t0 = engine.time_s
        robot.apply_command(Command(0.5, 0.3))
        engine.step_until(t0 + TAU_S)
        early = robot.ground_truth()
        engine.step_until(t0 + 6 * TAU_S)
        late = robot.ground_truth()
    # First-order lag: 63 % after one time constant (the torque limit is not reached here).
    assert 0.5 * (1 - math.exp(-1)) == pytest.approx(early.v_mps, abs=0.05)
    assert late.v_mps == pytest.approx(0.5, abs=0.01)
    assert late.omega_radps == pytest.approx(0.3, abs=0.01)
    assert abs(late.v_lateral_mps) < 0.005


def test_odometry_follows_ground_truth_on_normal_floor(sim):
    with sim(rng=np.random.default_rng(1)) as robot:
        robot.apply_command(Command(0.5, 0.3))
        odom = None
        for _ in range(500):  # 5 s at 100 Hz
            robot.engine.step_until(robot.engine.time_s + 0.01)
            odom = robot.read_odometry()
        truth = robot.ground_truth()
    assert truth.pose.yaw_rad > 1.2  # it did turn
    assert pose_error(odom, truth) < 0.03
    assert abs(math.remainder(odom.yaw_rad - truth.pose.yaw_rad, math.tau)) < 0.02
    assert odom.v_mps == pytest.approx(truth.v_mps, abs=0.02)


def test_slip_patch_under_one_wheel_makes_odometry_drift(sim):
    # Ice under the left wheel's track (y = +0.25) for the first 4 m; the right wheel on floor.
    ice = FrictionPatch(-0.5, 0.1, 4.0, 0.45, friction=0.05)
    errors = {}
    for label, patches in (("floor", ()), ("ice", (ice,))):
        with sim(patches=patches) as robot:
            robot.apply_command(Command(0.5, 0.0))
            for _ in range(300):
                robot.engine.step_until(robot.engine.time_s + 0.01)
                odom = robot.read_odometry()
            errors[label] = pose_error(odom, robot.ground_truth())
    assert errors["floor"] < 0.01
    assert errors["ice"] > 0.2


def test_torque_limit_bounds_the_acceleration(make_box_map):
    weak = RollatorParams(motor_torque_limit_nm=2.0)
    pd = passive_dynamics(weak)
    a_max = 2 * weak.motor_torque_limit_nm / weak.rear_wheel_radius_m / pd.equivalent_mass_kg
    with SimEngine() as engine:
        robot = SimRollator(engine, SimWorld(engine, make_box_map()), Pose2D(0.0, 0.0, 0.0),
                            params=weak)
        engine.step(24)
        robot.apply_command(Command(1.0, 0.0))
        engine.step(48)  # 0.2 s
        v = robot.ground_truth().v_mps
    assert 0.0 < v <= a_max * 0.2 + 0.01
    assert v < 1.0 * (1 - math.exp(-0.2 / TAU_S)) - 0.05  # slower than the unsaturated lag


def test_wheel_speed_command_saturates(sim):
    params = RollatorParams()
    with sim() as robot:
        robot.apply_command(Command(3.0, 0.0))
        assert robot.commanded_wheel_speeds == (params.max_wheel_speed_radps,) * 2
        robot.engine.step(240)
        assert robot.ground_truth().v_mps == pytest.approx(
            params.max_wheel_speed_radps * params.rear_wheel_radius_m, rel=0.01)


def test_saturated_turn_keeps_its_arc(sim):
    # r = 0.1, T = 0.5, limit 15 rad/s: u = 1.2, omega = 3 asks (4.5, 19.5) rad/s; both wheels
    # are scaled by 15 / 19.5 (walker.core.kinematics), so u / omega stays 0.4 m (clipping the
    # right wheel alone would give (4.5, 15), a wider arc).
    with sim() as robot:
        robot.apply_command(Command(1.2, 3.0))
        left, right = robot.commanded_wheel_speeds
        assert (left, right) == pytest.approx((45 / 13, 15.0))
        u, omega = robot.kinematics.twist(left, right)
        assert u / omega == pytest.approx(0.4)
        robot.engine.step(480)  # 2 s
        odom = robot.read_odometry()
    # The wheels run the scaled command: (12/13 m/s, 30/13 rad/s) by the encoders. (The ground
    # truth slides at this 2.1 m/s^2 of lateral acceleration, which is friction, not drive.)
    assert (odom.v_mps, odom.omega_radps) == pytest.approx((12 / 13, 30 / 13), rel=0.02)


def test_unmotorised_push_approaches_the_closed_form_speed(sim):
    pd = passive_dynamics(RollatorParams())
    force = 2 * 10.0
    with sim(motorised=False) as robot:
        engine = robot.engine
        t0 = engine.time_s
        robot.apply_handle_forces((10.0, 0.0, 0.0), (10.0, 0.0, 0.0))
        engine.step_until(t0 + pd.linear_time_constant_s)
        at_tau = robot.ground_truth().v_mps
        engine.step_until(t0 + 6 * pd.linear_time_constant_s)
        final = robot.ground_truth().v_mps
    v_inf = pd.terminal_speed_mps(force)
    assert final == pytest.approx(v_inf, rel=0.02)
    assert at_tau == pytest.approx(v_inf * (1 - math.exp(-1)), rel=0.05)


def test_unmotorised_yaw_torque_approaches_the_closed_form_rate(sim):
    pd = passive_dynamics(RollatorParams())
    push = 8.0  # right forward, left back: tau = 2 F d
    tau = 2 * push * RollatorParams().handle_offset_m
    with sim(motorised=False) as robot:
        robot.apply_handle_forces((-push, 0.0, 0.0), (push, 0.0, 0.0))
        robot.engine.step(240 * 4)
        truth = robot.ground_truth()
    # The centrifugal pull on the COM ahead of the axle rolls the robot slowly forward and the
    # casters take a moment to trail: the closed form holds to a few per cent.
    assert truth.omega_radps == pytest.approx(pd.terminal_yaw_rate_radps(tau), rel=0.08)


def test_motors_off_and_on(sim):
    with sim(motorised=False) as robot:
        robot.apply_command(Command(0.5, 0.0))
        robot.engine.step(120)
        assert abs(robot.ground_truth().v_mps) < 1e-3  # drives ignore commands when off
        robot.apply_handle_forces((15.0, 0.0, 0.0), (15.0, 0.0, 0.0))
        robot.engine.step(240)
        rolling = robot.wheel_speeds()
        robot.apply_handle_forces((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        robot.set_motorised(True)
        # Bumpless: the velocity loop starts from the wheels' current speed.
        assert robot.motor_targets == pytest.approx(rolling)
        robot.engine.step(240)
        assert robot.ground_truth().v_mps == pytest.approx(0.5, abs=0.01)


def test_poll_runs_each_sensor_at_its_rate(sim):
    with sim() as robot:
        counts = {"wrenches": 0, "odometry": 0, "scan": 0}
        robot.reset(Pose2D(0.0, 0.0, 0.0))
        for _ in range(240):
            readings = robot.poll()
            for key in counts:
                counts[key] += getattr(readings, key) is not None
            robot.engine.step(1)
    assert counts == {"wrenches": 100, "odometry": 100, "scan": 40}


def test_bad_inputs_are_rejected(sim):
    with sim() as robot:
        with pytest.raises(InputError):
            robot.apply_command(Command(math.nan, 0.0))
        with pytest.raises(InputError):
            robot.apply_handle_forces((1.0, 2.0), (0.0, 0.0, 0.0))
