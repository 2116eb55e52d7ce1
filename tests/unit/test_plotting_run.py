"""What the run figure places where (walker.viz.run_figure): footprint times, near-miss starts,
state bands, the map extent. The figure itself, on real runs, is in tests/sim/test_run_figure.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.viz.run_figure import (
    MAP_MARGIN_M,
    episode_starts,
    footprint_indices,
    level_name,
    map_extent,
    pose_at,
    rectangle_corners,
    state_runs,
)

MAP_CORNERS = np.array([[-10.0, -5.0], [10.0, -5.0], [10.0, 5.0], [-10.0, 5.0]])


def test_footprints_every_two_seconds_and_at_the_end_while_moving():
    t = np.arange(0.3, 5.3, 0.01)
    x = 0.5 * (t - t[0])
    idx = footprint_indices(t, x, np.zeros_like(t), np.zeros_like(t), every_s=2.0)
    assert [round(t[i] - t[0], 2) for i in idx] == [0.0, 2.0, 4.0, 4.99]


def test_a_robot_standing_still_gets_one_footprint():
    t = np.arange(0.0, 10.0, 0.01)
    zero = np.zeros_like(t)
    assert footprint_indices(t, zero, zero, zero) == [0]
    assert footprint_indices(np.empty(0), np.empty(0), np.empty(0), np.empty(0)) == []


def test_turning_on_the_spot_draws_footprints():
    t = np.arange(0.0, 4.01, 0.01)
    zero = np.zeros_like(t)
    idx = footprint_indices(t, zero, zero, 0.5 * t, every_s=2.0)
    assert [round(t[i], 2) for i in idx] == [0.0, 2.0, 4.0]


def test_near_miss_starts_are_the_drops_below_and_a_first_sample_below():
    t = np.arange(8) * 0.05
    c = np.array([0.1, 0.2, 0.1, 0.1, 0.3, 0.12, math.inf, 0.05])
    assert episode_starts(t, c, 0.15) == pytest.approx([0.0, 0.1, 0.25, 0.35])
    assert episode_starts(t, np.full(8, math.inf), 0.15).size == 0
    assert episode_starts(np.empty(0), np.empty(0), 0.15).size == 0


def test_state_runs_last_until_the_next_one_and_a_period_past_the_end():
    t = np.array([0.3, 0.31, 0.32, 0.33, 0.34])
    states = np.array([0, 0, 1, 1, 3], dtype=float)
    assert state_runs(t, states, 0.01) == [
        (0.3, pytest.approx(0.32), 0), (0.32, pytest.approx(0.34), 1),
        (0.34, pytest.approx(0.35), 3)]
    assert state_runs(np.empty(0), np.empty(0), 0.01) == []


def test_pose_at_interpolates_the_heading_through_the_wrap():
    trace = {"t": np.array([0.0, 1.0]), "x": np.array([0.0, 2.0]), "y": np.array([1.0, 1.0]),
             "yaw": np.array([3.0, -3.0])}  # -3.0 is 3.28 rad, a small turn past pi
    x, y, yaw = pose_at(trace, np.array([0.5]))[0]
    assert (x, y) == pytest.approx((1.0, 1.0))
    assert math.cos(yaw) == pytest.approx(-1.0, abs=1e-3)  # pi, not 0


def test_extent_is_the_path_box_plus_the_margin_inside_the_map():
    xy = np.array([[-2.0, -1.0], [3.0, 0.5]])
    extent = map_extent(xy, (-2.0, -1.0, 0.0), (), MAP_CORNERS)
    m = MAP_MARGIN_M
    assert extent == pytest.approx((-2.0 - m, 3.0 + m, -1.0 - m, 0.5 + m))


def test_extent_covers_start_and_goal_regions_and_is_clipped_to_the_map():
    xy = np.array([[0.0, 0.0], [1.0, 0.0]])
    goal = (7.0, 1.0, 9.5, 4.0)  # x_min, y_min, x_max, y_max
    extent = map_extent(xy, (-3.0, 0.0, 0.0), [goal], MAP_CORNERS)
    # start -3 - 2 on the left; the goal's 9.5 + 2 and 4 + 2 clipped to the map's 10 and 5.
    assert extent == pytest.approx((-5.0, 10.0, -2.0, 5.0))


def test_extent_of_an_empty_trace_is_the_start_plus_margin():
    extent = map_extent(np.empty((0, 2)), (1.0, 1.0, 0.0), (), MAP_CORNERS)
    assert extent == pytest.approx((-1.0, 3.0, -1.0, 3.0))


def test_extent_wholly_off_the_map_is_left_unclipped():
    extent = map_extent(np.array([[30.0, 0.0]]), (30.0, 0.0, 0.0), (), MAP_CORNERS)
    assert extent == pytest.approx((28.0, 32.0, -2.0, 2.0))


def test_level_names_say_near_and_far():
    assert level_name(0, 2, 2.0) == "near level clusters (R=2 m)"
    assert level_name(1, 2, 4.0) == "far level clusters (R=4 m)"
    assert level_name(1, 3, 3.0) == "level 2 clusters (R=3 m)"
    assert level_name(0, 1, 2.5) == "level clusters (R=2.5 m)"


def test_rectangle_corners_go_round_anticlockwise():
    c = rectangle_corners((-0.1, 0.7, -0.3, 0.3))
    assert c.tolist() == [[-0.1, -0.3], [0.7, -0.3], [0.7, 0.3], [-0.1, 0.3]]
    area = 0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
    assert area == pytest.approx(0.8 * 0.6)
