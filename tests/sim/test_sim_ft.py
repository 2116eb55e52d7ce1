"""Handle F/T sensors: frames, signs, static bias, tare (SPEC 2, 11)."""

from __future__ import annotations

import numpy as np
import pytest

from walker.core.messages import Command
from walker.sim.sensors import SensorConfig

G = 9.81
HANDLE_KG = 0.4
GRIP_HALF_M = 0.04  # grip centre behind the sensor


def mean_wrench(robot, n=10, steps_between=2):
    """Mean (force, torque) of each sensor over n samples: arrays of shape (2, 3)."""
    forces, torques = [], []
    for _ in range(n):
        robot.engine.step(steps_between)
        left, right = robot.read_wrenches()
        forces.append([left.force_n, right.force_n])
        torques.append([left.torque_nm, right.torque_nm])
    return np.mean(forces, axis=0), np.mean(torques, axis=0)


def test_handle_weight_is_a_static_bias_on_the_grip_axis(sim):
    with sim() as robot:
        force, torque = mean_wrench(robot)
    for side in (0, 1):
        np.testing.assert_allclose(force[side], [0.0, HANDLE_KG * G, 0.0], atol=0.01)
        # Weight 4 cm behind the sensor: a torque about sensor X (robot -y).
        np.testing.assert_allclose(torque[side], [HANDLE_KG * G * GRIP_HALF_M, 0.0, 0.0],
                                   atol=0.005)


def test_push_on_left_handle_reads_on_left_z_after_tare(sim):
    rng = np.random.default_rng(3)
    with sim(rng=rng) as robot:
        tare_f, _ = mean_wrench(robot, n=40)
        robot.apply_handle_forces((10.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        force, _ = mean_wrench(robot, n=20)
    delta = force - tare_f
    assert delta[0, 2] == pytest.approx(10.0, abs=0.5)
    assert abs(delta[1, 2]) < 0.5
    assert np.all(np.abs(delta[:, :2]) < 0.5)


def test_downward_and_lateral_loads_appear_on_their_axes(sim):
    with sim() as robot:
        tare_f, tare_t = mean_wrench(robot)
        robot.apply_handle_forces((0.0, 0.0, 0.0), (0.0, 0.0, -5.0))  # lean on the right grip
        force, torque = mean_wrench(robot)
        down_f, down_t = force - tare_f, torque - tare_t
        # Inward squeeze: towards the robot's centre line (-y on the left, +y on the right).
        robot.apply_handle_forces((0.0, -4.0, 0.0), (0.0, 4.0, 0.0))
        force, _ = mean_wrench(robot)
        squeeze = force - tare_f
    np.testing.assert_allclose(down_f[1], [0.0, 5.0, 0.0], atol=0.05)
    np.testing.assert_allclose(down_f[0], [0.0, 0.0, 0.0], atol=0.05)
    assert down_t[1, 0] == pytest.approx(5.0 * GRIP_HALF_M, abs=0.005)
    np.testing.assert_allclose(squeeze[0], [4.0, 0.0, 0.0], atol=0.05)
    np.testing.assert_allclose(squeeze[1], [-4.0, 0.0, 0.0], atol=0.05)


def test_newton_euler_matches_the_joint_reaction_when_quasi_static(sim):
    readings = {}
    for source in ("newton_euler", "reaction"):
        with sim(sensors=SensorConfig(ft_source=source), motorised=True) as robot:
            rest = mean_wrench(robot, n=5)
            robot.apply_handle_forces((6.0, 1.0, -3.0), (2.0, 0.0, 0.0))
            robot.engine.step(48)
            pushed = mean_wrench(robot, n=5)
        readings[source] = (rest, pushed)
    for ne, rx in zip(readings["newton_euler"], readings["reaction"], strict=True):
        np.testing.assert_allclose(ne[0], rx[0], atol=0.05)
        np.testing.assert_allclose(ne[1], rx[1], atol=0.01)


def test_steady_driving_leaves_the_reading_at_its_rest_value(sim):
    with sim() as robot:
        rest, _ = mean_wrench(robot)
        robot.apply_command(Command(1.0, 0.0))
        robot.engine.step(480)
        moving, _ = mean_wrench(robot)
    np.testing.assert_allclose(moving, rest, atol=0.05)


def test_grip_offset_and_noise(sim):
    cfg = SensorConfig(ft_force_noise_std_n=0.1)
    with sim(rng=np.random.default_rng(7), sensors=cfg) as robot:
        exact = mean_wrench(robot, n=200, steps_between=1)[0]
        robot.set_sensor_offset("right", force_n=(0.0, 1.5, -0.7))
        samples = []
        for _ in range(200):
            robot.engine.step(1)
            samples.append(robot.read_wrenches()[1].force_n)
    samples = np.asarray(samples)
    np.testing.assert_allclose(samples.mean(axis=0), exact[1] + [0.0, 1.5, -0.7], atol=0.03)
    assert samples.std(axis=0) == pytest.approx([0.1, 0.1, 0.1], rel=0.2)


def test_same_seed_same_readings(sim):
    runs = []
    for _ in range(2):
        with sim(rng=np.random.default_rng(11)) as robot:
            robot.apply_handle_forces((5.0, 0.0, 0.0), (5.0, 0.0, 0.0))
            robot.engine.step(24)
            runs.append((robot.read_wrenches(), robot.read_odometry(),
                         robot.read_scan().ranges.copy()))
    assert runs[0][0] == runs[1][0]
    assert runs[0][1] == runs[1][1]
    np.testing.assert_array_equal(runs[0][2], runs[1][2])


def test_wall_pushing_on_the_grips_passes_through_the_sensors(sim, make_box_map):
    # Backing into a wall: the grips stick out behind the frame and touch it first.
    occ = make_box_map([(-1.2, -2.0, -1.0, 2.0)])
    readings = {}
    for source in ("newton_euler", "reaction"):
        with sim(occ, sensors=SensorConfig(ft_source=source)) as robot:
            rest = np.array([w.force_n for w in robot.read_wrenches()])
            robot.apply_command(Command(-0.2, 0.0))
            robot.engine.step(240 * 6)
            assert robot.in_collision()
            readings[source] = np.array([w.force_n for w in robot.read_wrenches()]) - rest
    push = readings["newton_euler"][:, 2]
    assert np.all(push > 2.0) and push.sum() > 20.0  # the wall pushes the grips forward
    np.testing.assert_allclose(readings["newton_euler"], readings["reaction"], atol=0.5)
