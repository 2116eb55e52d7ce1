"""People walking near the rollator: a social-force model moving kinematic bodies (SPEC 15).

A scenario's `people:` and `crowd:` (`walker.sim.scenario.PersonSpec`, `CrowdSpec`) become
`SimPeople`: one PyBullet body per person, moved by this module, seen by the lidar and felt by
the rollator's chassis, but never pushed by anything (a person is not a box the rollator can
shove aside).

Bodies. A person is the plan-view envelope of a standing adult: an upright regular prism of
`PERSON_SIDES` = 32 faces whose vertices lie on a circle of `PERSON_RADIUS_M` = 0.23 m (half the
bideltoid shoulder breadth, about 0.46 m for an average man, 0.40 m for a woman: Pheasant and
Haslegrave, *Bodyspace*, 3rd ed., 2006), from the floor to `PERSON_HEIGHT_M` = 1.70 m (about
the mean stature of adults). The lidar's scan plane, 0.30 m up, meets a real person's shins; the
envelope stands in for both legs and whatever swings between them, so the controller sees a
person at least as large as they are. The body is a static triangle mesh (mass 0) in its own
collision group (`walker.sim.world.GROUP_PERSON`): the chassis collides with it and lidar rays
hit it; `walker.sim.lidar_caster` explains why a mesh and not a cylinder (Bullet's ray test).

Motion. A social-force model after Helbing and Molnar (1995), per unit mass, integrated at
`PERSON_HZ` = 40 Hz (semi-implicit Euler; the stiffest term, body contact, has
sqrt(k) / 40 Hz = 0.97, stable below 2); between two model steps a body moves along a straight
line at the new velocity, placed at every physics step (240 Hz), so the body, the lidar and the
contacts all see the same piecewise-linear path. Person a walking towards the
next point of its route (unit direction e_a, desired speed v0_a) feels (`social_accelerations`)

    driving        (v0_a e_a - v_a) / tau
    other people   w * (V0 / sigma) exp(-b / sigma) grad b,
                   2 b = sqrt((|r| + |r - v_b dt|)^2 - (|v_b| dt)^2),  r = x_a - x_b
    walls          w * A exp((r - d) / B) n          (each wall rectangle of the map; d and n
                                                      from its nearest point, r the body radius)
    the rollator   as a wall and as another person   (the rollator and its user as one
                                                      rectangle, d, n and b from its nearest
                                                      point, which walks at the robot's speed)
    body contact   k (reach - d) n when overlapping
    groups         k_g (d_c - (N - 1) / 2) towards the centre of the rest of its group, beyond
                   (N - 1) / 2 m (after the threshold of Moussaid et al. 2010)
    passing side   lambda_r |f . e_a| aside, for the part f . e_a < 0 of the repulsion that
                   opposes the walk: to the side f already pushes to, to the right when f is
                   straight back (our addition: without it two people, or a person and a
                   standing rollator or a pillar, meet head-on and stop)

with w = 1 for a source within phi = 100 degrees of e_a and c = 0.5 behind; then the speed is
capped at 1.3 v0_a. The constants (`SocialForceParams`) are Helbing and Molnar's (1995):
tau = 0.5 s, V0 = 2.1 m^2/s^2, sigma = 0.3 m, dt = 2 s, 2 phi = 200 degrees, c = 0.5,
v_max = 1.3 v0; and, for walls, the rollator and body contact, Helbing, Farkas and Vicsek's
(2000) A = 2000 N, B = 0.08 m, k = 1.2e5 kg/s^2, each over m = 80 kg. **Resolution**: Helbing
and Molnar's wall potential (U0 = 10 m^2/s^2, R = 0.2 m from the person's centre) holds a
person 0.4 m off a wall: in a 2 m corridor with a rollator in the middle nobody could pass it,
and a person met the rollator face to face and both stood (40 s in `oncoming-person`). The
short-range form of 2000 lets a person squeeze past with a hand's breadth to spare, as people
do.

Schedule. A person stands at their start until `start_at_s` of run time (and, if set, until the
robot comes within `start_when_robot_within_m`), then walks the route; at its last point they
stop (or, with `loop`, walk it again). A crowd's people wander: each walks to a random point of
the region, then to another.

Randomness. The crowd's starts, goals and speeds come from a stream of the run's root seed
that no other part draws from (`make_people`): the same seed gives the same people, and a
scenario without people draws nothing, so its runs are unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from walker.core.messages import Pose2D
from walker.errors import ScenarioError
from walker.sim.engine import SimEngine
from walker.sim.lidar_caster import Prisms, prism_mesh
from walker.sim.rollator import COLLISION_TOLERANCE_M
from walker.sim.rollator_params import RollatorParams
from walker.sim.scenario import CrowdSpec, PersonSpec, Region, Scenario
from walker.sim.world import GROUP_PERSON, MASK_PERSON, SimWorld
from walker.world.maps import OccupancyMap

PERSON_RADIUS_M = 0.23
"""Circumradius of a person's prism: half the shoulder breadth (module docstring)."""
PERSON_HEIGHT_M = 1.70
PERSON_SIDES = 32
"""Faces of the prism: it departs from its circle by 1.1 mm."""
PERSON_HZ = 40.0
"""Rate of the social-force model; bodies move at every physics step in between."""
TRACK_HZ = 10.0
"""Rate of the recorded person track (figure, run log)."""
USER_DEPTH_M = 0.5
"""Depth of the user behind the grips, as people see the rollator: they walk around both."""
ROBOT_TILT_SLACK_M = 0.1
"""How far the rollator's body may lean beyond its plan-view outline (handles 0.9 m up)."""
PLACE_MARGIN_M = 0.15
"""A crowd's person starts and aims at least this far from walls and from each other."""
STALL_MPS = 0.1
STALL_S = 5.0
"""A crowd's person slower than STALL_MPS for STALL_S picks another goal."""

