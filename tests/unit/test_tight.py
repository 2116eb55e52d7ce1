"""The tight-space level (SPEC 6.1): its rectangle table against hand-computed samples, passages
in doors and corridors, and none on open floor before a wall."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.core.config import WalkerConfig
from walker.core.controller import Controller
from walker.core.grid import _NO_HIT, build_grid
from walker.core.messages import Pose2D
from walker.core.tight import plan_tight
from walker.world.raycast import cast_scan, lidar_pose_in_map

CFG = WalkerConfig()
FRONT = CFG.shield.footprint_front_m + CFG.tight.margin_m  # 0.77
HALF = CFG.shield.footprint_half_width_m + CFG.tight.margin_m  # 0.33


@pytest.fixture(scope="module")
def tight():
    c = Controller(CFG)
    return c, c.tight_geometry


def cell_of(g, x, y):
    res = g.config.resolution_m
    return (int(math.floor((y - g.y0_m) / res)) * g.nx + int(math.floor((x - g.x0_m) / res)))


def centre_of(g, x, y):
    return g.centres_m[cell_of(g, x, y)]


def test_the_straight_path_is_blocked_where_the_rectangle_first_covers_the_cell(tight):
    c, tg = tight
    g, b = c.geometry, tg.bundle
    mid = b.n_paths // 2
    assert b.phis_rad[mid] == 0.0
    step = CFG.tight.sample_step_m
    for x, y in [(0.8, 0.0), (1.7, 0.1), (2.6, -0.2), (1.2, 0.32)]:
        cx, cy = centre_of(g, x, y)
        assert abs(cy) <= HALF
        # The straight path's rectangle at sample s spans x up to s * step + FRONT.
        expected = max(1, math.ceil((cx - FRONT) / step - 1e-9))
        assert tg.first_hit[cell_of(g, x, y), mid] == expected, (x, y)
    # Beside the rectangle, or beyond the path's end plus the rectangle, nothing blocks it.
    for x, y in [(1.2, 0.36), (2.0 + FRONT + 0.06, 0.0)]:
        assert tg.first_hit[cell_of(g, x, y), mid] == _NO_HIT
    # Where the robot stands (grown rectangle at the origin) no cell blocks any path.
    assert (tg.first_hit[cell_of(g, 0.3, 0.3)] == _NO_HIT).all()


def plan_at(occ_map, pose, controller):
    scan = cast_scan(occ_map, lidar_pose_in_map(pose, CFG.grid), CFG.lidar)
    grid = build_grid(controller.geometry, scan)
    return plan_tight(controller.tight_geometry, grid, CFG.tight), scan


def door_map(make_box_map, width_m, wall_x=1.5):
    half = width_m / 2
    return make_box_map([(wall_x, -10.0, wall_x + 0.2, -half), (wall_x, half, wall_x + 0.2, 10.0)])


@pytest.mark.parametrize("width", [0.8, 0.9])
@pytest.mark.parametrize("offset", [0.0, 0.05])
def test_a_door_ahead_is_a_passage_through_its_centre(tight, make_box_map, width, offset):
    c, _ = tight
    level, _ = plan_at(door_map(make_box_map, width), Pose2D(0.0, -offset, 0.0), c)
    assert len(level.clusters) == 1
    passage = level.clusters[0]
    # The door's centre is `offset` to the left, 1.6 m ahead: the passage points at it.
    assert passage.phi_rad == pytest.approx(math.atan2(offset, 1.6), abs=0.05)
    assert 0 < passage.first_index and passage.last_index < level.n_paths - 1


def test_a_door_too_narrow_for_the_rectangle_is_no_passage(tight, make_box_map):
    c, _ = tight
    # 0.6 m: narrower than the grown rectangle (2 x 0.33 m).
    level, _ = plan_at(door_map(make_box_map, 0.6), Pose2D(0.0, 0.0, 0.0), c)
    assert level.clusters == ()
    assert not level.free[level.n_paths // 2]


def test_open_floor_before_a_wall_is_no_passage(tight, make_box_map):
    c, _ = tight
    # A plain wall 3.5 m ahead: the whole cone is free, the levels judge it.
    level, _ = plan_at(make_box_map([(3.5, -10.0, 3.7, 10.0)]), Pose2D(0.0, 0.0, 0.0), c)
    assert level.free.all() and level.clusters == ()
    # A wall at 45 deg: free on one side of the cone only, open floor again.
    occ = make_box_map([(x, x - 2.5, x + 0.2, x - 2.3) for x in np.arange(0.0, 6.0, 0.1)])
    level, _ = plan_at(occ, Pose2D(0.0, 0.0, 0.0), c)
    assert level.clusters == ()


def test_a_narrow_corridor_is_a_passage(tight, make_box_map):
    c, _ = tight
    corridor = make_box_map([(-1.0, 0.5, 8.0, 0.7), (-1.0, -0.7, 8.0, -0.5)])
    level, _ = plan_at(corridor, Pose2D(0.0, 0.0, 0.0), c)
    assert len(level.clusters) == 1
    assert level.clusters[0].phi_rad == pytest.approx(0.0, abs=0.03)


def room_door_map(make_box_map, width_m):
    """A door 1.5 m ahead into a 2 m deep room: the far level is blocked by the room's back
    wall, the near level sees only the open floor to either side of the user."""
    half = width_m / 2
    return make_box_map([(1.5, -10.0, 1.7, -half), (1.5, half, 1.7, 10.0),
                         (3.7, -10.0, 3.9, 10.0)])


def test_the_controller_guides_through_a_door_slowly(driver, make_box_map):
    d = driver(room_door_map(make_box_map, 0.9), Pose2D(0.0, 0.0, 0.0))
    d.grip()
    records = d.push(40.0, seconds=2.0)  # a firm push: u_d well above the tight cap
    last = records[-1]
    assert last.narrow and last.state == "assistive"
    assert last.selected is not None and last.selected.level_radius_m == CFG.tight.radius_m
    assert last.u_d > CFG.tight.max_speed_mps
    assert 0 < last.command.u_mps <= CFG.tight.max_speed_mps + 1e-9
    # Without the tight level the planner offers only the open floor beside the door.
    from dataclasses import replace

    off = replace(CFG, tight=replace(CFG.tight, enabled=False))
    d = driver(room_door_map(make_box_map, 0.9), Pose2D(0.0, 0.0, 0.0), off)
    d.grip()
    without = d.push(40.0, seconds=2.0)[-1]
    assert not without.narrow and without.tight is None
    assert all(abs(c.phi_rad) > 0.5 for c in without.clusters)
