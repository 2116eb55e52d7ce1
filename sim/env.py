"""The simulated-robot environment: world, rollator, user, sensors and their scheduler (SPEC 10-11).

One `SimEnv` is what every simulated runner drives, so they all simulate the same robot:

* `walker sim` and `walker run --clock sim` step it on a simulated clock (`SimClockIO`), as fast
  as the machine goes;
* `walker run` on the simulator paces it to the wall clock (`walker.sim.realtime_io.SimIO`);
* a Gymnasium environment can step it directly: `reset(seed)`, then `step(command)`.

Per physics step (240 Hz), in this order: the user (who sees the true state, as a person sees
the world) sets the hand forces; the engine steps; every sensor whose period has elapsed fires
(F/T and odometry 100 Hz, lidar 40 Hz, each on its own `RateTimer`); the safety observers run
(contacts with walls at 100 Hz; ground-truth clearance and tilt at 20 Hz once the drives have
been set, i.e. over the controlled part of a run, after the tare). The hand forces are
therefore applied at the physics rate whatever the controller's rate; a grip offset is drawn
each time the hands take hold (SPEC 2, thesis 5.1.2).

Randomness comes from one seed, split into the sensors', the user's and the grip offsets'
streams: the same seed gives the same run, bit for bit.

People and boxes that appear (SPEC 15, `walker.sim.people`, `walker.sim.obstacles`) move and
appear in the engine's pre-step hooks; contacts with people are counted at the contact rate and
the person clearance sampled with the wall clearance. A scenario without them adds nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.errors import ScenarioError
from walker.sim.engine import EngineConfig, RateTimer, SimEngine
from walker.sim.metrics import CLEARANCE_SEARCH_M
from walker.sim.obstacles import AppearingObstacles, make_obstacles
from walker.sim.people import SimPeople, check_people, make_people
from walker.sim.rollator import GroundTruth, SimRollator
from walker.sim.rollator_params import RollatorParams
from walker.sim.scenario import Scenario
from walker.sim.user import HandForces, make_user
from walker.sim.world import FrictionPatch, SimWorld
from walker.world.maps import OccupancyMap, load_map
from walker.world.plan_cycle import resolve_map

TARE_S = 0.3
"""The user keeps their hands off this long after reset, for the tare (SPEC 2)."""
CONTACT_HZ = 100.0
CLEARANCE_HZ = 20.0
TIP_OVER_RAD = 0.5
"""A robot tilted further than this has tipped over: the environment reports a fault."""
CLEARANCE_FIELDS = ("t", "clearance_m", "v_true")
"""The ground-truth clearance series at CLEARANCE_HZ: time, body-to-wall distance (inf when no
wall is within the search radius) and the true speed at that instant."""

_NO_HANDS = HandForces((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, False)


def clearance_search_m(sc: Scenario) -> float:
    """How far to look for walls: 1 m, or farther if the success criterion needs it checked."""
    need = sc.success.min_clearance_m
    return max(CLEARANCE_SEARCH_M, need) if need is not None else CLEARANCE_SEARCH_M


@dataclass(frozen=True)
class Observation:
    """What one physics step delivered: the sensor samples that fired (None: not this step).

    Attributes:
        t_s: simulated time after the step, s.
        wrenches: (left, right) handle F/T frames, sensor frames.
        odometry: wheel odometry.
        scan: lidar scan (None also inside a lidar dropout).
        truth: the true state, for evaluation only (a controller must not read it).
        fault: why the simulation cannot go on (e.g. tipped over), or None.
    """

    t_s: float
    wrenches: tuple[Wrench, Wrench] | None
    odometry: Odometry | None
    scan: LaserScan | None
    truth: GroundTruth
    fault: str | None


def footprint_points(params: RollatorParams, spacing_m: float,
                     inset_m: float = 0.0) -> NDArray[np.float64]:
    """Points (n, 2) over the frame's collision box in the robot frame, no further apart than
    `spacing_m`, corners included; `inset_m` shrinks the box on every side."""
    (cx, cy, _), (sx, sy, _) = params.frame_center_m, params.frame_size_m
    sx, sy = sx - 2 * inset_m, sy - 2 * inset_m
    fx = np.linspace(cx - sx / 2, cx + sx / 2, max(2, math.ceil(sx / spacing_m) + 1))
    fy = np.linspace(cy - sy / 2, cy + sy / 2, max(2, math.ceil(sy / spacing_m) + 1))
    px, py = np.meshgrid(fx, fy)
    return np.stack([px.ravel(), py.ravel()], axis=1)


def _in_map_frame(points: NDArray[np.float64], x: float, y: float,
                  yaw: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    c, s = math.cos(yaw), math.sin(yaw)
    return (x + c * points[:, 0] - s * points[:, 1], y + s * points[:, 0] + c * points[:, 1])


def check_start(scenario: Scenario, occ_map: OccupancyMap, params: RollatorParams) -> None:
    """Refuse a start whose footprint (the frame's collision box) leaves the map or overlaps an
    occupied cell: such a run would report a collision, or a success off the map, that says
    nothing about the controller.

    Raises:
        ScenarioError: naming the scenario, the start and the first offending point.
    """
    x, y, yaw = scenario.start
    mx, my = _in_map_frame(footprint_points(params, occ_map.resolution_m / 2), x, y, yaw)
    start = f"{scenario.name}: start [{x:g}, {y:g}, {yaw:g}]"
    rows, cols = occ_map.world_to_cell(mx, my)
    off = ~occ_map.in_bounds(rows, cols)
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise ScenarioError(f"{start} puts the rollator's footprint off the map at "
                            f"({mx[i]:.2f}, {my[i]:.2f}); the map covers "
                            f"{occ_map.describe_extent()}")
    hit = occ_map.occupied[rows, cols]
    if hit.any():
        i = int(np.flatnonzero(hit)[0])
        raise ScenarioError(f"{start} puts the rollator's footprint inside an obstacle at "
                            f"({mx[i]:.2f}, {my[i]:.2f}); move the start into free space")


class WallPassage:
    """Detects the robot inside or through a wall of the map, which contacts alone miss.

    A push far beyond anything human (SPEC 10 bounds) moves the body further in one physics
    step than a wall is thick, and the solver lets it pass: no contact is ever reported. The
    footprint shrunk by `INSET_M` (so touching a wall is not counted) must not overlap an
    occupied cell, and the frame centre's path since the last check must not cross one.
    """

    INSET_M = 0.05

    def __init__(self, occ_map: OccupancyMap, params: RollatorParams,
                 start: tuple[float, ...]) -> None:
        self._map = occ_map
        self._points = footprint_points(params, occ_map.resolution_m, self.INSET_M)
        self._centre = (params.frame_center_m[0], params.frame_center_m[1])
        self._last = self._centre_at(*start)
        # Every footprint point lies within this distance of the frame centre.
        self._reach = float(np.max(np.hypot(self._points[:, 0] - self._centre[0],
                                            self._points[:, 1] - self._centre[1])))

    def _centre_at(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        c, s = math.cos(yaw), math.sin(yaw)
        cx, cy = self._centre
        return x + c * cx - s * cy, y + s * cx + c * cy

    def check(self, x: float, y: float, yaw: float) -> bool:
        """True when the robot at this pose is in a wall or went through one since the last
        check."""
        occ = self._map
        (x0, y0), (x1, y1) = self._last, self._centre_at(x, y, yaw)
        self._last = (x1, y1)
        step = math.hypot(x1 - x0, y1 - y0)
        if not occ.any_occupied_near(x1, y1, self._reach + step):
            return False  # no wall near enough for the footprint or the path to reach
        n = max(2, math.ceil(step / (occ.resolution_m / 2)) + 1)
        path = occ.is_occupied_at(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
        return bool(path.any() or occ.is_occupied_at(*_in_map_frame(self._points, x, y,
                                                                      yaw)).any())


class SimEnv:
    """A scenario's world with the rollator and its user, stepped one physics step at a time.

    Args:
        scenario: map, start pose, floor, lidar faults and the user.
        rollator: the robot's physical parameters (the i-Walk-like defaults if None).
        engine: physics settings (240 Hz by default).
        user_clock_at_enable: start the user's clock when the drives are first enabled
            (`walker run` on the wall clock, whose tare takes as long as it takes) instead of at
            reset (scenarios, whose times are simulated times).
    """

    def __init__(self, scenario: Scenario, *, rollator: RollatorParams | None = None,
                 engine: EngineConfig | None = None,
                 user_clock_at_enable: bool = False) -> None:
        if scenario.user.grip_at_s < TARE_S and not user_clock_at_enable:
            raise ScenarioError(
                f"{scenario.name}: user.grip_at_s must be >= {TARE_S} s (the hands-off tare)"
            )
        self.scenario = scenario
        self.rollator_params = rollator
        self.engine_config = engine or EngineConfig()
        self.user_clock_at_enable = user_clock_at_enable
        self.occ_map: OccupancyMap = load_map(resolve_map(scenario.map))
        check_start(scenario, self.occ_map, rollator or RollatorParams())
        check_people(scenario, self.occ_map, rollator)
        self.clearance_search_m = clearance_search_m(scenario)
        self.engine: SimEngine | None = None
        self.robot: SimRollator | None = None
        self.people: SimPeople | None = None
        self.obstacles: AppearingObstacles | None = None

    # ---- lifecycle ---------------------------------------------------------------------------
    def reset(self, seed: int = 0) -> Observation:
        """Build the world afresh (a new physics client) and return the first observation."""
        self.close()
        sc = self.scenario
        root = np.random.default_rng(seed)
        sensor_rng, user_rng, self._offset_rng = root.spawn(3)
        engine = SimEngine(self.engine_config)
        try:
            world = SimWorld(
                engine, self.occ_map, floor_friction=sc.floor_friction,
                patches=[FrictionPatch(p.x_min, p.y_min, p.x_max, p.y_max, p.friction)
                         for p in sc.patches],
            )
            robot = SimRollator(engine, world, sc.start_pose, params=self.rollator_params,
                                rng=sensor_rng, motorised=False, lidar_faults=sc.lidar_faults)
        except BaseException:
            engine.close()
            raise
        self.engine, self.robot = engine, robot
        self.user = make_user(sc.user, robot.params.handle_offset_m, user_rng)
        self._user_t0: float | None = None if self.user_clock_at_enable else 0.0
        self._enabled_once = False
        self.hands = _NO_HANDS
        self._hands_on = False
        self._contact_timer = RateTimer(CONTACT_HZ, engine.time_s)
        self._walls = WallPassage(self.occ_map, robot.params, sc.start)
        self._observing = False  # clearance and tilt from the first drive command on
        self._clearance_timer = RateTimer(CLEARANCE_HZ, engine.time_s)
        self.collisions = 0
        self.collision_starts: list[tuple[float, float, float]] = []
        """(t, x, y) of the robot's true pose where each counted collision began, s and m."""
        self._in_contact = False
        self.clearance: dict[str, list[float]] = {k: [] for k in CLEARANCE_FIELDS}
        self.last_clearance = math.inf
        self.fault: str | None = None
        self.wrenches: tuple[Wrench, Wrench] | None = None
        self.odometry: Odometry | None = None
        self.scan: LaserScan | None = None
        self.truth = robot.ground_truth()
        # People and boxes that appear (SPEC 15): none, and no draw, without them.
        self.people = make_people(engine, world, robot.body_id, robot.params, sc, root,
                                  self._robot_motion)
        self.obstacles = make_obstacles(engine, world, robot, sc.obstacles, self.people)
        if self.people is not None:
            robot.lidar.add_people(self.people)
        return self._observe(robot.poll())

    def _robot_motion(self) -> tuple[Pose2D, float]:
        """The robot's true pose and forward speed, as people see it."""
        return self.truth.pose, self.truth.v_mps

    def close(self) -> None:
        if self.engine is not None:
            self.engine.close()
        self.engine = self.robot = None

    @property
    def time_s(self) -> float:
        return self._engine().time_s

    @property
    def dt(self) -> float:
        return self._engine().dt

    def _engine(self) -> SimEngine:
        if self.engine is None:
            raise ScenarioError(f"{self.scenario.name}: the environment is not reset")
        return self.engine

    # ---- drives ------------------------------------------------------------------------------
    def set_drives(self, enabled: bool) -> None:
        """Drives on (follow commands) or off (the rollator free-wheels, pushed by hand)."""
        robot = self._robot()
        robot.set_motorised(enabled)
        if not self._observing:
            self._observing = True
            self._clearance_timer.reset(self.time_s)
        if enabled and not self._enabled_once:
            self._enabled_once = True
            if self._user_t0 is None:
                self._user_t0 = self.time_s

    def command(self, command: Command) -> None:
        """Hold this base velocity command from the next physics step on."""
        self._robot().apply_command(command)

    def _robot(self) -> SimRollator:
        if self.robot is None:
            raise ScenarioError(f"{self.scenario.name}: the environment is not reset")
        return self.robot

    # ---- stepping ----------------------------------------------------------------------------
    def step(self, command: Command | None = None) -> Observation:
        """One physics step (after holding `command`, if given); returns what it delivered."""
        robot, engine = self._robot(), self._engine()
        if command is not None:
            robot.apply_command(command)
        t = engine.time_s
        if self._user_t0 is not None:
            truth = self.truth  # the state the previous step left, read once per step
            hands = self.user.forces(t - self._user_t0,
                                     (truth.pose.x_m, truth.pose.y_m, truth.pose.yaw_rad),
                                     truth.v_mps)
            if hands.hands_on != self._hands_on:
                self._grip_offsets(hands.hands_on)
                self._hands_on = hands.hands_on
            robot.apply_handle_forces(hands.left, hands.right)
            self.hands = hands
        engine.step(1)
        self.truth = robot.ground_truth()
        readings = robot.poll()
        t = engine.time_s
        if self._contact_timer.due(t):
            pose = self.truth.pose
            contact = (robot.in_collision()
                       or self._walls.check(pose.x_m, pose.y_m, pose.yaw_rad))
            if contact and not self._in_contact:
                self.collisions += 1
                self.collision_starts.append((t, pose.x_m, pose.y_m))
            self._in_contact = contact
            if self.people is not None:
                self.people.check_contacts()
        if self._observing and self._clearance_timer.due(t):
            self.last_clearance = robot.min_clearance(self.clearance_search_m)
            for k, v in zip(CLEARANCE_FIELDS, (t, self.last_clearance, self.truth.v_mps),
                            strict=True):
                self.clearance[k].append(v)
            if self.people is not None:
                self.people.sample_clearance(t, self.truth.pose, self.clearance_search_m)
            tilt = robot.tilt_rad()
            if tilt > TIP_OVER_RAD and self.fault is None:
                self.fault = (f"SimFault: the rollator tipped over at t={t:.2f} s (tilted "
                              f"{tilt:.2f} rad): the push at the handles lifted its rear wheels")
        return self._observe(readings)

    def _observe(self, readings: Any) -> Observation:
        if readings.wrenches is not None:
            self.wrenches = readings.wrenches
        if readings.odometry is not None:
            self.odometry = readings.odometry
        if readings.scan is not None:
            self.scan = readings.scan
        return Observation(self.time_s, readings.wrenches, readings.odometry, readings.scan,
                           self.truth, self.fault)

    def ground_truth(self) -> GroundTruth:
        """The true state now (evaluation and display only)."""
        self._robot()
        return self.truth

    def clearance_arrays(self) -> dict[str, NDArray[np.float64]]:
        """The clearance series as arrays named by CLEARANCE_FIELDS."""
        return {k: np.asarray(v, dtype=np.float64) for k, v in self.clearance.items()}

    def _grip_offsets(self, on: bool) -> None:
        """Each grip shifts each sensor's bias by a new amount (SPEC 2, thesis 5.1.2)."""
        s = self.scenario.user.grip_offset_n
        robot = self._robot()
        for side in ("left", "right"):
            if on and s > 0:
                off = self._offset_rng.normal(0.0, s, size=2)
                robot.set_sensor_offset(side, (0.0, float(off[0]), float(off[1])))
            else:
                robot.set_sensor_offset(side)


def occupied_points(occ_map: OccupancyMap) -> NDArray[np.float64]:
    """Map-frame centres (n, 2) of a map's occupied cells, for static-map fusion (SPEC 7)."""
    return occ_map.occupied_points()


