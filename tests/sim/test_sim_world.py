"""World building: rectangle merge, walls, friction patches, collisions, clearance (SPEC 10)."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from walker.core.messages import Command, Pose2D
from walker.errors import ConfigError
from walker.sim.world import PATCH_RAISE_M, FrictionPatch, merge_rectangles

FRONT_M = 0.72  # front edge of the frame box ahead of the axle (RollatorParams defaults)


@pytest.mark.parametrize("seed", range(5))
def test_merged_rectangles_cover_the_occupied_cells_exactly_once(seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((40, 55)) < 0.3
    occ[10:20, 5:30] = True  # a wall-like block merges into few rectangles
    cover = np.zeros(occ.shape, dtype=int)
    rects = merge_rectangles(occ)
    for r0, c0, nr, nc in rects:
        cover[r0:r0 + nr, c0:c0 + nc] += 1
    np.testing.assert_array_equal(cover, occ.astype(int))
    runs = sum(np.count_nonzero(np.diff(np.concatenate(([0], row.astype(int), [0]))) == 1)
               for row in occ)
    assert len(rects) <= runs


def test_merge_of_a_closed_room_is_four_walls():
    occ = np.zeros((30, 40), dtype=bool)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = True
    assert len(merge_rectangles(occ)) == 4


@pytest.mark.parametrize("wall_shape", ["mesh", "boxes"])
def test_driving_into_a_wall_is_detected(sim, make_box_map, wall_shape):
    wall_x = 2.0
    occ = make_box_map([(wall_x, -2.0, wall_x + 0.2, 2.0)])
    with sim(occ, Pose2D(0.0, 0.0, 0.0), wall_shape=wall_shape) as robot:
        start = robot.min_clearance(max_distance_m=3.0)
        robot.apply_command(Command(0.5, 0.0))
        clearances, hit_at = [], None
        for _ in range(int(5.0 * 240)):
            robot.engine.step(1)
            if robot.engine.steps % 24 == 0:
                clearances.append(robot.min_clearance(max_distance_m=3.0))
            if hit_at is None and robot.in_collision():
                hit_at = robot.pose().x_m
        final = robot.min_clearance()
    assert start == pytest.approx(wall_x - FRONT_M, abs=0.01)
    assert np.all(np.diff(clearances[:10]) < 0)
    assert hit_at == pytest.approx(wall_x - FRONT_M, abs=0.02)
    assert final <= 1e-3


def test_clearance_is_inf_without_walls_in_reach(sim, make_box_map):
    with sim(make_box_map(size_m=12.0)) as robot:
        assert robot.min_clearance(max_distance_m=1.0) == float("inf")
        assert not robot.in_collision()


def test_wheel_on_a_patch_touches_only_the_patch(sim):
    patch = FrictionPatch(-0.5, 0.1, 0.5, 0.4, friction=0.05)
    with sim(patches=(patch,)) as robot:
        world = robot.world
        assert world.friction_at(0.0, 0.25) == 0.05
        assert world.friction_at(0.0, -0.25) == world.floor_friction
        top = p.getAABB(world.patch_ids[0], physicsClientId=robot.engine.client_id)[1][2]
        assert top == pytest.approx(PATCH_RAISE_M, abs=1e-4)
        touching = {c[2] for c in p.getContactPoints(bodyA=robot.body_id,
                                                     linkIndexA=robot._joint["left_wheel"],
                                                     physicsClientId=robot.engine.client_id)
                    if c[9] > 0}
    assert touching == {world.patch_ids[0]}


@pytest.mark.parametrize("bad", [dict(x_min_m=1.0, x_max_m=0.0), dict(friction=-0.1)])
def test_bad_patches_are_rejected(bad):
    args = dict(x_min_m=0.0, y_min_m=0.0, x_max_m=1.0, y_max_m=1.0, friction=0.1) | bad
    with pytest.raises(ConfigError):
        FrictionPatch(**args)