_PERSON_RGBA = (0.2, 0.45, 0.75, 1.0)


@dataclass(frozen=True)
class SocialForceParams:
    """Constants of the social-force model, per unit mass (module docstring for sources).

    Attributes:
        tau_s: relaxation time of the driving term.
        people_v0_m2ps2, people_sigma_m: strength and range of the repulsion between people.
        anticipation_s: dt of the ellipse (how far ahead the other's walk is looked at).
        wall_a_mps2, wall_b_m: strength (at touching distance) and range of the repulsion of
            walls and the rollator.
        fov_half_angle_rad, behind_weight: sources beyond this angle from the walking
            direction act with this weight.
        max_speed_factor: speed cap, times the desired speed.
        contact_stiffness_ps2: body force per metre of overlap.
        pass_right_gain: share of the opposing repulsion turned to the walker's right.
        group_gain_ps2: cohesion of a group, per metre beyond its threshold.
        interaction_range_m: people and walls farther than this are not looked at (the forces
            are below 1e-3 m/s^2 there).
        waypoint_radius_m: a route point counts as passed within this distance.
        goal_radius_m: the last point counts as reached within this distance.
    """

    tau_s: float = 0.5
    people_v0_m2ps2: float = 2.1
    people_sigma_m: float = 0.3
    anticipation_s: float = 2.0
    wall_a_mps2: float = 2000.0 / 80.0
    wall_b_m: float = 0.08
    fov_half_angle_rad: float = math.radians(100.0)
    behind_weight: float = 0.5
    max_speed_factor: float = 1.3
    contact_stiffness_ps2: float = 1.2e5 / 80.0
    pass_right_gain: float = 0.5
    group_gain_ps2: float = 1.0
    interaction_range_m: float = 3.0
    waypoint_radius_m: float = 0.5
    goal_radius_m: float = 0.3


