"""Boxes that appear during a run: someone puts a box down in the rollator's way (SPEC 15).

A scenario's `obstacles:` (`walker.sim.scenario.ObstacleSpec`) are static boxes that are not
in the map. Each one is added to the world (`SimWorld.add_box`: a closed triangle mesh that
counts as a wall for contacts and clearance) at the first physics step that ends at or after
its `at_s` with its place clear, by `CLEAR_M`, of the rollator, its user and every person: a
box is put down beside people, not on them. From then on the lidar casts it exactly (a
`WallCaster` of the one box, `PlanarLidar.add_boxes`) and people keep away from it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from walker.core.messages import Pose2D
from walker.sim.engine import SimEngine
from walker.sim.lidar_caster import WallCaster
from walker.sim.people import PERSON_RADIUS_M, RobotShape, SimPeople, WallSet
from walker.sim.rollator import SimRollator
from walker.sim.scenario import ObstacleSpec
from walker.sim.world import SimWorld, box_frame

CLEAR_M = 0.1
"""A box appears only where it keeps this far from the rollator, its user and people."""


def _corners(frame: Pose2D, sx: float, sy: float) -> NDArray[np.float64]:
    """Corners (4, 2) of a rectangle [0, sx] x [0, sy] in `frame`, map frame."""
    c, s = math.cos(frame.yaw_rad), math.sin(frame.yaw_rad)
    local = np.array([[0.0, 0.0], [sx, 0.0], [sx, sy], [0.0, sy]])
    return np.stack([frame.x_m + c * local[:, 0] - s * local[:, 1],
                     frame.y_m + s * local[:, 0] + c * local[:, 1]], axis=1)


def rectangles_apart(a: NDArray[np.float64], b: NDArray[np.float64], gap_m: float) -> bool:
    """Whether two rectangles (corners (4, 2), in order) are more than `gap_m` apart along
    some edge normal (separating axes: enough for convex polygons, conservative by at most
    the corners' rounding for the gap)."""
    for poly in (a, b):
        for k in range(4):
            edge = poly[(k + 1) % 4] - poly[k]
            normal = np.array([-edge[1], edge[0]]) / math.hypot(*edge)
            pa, pb = a @ normal, b @ normal
            if pa.min() > pb.max() + gap_m or pb.min() > pa.max() + gap_m:
                return True
    return False


class AppearingObstacles:
    """The scenario's boxes, added when due (module docstring).

    Args:
        engine: the engine; its pre-step hook adds the boxes.
        world: the world that gets them.
        robot: the rollator (its lidar casts them; its place keeps them off it).
        robot_shape: the rollator with its user, as in `walker.sim.people`.
        specs: the boxes.
        people: the people, who keep away from the boxes and under whom none is put.
    """

    def __init__(self, engine: SimEngine, world: SimWorld, robot: SimRollator,
                 robot_shape: RobotShape, specs: Sequence[ObstacleSpec],
                 people: SimPeople | None = None) -> None:
        self.engine = engine
        self.world = world
        self.robot = robot
        self._shape = robot_shape
        self.people = people
        self._pending = sorted(specs, key=lambda s: s.at_s)
        self.appeared: list[tuple[float, ObstacleSpec, int]] = []
        """(run time, spec, body id) of each box that appeared."""
        engine.add_pre_step(self._pre_step)

    def _pre_step(self, dt: float) -> None:
        if not self._pending:
            return
        t_end = self.engine.time_s + dt
        for spec in [s for s in self._pending if s.at_s <= t_end + 1e-9]:
            if self._clear(spec):  # else: try again at the next step
                self._pending.remove(spec)
                self._add(spec, t_end)

    def _place(self, spec: ObstacleSpec) -> tuple[Pose2D, float, float, float]:
        sx, sy, sz = spec.extent_m
        return box_frame((float(spec.center[0]), float(spec.center[1])), (sx, sy),
                         spec.yaw_rad), sx, sy, sz

    def _clear(self, spec: ObstacleSpec) -> bool:
        frame, sx, sy, _ = self._place(spec)
        box = _corners(frame, sx, sy)
        shape = self._shape
        pose = self.robot.pose()
        robot = _corners(Pose2D(0.0, 0.0, 0.0), shape.x_max_m - shape.x_min_m,
                         2 * shape.half_width_m) + [shape.x_min_m, -shape.half_width_m]
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        robot = np.stack([pose.x_m + c * robot[:, 0] - s * robot[:, 1],
                          pose.y_m + s * robot[:, 0] + c * robot[:, 1]], axis=1)
        if not rectangles_apart(box, robot, CLEAR_M):
            return False
        if self.people is not None and len(self.people.positions):
            walls = WallSet(frame, np.array([[0.0, 0.0, sx, sy]]))
            d = np.linalg.norm(walls.vectors(self.people.positions), axis=2)
            if (d < PERSON_RADIUS_M + CLEAR_M).any():
                return False
        return True

    def _add(self, spec: ObstacleSpec, t_s: float) -> None:
        frame, sx, sy, sz = self._place(spec)
        body = self.world.add_box((float(spec.center[0]), float(spec.center[1])), (sx, sy, sz),
                                  spec.yaw_rad)
        self.robot.lidar.add_boxes(WallCaster([(0.0, 0.0, sx, sy)], frame, (0.0, sz),
                                              bodies=(body,), mimic_bullet_mesh=True))
        if self.people is not None:
            self.people.add_walls(WallSet(frame, np.array([[0.0, 0.0, sx, sy]])))
        self.appeared.append((t_s, spec, body))

    def remove(self) -> None:
        self.engine.remove_pre_step(self._pre_step)


def make_obstacles(engine: SimEngine, world: SimWorld, robot: SimRollator,
                   specs: Sequence[ObstacleSpec],
                   people: SimPeople | None) -> AppearingObstacles | None:
    """The scenario's appearing boxes, or None without any."""
    if not specs:
        return None
    return AppearingObstacles(engine, world, robot, RobotShape.of(robot.params), specs, people)
