"""Scenario-level checks of the controller on scans cast from the shipped maps (SPEC 8-10)."""

from __future__ import annotations

import math

import pytest

from walker.core.messages import Pose2D
from walker.core.selection import branch_of
from walker.world.maps import load_map, shipped_map


def shipped(name):
    return load_map(shipped_map(name))


def test_open_hall_is_normal_and_human_steers(driver):
    d = driver(shipped("open_hall"), Pose2D(0.0, 0.0, 0.0))
    d.grip()
    last = d.push(20.0, torque_nm=3.0, seconds=2.0)[-1]
    far = [c for c in last.clusters if c.level_radius_m == 4.0]
    assert last.state == "normal"
    assert len(far) == 1 and far[0].span_m > 4.0
    assert last.selected == far[0]
    assert last.command.omega_radps == pytest.approx(last.omega_d, rel=1e-9)
    assert last.omega_d > 0.2  # 3 N·m on 9.34 N·m·s, settling toward 0.32 rad/s


def test_heading_45_deg_at_a_wall_is_assistive_and_turns_away(driver):
    # Wall face at x = 2.0 on the robot's right-front; turning left (omega > 0) is away from it.
    d = driver(shipped("straight_wall"), Pose2D(0.8, 0.0, math.radians(45)))
    d.grip()
    records = d.push(20.0, torque_nm=0.0, seconds=1.5)
    last = records[-1]
    assert last.state == "assistive"
    assert last.selected.phi_rad > 0.1 * 1.2
    assert last.omega_d == 0.0
    assert last.command.omega_radps > 0.1
    assert last.command.omega_radps == pytest.approx(last.u_d * last.selected.kappa, rel=1e-6)
    assert last.damping_ns_per_m == pytest.approx(26.33)


@pytest.mark.parametrize("torque, branch", [(5.0, "left"), (-5.0, "right")])
def test_t_junction_observing_then_torque_picks_the_branch(driver, torque, branch):
    d = driver(shipped("t_junction"), Pose2D(0.5, 0.0, 0.0))
    d.grip()
    before = d.push(15.0, seconds=0.5)[-1]
    assert before.state == "observing"
    assert before.damping_ns_per_m == pytest.approx(56.33)
    assert not before.decided
    assert abs(before.selected.phi_rad) < 0.05  # provisional: nearest the heading
    records = d.push(15.0, torque_nm=torque, seconds=2.0)
    decided = [r for r in records if r.decided]
    assert decided, "no decision within 2 s of sustained torque"
    first = decided[0]
    assert branch_of(first.selected.phi_rad, 0.1 * 1.2) == branch
    # SPEC 8 stop rule: the leader holds at least min_votes and 1.5x its runner-up.
    level = first.selected.level_radius_m
    votes = sorted((c.votes for c in first.clusters if c.level_radius_m == level), reverse=True)
    assert votes[0] >= 10 and (len(votes) == 1 or votes[0] >= 1.5 * votes[1])
    assert first.decision_time_s < 5.0
    # The robot now steers into the chosen branch on its own (robot control in S2).
    assert math.copysign(1, records[-1].command.omega_radps) == (1 if branch == "left" else -1)


def test_wall_0_4_m_ahead_is_idle(driver):
    # Lidar 0.4 m from the wall face at x = 10 of the open hall.
    d = driver(shipped("open_hall"), Pose2D(9.2, 0.0, 0.0))
    d.grip()
    records = d.push(20.0, torque_nm=4.0, seconds=2.0)
    last = records[-1]
    assert last.state == "idle" and not last.clusters
    assert last.damping_ns_per_m == pytest.approx(1033.33)
    assert last.u_d == pytest.approx(20.0 / 1033.33, rel=1e-3)
    assert last.command.omega_radps == pytest.approx(0.6 * last.omega_d, rel=1e-9)


def test_idle_damping_brings_a_moving_user_down(driver):
    # Start in the open, reach walking speed, then the same push in front of a wall.
    d = driver(shipped("open_hall"), Pose2D(0.0, 0.0, 0.0))
    d.grip()
    assert d.push(20.0, seconds=3.0)[-1].u_d > 0.4
    d.pose = Pose2D(9.2, 0.0, 0.0)
    records = d.push(10.0, seconds=1.5)
    # The front is 0.08 m from the wall, inside the 0.10 m stop margin: the shield stops the
    # robot in the first cycle, whatever the state and its damping (SPEC 12).
    assert all(r.command.u_mps == 0.0 for r in records)
    assert records[0].shield.reason == "stop"
    # Idle is taken after confirm_s (0.3 s), then the damping ramps up within 0.5 s; 10 N on
    # 1033.33 N·s/m then settles at 0.0097 m/s within a few 23 ms time constants.
    assert records[-1].state == "idle" and records[-1].damping_ns_per_m == pytest.approx(1033.33)
    assert records[-1].u_d < 0.01