@dataclass(frozen=True)
class RobotShape:
    """The rollator with its user as people see it: a rectangle in the robot frame, moving.

    Attributes:
        x_min_m, x_max_m, half_width_m: the rectangle, robot frame (origin at the rear axle).
        pose: where the robot is (map frame).
        v_mps: its forward speed.
    """

    x_min_m: float
    x_max_m: float
    half_width_m: float
    pose: Pose2D = Pose2D(0.0, 0.0, 0.0)
    v_mps: float = 0.0

    @classmethod
    def of(cls, params: RollatorParams, user_depth_m: float = USER_DEPTH_M) -> RobotShape:
        """The frame, the grips and, behind them, the user (`USER_DEPTH_M`; 0: the rollator
        alone)."""
        (cx, cy, _), (sx, sy, _) = params.frame_center_m, params.frame_size_m
        rear = min(cx - sx / 2, params.handle_x_m - params.grip_length_m) - user_depth_m
        half = max(abs(cy) + sy / 2, params.handle_offset_m + params.post_size_m[1] / 2)
        return cls(rear, cx + sx / 2, half)

    def at(self, pose: Pose2D, v_mps: float) -> RobotShape:
        return RobotShape(self.x_min_m, self.x_max_m, self.half_width_m, pose, v_mps)

    def nearest(self, xy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Nearest points (n, 2) of the rectangle to map points (n, 2), map frame, and whether
        each point is inside."""
        c, s = math.cos(self.pose.yaw_rad), math.sin(self.pose.yaw_rad)
        dx, dy = xy[:, 0] - self.pose.x_m, xy[:, 1] - self.pose.y_m
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        qx = np.clip(lx, self.x_min_m, self.x_max_m)
        qy = np.clip(ly, -self.half_width_m, self.half_width_m)
        inside = (qx == lx) & (qy == ly)
        return np.stack([self.pose.x_m + c * qx - s * qy, self.pose.y_m + s * qx + c * qy],
                        axis=1), inside


@dataclass(frozen=True)
class WallSet:
    """Axis-aligned wall rectangles (k, 4) = (x_min, y_min, x_max, y_max) in a frame."""

    frame: Pose2D
    rects_m: NDArray[np.float64]

    @classmethod
    def of_world(cls, world: SimWorld) -> WallSet:
        """The merged wall rectangles of a world, in its map's frame."""
        r = np.asarray(world.rectangles, dtype=np.float64).reshape(-1, 4)
        res = world.occ_map.resolution_m
        rects = np.stack([r[:, 1] * res, r[:, 0] * res, (r[:, 1] + r[:, 3]) * res,
                          (r[:, 0] + r[:, 2]) * res], axis=1)
        return cls(world.occ_map.origin, rects)

    def vectors(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """From each rectangle's nearest point to each map point: (n, k, 2), map frame (zero
        for a point inside a rectangle)."""
        f = self.frame
        c, s = math.cos(f.yaw_rad), math.sin(f.yaw_rad)
        dx, dy = xy[:, 0] - f.x_m, xy[:, 1] - f.y_m
        lx, ly = (c * dx + s * dy)[:, None], (-s * dx + c * dy)[:, None]
        r = self.rects_m
        vx = lx - np.clip(lx, r[:, 0], r[:, 2])
        vy = ly - np.clip(ly, r[:, 1], r[:, 3])
        return np.stack([c * vx - s * vy, s * vx + c * vy], axis=2)


_TINY = 1e-12


def _ellipse(rx: NDArray[np.float64], ry: NDArray[np.float64], sx: NDArray[np.float64],
             sy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                NDArray[np.float64]]:
    """Helbing and Molnar's ellipse for r = (rx, ry) (from the other to the walker) and the
    other's walk s = v dt = (sx, sy): the semi-minor axis b and its gradient with respect to r,
    (gx, gy). Arrays broadcast; the components are kept apart, numpy's per-call cost being
    most of the cost at a few people."""
    d1 = np.maximum(np.hypot(rx, ry), _TINY)
    ax, ay = rx - sx, ry - sy
    d2 = np.maximum(np.hypot(ax, ay), _TINY)
    q = d1 + d2
    b = 0.5 * np.sqrt(np.maximum(q * q - (sx * sx + sy * sy), 0.0))
    k = q / (4.0 * np.maximum(b, _TINY))
    return b, k * (rx / d1 + ax / d2), k * (ry / d1 + ay / d2)


def _weight(ex: NDArray[np.float64], ey: NDArray[np.float64], fx: NDArray[np.float64],
            fy: NDArray[np.float64], prm: SocialForceParams) -> NDArray[np.float64]:
    """Field of view: 1 for a force whose source (along -f) lies within phi of the walking
    direction e, else c."""
    toward = -(ex * fx + ey * fy)
    inside = toward >= np.hypot(fx, fy) * math.cos(prm.fov_half_angle_rad)
    return np.where(inside, 1.0, prm.behind_weight)


def social_accelerations(
    pos: NDArray[np.float64], vel: NDArray[np.float64], e: NDArray[np.float64],
    v0: NDArray[np.float64], prm: SocialForceParams, *,
    walls: Sequence[WallSet] = (), robot: RobotShape | None = None,
    group: NDArray[np.intp] | None = None, radius_m: float = PERSON_RADIUS_M,
) -> NDArray[np.float64]:
    """Accelerations (n, 2) of people at `pos` with velocities `vel`, walking directions `e`
    (unit, or zero for who stands) at desired speeds `v0` (module docstring).

    Args:
        pos, vel, e: (n, 2), map frame.
        v0: (n,) desired speeds, m/s.
        prm: the constants.
        walls: wall rectangles.
        robot: the rollator, where it is now.
        group: (n,) group index per person, -1 for none.
        radius_m: body radius, for the contact force.
    """
    n = len(pos)
    px, py, ex, ey = pos[:, 0], pos[:, 1], e[:, 0], e[:, 1]
    acc_x = (v0 * ex - vel[:, 0]) / prm.tau_s
    acc_y = (v0 * ey - vel[:, 1]) / prm.tau_s
    k, reach = prm.contact_stiffness_ps2, prm.interaction_range_m
    social = prm.people_v0_m2ps2 / prm.people_sigma_m
    # All but the contact forces, for the passing side.
    rep_x, rep_y = np.zeros(n), np.zeros(n)
    if n > 1:
        rx, ry = px[:, None] - px, py[:, None] - py  # [a, b]: from b to a
        d = np.hypot(rx, ry)
        near = (d < reach) & (d > 0.0)  # not oneself
        step = prm.anticipation_s
        b, gx, gy = _ellipse(rx, ry, step * vel[:, 0], step * vel[:, 1])
        mag = near * (social * np.exp(-b / prm.people_sigma_m))
        fx, fy = mag * gx, mag * gy
        w = _weight(ex[:, None], ey[:, None], fx, fy, prm)
        rep_x += (w * fx).sum(axis=1)
        rep_y += (w * fy).sum(axis=1)
        touch = near * (k * np.maximum(2 * radius_m - d, 0.0) / np.maximum(d, _TINY))
        acc_x += (touch * rx).sum(axis=1)
        acc_y += (touch * ry).sum(axis=1)
    for ws in walls:
        v = ws.vectors(pos)  # (n, k, 2)
        vx, vy = v[..., 0], v[..., 1]
        d = np.hypot(vx, vy)
        ok = (d > 0.0) & (d < reach)
        inv = ok / np.maximum(d, _TINY)
        mag = prm.wall_a_mps2 * np.exp((radius_m - d) / prm.wall_b_m) * inv
        fx, fy = mag * vx, mag * vy
        w = _weight(ex[:, None], ey[:, None], fx, fy, prm)
        rep_x += (w * fx).sum(axis=1)
        rep_y += (w * fy).sum(axis=1)
        touch = k * np.maximum(radius_m - d, 0.0) * inv
        acc_x += (touch * vx).sum(axis=1)
        acc_y += (touch * vy).sum(axis=1)
    if robot is not None:
        q, inside = robot.nearest(pos)
        rx, ry = px - q[:, 0], py - q[:, 1]
        d = np.hypot(rx, ry)
        ok = (d < reach) & ~inside
        inv = ok / np.maximum(d, _TINY)
        # As a wall (short range) and as a walker (its walk anticipated, long range).
        c, s = math.cos(robot.pose.yaw_rad), math.sin(robot.pose.yaw_rad)
        step = robot.v_mps * prm.anticipation_s
        b, gx, gy = _ellipse(rx, ry, np.full(n, c * step), np.full(n, s * step))
        wall = prm.wall_a_mps2 * np.exp((radius_m - d) / prm.wall_b_m) * inv
        walker = ok * (social * np.exp(-b / prm.people_sigma_m))
        fx, fy = wall * rx + walker * gx, wall * ry + walker * gy
        w = _weight(ex, ey, fx, fy, prm)
        rep_x += w * fx
        rep_y += w * fy
        touch = k * np.maximum(radius_m - d, 0.0) * inv
        acc_x += touch * rx
        acc_y += touch * ry
    # Passing side: the part of the repulsion against the walk also turns the walker aside,
    # to the side the repulsion already pushes to, and to the right, (e_y, -e_x), when it
    # pushes straight back.
    against = prm.pass_right_gain * np.minimum(rep_x * ex + rep_y * ey, 0.0)
    side = np.where(rep_x * ey - rep_y * ex < 0.0, -1.0, 1.0)  # the sign of rep . right
    acc = np.stack([acc_x + rep_x - side * against * ey, acc_y + rep_y + side * against * ex],
                   axis=1)
    if group is not None and (group >= 0).any():
        for g in np.unique(group[group >= 0]):
            members = np.flatnonzero(group == g)
            if len(members) < 2:
                continue
            threshold = (len(members) - 1) / 2
            total = pos[members].sum(axis=0)
            for i in members:
                centre = (total - pos[i]) / (len(members) - 1)
                to = centre - pos[i]
                dc = float(np.hypot(*to))
                if dc > threshold:
                    acc[i] += prm.group_gain_ps2 * (dc - threshold) * to / dc
    return acc


@dataclass
class _Walker:
    """One person's schedule: route, pace, start condition, wandering region."""

    start: tuple[float, float]
    waypoints: list[tuple[float, float]]
    speed_mps: float
    start_at_s: float
    trigger_m: float | None = None
    loop: bool = False
    group: int = -1
    wander: Region | None = None
    rng: np.random.Generator | None = None  # a wanderer's next goals
    index: int = 0
    active: bool = False
    arrived: bool = False
    stalled_s: float = 0.0


@dataclass
class PeopleTrack:
    """The people's places over a run at `TRACK_HZ`: t (m,), xy (m, n, 2), walking (m, n)."""

    t: list[float] = field(default_factory=list)
    xy: list[NDArray[np.float64]] = field(default_factory=list)
    walking: list[NDArray[np.bool_]] = field(default_factory=list)

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        n = self.xy[0].shape[0] if self.xy else 0
        return {"t": np.asarray(self.t, dtype=np.float64),
                "xy": np.asarray(self.xy, dtype=np.float64).reshape(-1, n, 2),
                "walking": np.asarray(self.walking, dtype=bool).reshape(-1, n)}


def _free_clearance(occ: OccupancyMap) -> NDArray[np.float64]:
    """Per cell, the distance to the nearest cell that is not free (occupied or unknown), m."""
    return distance_transform_edt(occ.free) * occ.resolution_m


def _clear_at(clear: NDArray[np.float64], occ: OccupancyMap, x: float, y: float) -> float:
    rows, cols = occ.world_to_cell(np.array([x]), np.array([y]))
    if not occ.in_bounds(rows, cols)[0]:
        return 0.0
    return float(clear[rows[0], cols[0]])


def body_links(client_id: int, body: int) -> tuple[int, ...]:
    """The rollator's links that can touch a wall or a person: every link with a collision
    shape but the wheels, whose floor spheres collide with the floor only (as
    `walker.sim.rollator.SimRollator` files them)."""
    links = []
    for link in range(-1, p.getNumJoints(body, physicsClientId=client_id)):
        if link >= 0:
            name = p.getJointInfo(body, link, physicsClientId=client_id)[12].decode()
            if name.endswith("wheel"):
                continue
        if p.getCollisionShapeData(body, link, physicsClientId=client_id):
            links.append(link)
    return tuple(links)


def check_people(scenario: Scenario, occ_map: OccupancyMap,
                 params: RollatorParams | None = None) -> None:
    """Refuse people who would start inside a wall, off the map, on the rollator or on one
    another, or walk to a point off the free space: such a run would test nothing.

    Raises:
        ScenarioError: naming the scenario, the person and the point.
    """
    if not scenario.has_people:
        return
    clear = _free_clearance(occ_map)
    # A cell centre within r + half a cell diagonal of the nearest non-free cell's centre.
    need = PERSON_RADIUS_M + occ_map.resolution_m * 0.75
    shape = RobotShape.of(params or RollatorParams()).at(scenario.start_pose, 0.0)
    starts: list[tuple[float, float]] = []
    for i, person in enumerate(scenario.people):
        where = f"{scenario.name}: people[{i}]"
        sx, sy = float(person.start[0]), float(person.start[1])
        if _clear_at(clear, occ_map, sx, sy) < need:
            raise ScenarioError(f"{where}: start [{sx:g}, {sy:g}] puts the person in or against "
                                f"a wall or off the free space of the map "
                                f"({occ_map.describe_extent()})")
        q, inside = shape.nearest(np.array([[sx, sy]]))
        if inside[0] or math.hypot(sx - q[0, 0], sy - q[0, 1]) < PERSON_RADIUS_M:
            raise ScenarioError(f"{where}: start [{sx:g}, {sy:g}] puts the person on the "
                                "rollator or its user")
        for j, (ox, oy) in enumerate(starts):
            if math.hypot(sx - ox, sy - oy) < 2 * PERSON_RADIUS_M:
                raise ScenarioError(f"{where}: start [{sx:g}, {sy:g}] overlaps people[{j}]")
        starts.append((sx, sy))
        for wx, wy in person.waypoints:
            if _clear_at(clear, occ_map, wx, wy) < need:
                raise ScenarioError(f"{where}: route point [{wx:g}, {wy:g}] is in or against a "
                                    "wall or off the free space of the map")
    for i, crowd in enumerate(scenario.crowd):
        g = crowd.region
        corners = [(g.x_min, g.y_min), (g.x_max, g.y_max)]
        rows, cols = occ_map.world_to_cell(*np.array(corners).T)
        if not occ_map.in_bounds(rows, cols).all():
            raise ScenarioError(f"{scenario.name}: crowd[{i}].region leaves the map "
                                f"({occ_map.describe_extent()})")


class SimPeople:
    """The people of a scenario in a PyBullet world (module docstring).

    Args:
        engine: the engine; its pre-step hook moves the people.
        world: the world (walls, map); a box that appears is added with `add_walls`.
        robot_body: the rollator's body id (contacts, clearance).
        robot_shape: the rollator as people see it (`RobotShape.of`).
        robot_state: returns the robot's pose and forward speed now (a person sees it).
        people: listed people.
        crowds: random crowds.
        rng: the people's random stream (crowds).
        params: the model's constants.
    """

    radius_m = PERSON_RADIUS_M
    height_m = PERSON_HEIGHT_M

    def __init__(self, engine: SimEngine, world: SimWorld, robot_body: int,
                 robot_shape: RobotShape, robot_state: Callable[[], tuple[Pose2D, float]],
                 people: Sequence[PersonSpec] = (), crowds: Sequence[CrowdSpec] = (),
                 rng: np.random.SeedSequence | None = None,
                 params: SocialForceParams | None = None) -> None:
        self.engine = engine
        self.world = world
        self.params = params or SocialForceParams()
        self._cid = engine.client_id
        self._robot = robot_body
        self._robot_links = body_links(self._cid, robot_body)
        self._shape = robot_shape
        # The rollator alone, to pass over the people too far for a contact query.
        self._body = dataclasses.replace(robot_shape, x_min_m=robot_shape.x_min_m + USER_DEPTH_M)
        self._robot_state = robot_state
        self._walls: list[WallSet] = [WallSet.of_world(world)]
        self._clear = _free_clearance(world.occ_map)
        self._seed = rng or np.random.SeedSequence(0)
        self.walkers = self._walkers(people, crowds, robot_state()[0])
        n = len(self.walkers)
        self._k = 0  # model steps taken: the model's time is k / PERSON_HZ
        self._h = 1.0 / PERSON_HZ
        self._t0 = engine.time_s
        self._pos = np.array([w.start for w in self.walkers], dtype=np.float64).reshape(n, 2)
        self._vel = np.zeros((n, 2))  # velocity over the current model interval
        self._stepped = False
        self._placed = self._pos.copy()
        self._group = np.array([w.group for w in self.walkers], dtype=np.intp)
        self._vmax = np.array([w.speed_mps for w in self.walkers]) * self.params.max_speed_factor
        self.body_ids = self._build_bodies()
        self.bodies = frozenset(self.body_ids)
        self._touching: set[int] = set()
        self.collisions = 0
        self.clearance: dict[str, list[float]] = {"t": [], "clearance_m": []}
        self.track = PeopleTrack()
        self._track_next = self._t0
        engine.add_pre_step(self._pre_step)

    # ---- set-up ----------------------------------------------------------------------------
    def _crowd_rng(self, index: int, offset: int) -> np.random.Generator:
        """Crowd `index`'s own stream: a child of the people's stream, keyed by the crowd's
        place in the list and its `seed_offset`."""
        ss = self._seed
        return np.random.default_rng(np.random.SeedSequence(
            ss.entropy, spawn_key=(*ss.spawn_key, index, offset)))

    def _walkers(self, people: Sequence[PersonSpec], crowds: Sequence[CrowdSpec],
                 robot: Pose2D) -> list[_Walker]:
        groups: dict[str, int] = {}
        out = []
        for spec in people:
            g = -1 if spec.group is None else groups.setdefault(spec.group, len(groups))
            out.append(_Walker((float(spec.start[0]), float(spec.start[1])),
                               list(spec.waypoints), spec.speed_mps, spec.start_at_s,
                               spec.start_when_robot_within_m, spec.loop, g))
        # A group walks at the pace of its slowest member.
        for g in set(groups.values()):
            pace = min(w.speed_mps for w in out if w.group == g)
            for w in out:
                if w.group == g:
                    w.speed_mps = pace
        taken = [w.start for w in out]
        for ci, crowd in enumerate(crowds):
            rng = self._crowd_rng(ci, crowd.seed_offset)
            shape = self._shape.at(robot, 0.0)
            for _ in range(crowd.n):
                start = self._draw_point(rng, crowd.region, taken, shape, crowd.clear_of_robot_m)
                taken.append(start)
                speed = float(np.clip(rng.normal(crowd.speed_mps, crowd.speed_std_mps), 0.5, 2.0))
                goal = self._draw_point(rng, crowd.region, (), None, 0.0)
                out.append(_Walker(start, [goal], speed, crowd.start_at_s, wander=crowd.region,
                                   rng=rng))
        return out

    def _draw_point(self, rng: np.random.Generator, region: Region,
                    taken: Sequence[tuple[float, float]], robot: RobotShape | None,
                    clear_of_robot_m: float) -> tuple[float, float]:
        """A random free point of the region, clear of the walls, of `taken` and of the robot."""
        occ = self.world.occ_map
        need = PERSON_RADIUS_M + PLACE_MARGIN_M + occ.resolution_m
        for _ in range(1000):
            x = float(rng.uniform(region.x_min, region.x_max))
            y = float(rng.uniform(region.y_min, region.y_max))
            if _clear_at(self._clear, occ, x, y) < need:
                continue
            if any(math.hypot(x - tx, y - ty) < 2 * PERSON_RADIUS_M + PLACE_MARGIN_M
                   for tx, ty in taken):
                continue
            if robot is not None:
                q, inside = robot.nearest(np.array([[x, y]]))
                if inside[0] or math.hypot(x - q[0, 0], y - q[0, 1]) < max(
                        clear_of_robot_m, PERSON_RADIUS_M + PLACE_MARGIN_M):
                    continue
            return x, y
        raise ScenarioError(f"no free place for a person in the crowd region {region}: make it "
                            "larger, or the crowd smaller")

    def _build_bodies(self) -> tuple[int, ...]:
        if not self.walkers:
            return ()
        cid = self._cid
        verts, idx = prism_mesh(PERSON_RADIUS_M, PERSON_SIDES, (0.0, PERSON_HEIGHT_M))
        shape = p.createCollisionShape(p.GEOM_MESH, vertices=verts.tolist(), indices=idx.tolist(),
                                       flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid)
        visual = -1
        if self.engine.config.gui:
            visual = p.createVisualShape(p.GEOM_CYLINDER, radius=PERSON_RADIUS_M,
                                         length=PERSON_HEIGHT_M, rgbaColor=_PERSON_RGBA,
                                         visualFramePosition=(0, 0, PERSON_HEIGHT_M / 2),
                                         physicsClientId=cid)
        ids = []
        for x, y in self._pos:
            body = p.createMultiBody(0.0, shape, visual, (float(x), float(y), 0.0),
                                     useMaximalCoordinates=True, physicsClientId=cid)
            p.setCollisionFilterGroupMask(body, -1, GROUP_PERSON, MASK_PERSON,
                                          physicsClientId=cid)
            p.changeDynamics(body, -1, lateralFriction=0.5, restitution=0.0,
                             physicsClientId=cid)
            ids.append(body)
        return tuple(ids)

    def add_walls(self, walls: WallSet) -> None:
        """Walls people keep away from from now on (a box that appeared)."""
        self._walls.append(walls)

    # ---- what others see -------------------------------------------------------------------
    def prisms(self) -> Prisms:
        """The people's bodies where they are now, for the lidar."""
        return Prisms(self._placed, PERSON_RADIUS_M, PERSON_SIDES, (0.0, PERSON_HEIGHT_M))

    @property
    def positions(self) -> NDArray[np.float64]:
        """Where the people are now, (n, 2), map frame."""
        return self._placed

    @property
    def walking(self) -> NDArray[np.bool_]:
        return np.array([w.active and not w.arrived for w in self.walkers], dtype=bool)

    # ---- stepping --------------------------------------------------------------------------
    def _pre_step(self, dt: float) -> None:
        """Before a physics step: the people where they are at its end."""
        if not self.walkers:
            return
        t_end = self.engine.time_s + dt
        h = self._h
        if not self._stepped:
            self._vel = self._model_step(self._t0)
            self._stepped = True
        # Model interval k covers [t0 + k h, t0 + (k + 1) h]; move on to the one holding t_end.
        while t_end > self._t0 + (self._k + 1) * h + 1e-9:
            self._pos = self._pos + h * self._vel
            self._k += 1
            self._vel = self._model_step(self._t0 + self._k * h)
        placed = self._pos + (t_end - self._t0 - self._k * h) * self._vel
        cid = self._cid
        for i in np.flatnonzero(np.any(placed != self._placed, axis=1)):
            p.resetBasePositionAndOrientation(self.body_ids[i], (placed[i, 0], placed[i, 1], 0.0),
                                              (0.0, 0.0, 0.0, 1.0), physicsClientId=cid)
        self._placed = placed
        if t_end >= self._track_next - 1e-9:
            self.track.t.append(t_end)
            self.track.xy.append(placed.copy())
            self.track.walking.append(self.walking)
            self._track_next += 1.0 / TRACK_HZ

    def _model_step(self, t: float) -> NDArray[np.float64]:
        """The velocities (n, 2) over the model interval that starts at `t`."""
        pose, v = self._robot_state()
        prm = self.params
        n = len(self.walkers)
        e = np.zeros((n, 2))
        v0 = np.zeros(n)
        for i, w in enumerate(self.walkers):
            if not w.active:
                if t + 1e-9 < w.start_at_s:
                    continue
                if w.trigger_m is not None and math.hypot(
                        pose.x_m - w.start[0], pose.y_m - w.start[1]) > w.trigger_m:
                    continue
                w.active = True
            e[i], v0[i] = self._heading(w, self._pos[i])
        walking = np.array([w.active for w in self.walkers])
        acc = social_accelerations(self._pos, self._vel, e, v0, prm, walls=self._walls,
                                   robot=self._shape.at(pose, v), group=self._group)
        vel = np.where(walking[:, None], self._vel + self._h * acc, 0.0)
        speed = np.linalg.norm(vel, axis=1)
        over = speed > self._vmax
        vel[over] *= (self._vmax[over] / speed[over])[:, None]
        self._unstall(speed)
        return vel

    def _unstall(self, speed: NDArray[np.float64]) -> None:
        """A wanderer held up for `STALL_S` (a pillar, a knot of people) picks another goal."""
        for i, w in enumerate(self.walkers):
            if w.wander is None or w.rng is None or not w.active or w.arrived:
                continue
            w.stalled_s = w.stalled_s + self._h if speed[i] < STALL_MPS else 0.0
            if w.stalled_s > STALL_S:
                w.waypoints[0] = self._draw_point(w.rng, w.wander, (), None, 0.0)
                w.stalled_s = 0.0

    def _heading(self, w: _Walker, at: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        """Walking direction and desired speed of a walker at `at`; advances its route."""
        prm = self.params
        # Every point may be within reach at once (a short loop): one pass over the route then.
        for _ in range(len(w.waypoints) + 2):
            tx, ty = w.waypoints[w.index]
            d = math.hypot(tx - at[0], ty - at[1])
            last = w.index == len(w.waypoints) - 1
            if not last and d < prm.waypoint_radius_m:
                w.index += 1
                continue
            if last and d < prm.goal_radius_m:
                if w.loop:
                    w.index = 0
                    continue
                if w.wander is not None and w.rng is not None:
                    w.waypoints[0] = self._draw_point(w.rng, w.wander, (), None, 0.0)
                    continue
                w.arrived = True
                return np.zeros(2), 0.0
            break
        else:
            w.arrived = True
            return np.zeros(2), 0.0
        w.arrived = False
        return np.array([(tx - at[0]) / d, (ty - at[1]) / d]), w.speed_mps

    # ---- observers -------------------------------------------------------------------------
    def check_contacts(self) -> int:
        """Count the people the robot has just come to touch (rising edges, per person);
        returns how many touch it now."""
        if not self.walkers:
            return 0
        touching = {c[2] for c in p.getContactPoints(bodyA=self._robot, physicsClientId=self._cid)
                    if c[2] in self.bodies and c[8] <= COLLISION_TOLERANCE_M}
        self.collisions += len(touching - self._touching)
        self._touching = touching
        return len(touching)

    def min_clearance(self, robot: Pose2D, max_distance_m: float) -> float:
        """Smallest distance between the robot's body (the links that can touch a person, as
        for walls: not the wheels' floor spheres) and a person; inf beyond the radius."""
        best = math.inf
        if not self.walkers:
            return best
        # Only people whose body comes within the radius of the rollator's plan-view outline
        # (with a margin for its tilt) are asked of Bullet.
        q, _ = self._body.at(robot, 0.0).nearest(self._placed)
        d = np.hypot(self._placed[:, 0] - q[:, 0], self._placed[:, 1] - q[:, 1])
        for i in np.flatnonzero(d < PERSON_RADIUS_M + max_distance_m + ROBOT_TILT_SLACK_M):
            for link in self._robot_links:
                for c in p.getClosestPoints(self._robot, self.body_ids[i], max_distance_m,
                                            linkIndexA=link, physicsClientId=self._cid):
                    best = min(best, c[8])
        return best

    def sample_clearance(self, t: float, robot: Pose2D, max_distance_m: float) -> float:
        """Record the body-to-person clearance at run time t (`clearance`)."""
        c = self.min_clearance(robot, max_distance_m)
        self.clearance["t"].append(t)
        self.clearance["clearance_m"].append(c)
        return c

    def clearance_arrays(self) -> dict[str, NDArray[np.float64]]:
        return {k: np.asarray(v, dtype=np.float64) for k, v in self.clearance.items()}

    def remove(self) -> None:
        """Stop moving the people (their bodies go with the engine)."""
        self.engine.remove_pre_step(self._pre_step)


def make_people(engine: SimEngine, world: SimWorld, robot_body: int, params: RollatorParams,
                scenario: Scenario, root: np.random.Generator,
                robot_state: Callable[[], tuple[Pose2D, float]]) -> SimPeople | None:
    """The scenario's people, or None without any (nothing is drawn from `root` then).

    Their random stream is a further child of the run's root generator, spawned after the
    others: the sensors', the user's and the grip offsets' streams stay what they were.
    """
    if not scenario.has_people:
        return None
    (stream,) = root.spawn(1)
    return SimPeople(engine, world, robot_body, RobotShape.of(params), robot_state,
                     scenario.people, scenario.crowd, stream.bit_generator.seed_seq)
