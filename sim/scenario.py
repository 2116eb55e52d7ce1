"""Scenarios: a map, a start pose, a user, a duration, goal regions and success criteria.

Scenario files are YAML in `worlds/scenarios/` (package data). A file holds one scenario or a
`scenarios:` list; a `family:` block expands a movement table over speeds (the thesis'
free-space movements: forward-slow ... s-curve-right-fast); a `grid:` block (at the top level
or as an item of a `scenarios:` list) expands one templated scenario over the product of named
axes (`expand_grid`: push-into-wall-10n-0deg ... push-into-wall-150n-75deg). Loading is strict:
unknown keys get a "did you mean", wrong types name the file and key (the configuration
loader's rules).

A scenario may inject lidar faults (`lidar_faults:`, `LidarFault`), which the simulated lidar
applies in its read path (`walker.sim.sensors.PlanarLidar`), so the controller sees them as it
would from a real driver.

A scenario may also hold people walking nearby (`people:`, `PersonSpec`; `crowd:`, `CrowdSpec`)
and boxes that appear at a time (`obstacles:`, `ObstacleSpec`), simulated by
`walker.sim.people` and `walker.sim.obstacles` (SPEC 15).
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import importlib.resources
import itertools
import math
import string
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from walker.core.config import build_dataclass, read_yaml
from walker.core.messages import Pose2D
from walker.errors import ConfigError, ScenarioError

STATE_NAMES = ("normal", "observing", "assistive", "idle")


# Physical bounds of a scenario (a judgement, documented in SPEC 10): what a person pushing a
# rollator and a floor can do, with room to spare. Beyond them a run says nothing about the
# controller; at 1e6 N the rigid-body solver even lets the robot pass through walls.
MAX_USER_FORCE_N = 300.0  # total push of both hands: a person leaning their weight in
MAX_USER_TORQUE_NM = 75.0  # (F_R - F_L) * d with that force on one handle, d = 0.243 m
MAX_GRIP_N = 200.0  # squeeze on one handle
MAX_USER_SPEED_MPS = 2.0  # a brisk walk; rollator users walk 0.3-1.3 m/s
MAX_FRICTION = 2.0  # rubber on a dry high-grip floor is about 1.0-1.2
MAX_DURATION_S = 3600.0
MAX_PERSON_SPEED_MPS = 2.5  # a brisk walk is about 1.8 m/s; beyond 2.5 a person runs
MAX_CROWD = 200  # people of one crowd: beyond it a hall is a crush, not a walk past a rollator
MAX_OBSTACLE_SIZE_M = 5.0  # side of an appearing box: a box, a trolley, a bench


def _check_bound(where: str, name: str, value: float, bound: float) -> None:
    if abs(value) > bound:
        raise ConfigError(f"{where}{name} = {value:g} is beyond the physical bound {bound:g} "
                          "(the physical bounds of SPEC 10)")


@dataclass(frozen=True)
class ForceSegment:
    """A constant total force and torque on [start_s, end_s] (s from the start of pushing)."""

    start_s: float
    end_s: float
    force_n: float = 0.0
    torque_nm: float = 0.0
    ramp_s: float = 0.3

    def __post_init__(self) -> None:
        if not self.end_s > self.start_s:
            raise ConfigError(
                f"segment end_s must be after start_s, got {self.start_s}..{self.end_s}")
        if self.ramp_s < 0 or 2 * self.ramp_s > self.end_s - self.start_s + 1e-9:
            raise ConfigError(
                f"segment ramp_s must be >= 0 and fit twice in the segment, got {self.ramp_s}"
            )
        _check_bound("segment ", "force_n", self.force_n, MAX_USER_FORCE_N)
        _check_bound("segment ", "torque_nm", self.torque_nm, MAX_USER_TORQUE_NM)


@dataclass(frozen=True)
class UserSpec:
    """The simulated user (see `walker.sim.user`). Forces N, torques N·m, times s.

    `script` applies to kind "script"; speed, waypoints and gains to kind "walker".
    `speed_hold_gain_ns_per_m` makes a scripted user also resist the rollator rolling away
    (a person turning in place holds it there): F += -gain * v.
    """

    kind: Literal["script", "walker"] = "walker"
    script: tuple[ForceSegment, ...] = ()
    speed_mps: float = 0.5
    waypoints: tuple[tuple[float, ...], ...] = ()
    waypoint_radius_m: float = 0.8
    feedforward_ns_per_m: float = 30.0
    speed_gain_ns_per_m: float = 40.0
    heading_gain_nm_per_rad: float = 12.0
    turn_after_s: float = 0.0
    ramp_s: float = 1.0
    max_force_n: float = 40.0
    max_torque_nm: float = 8.0
    grip_n: float = 8.0
    grip_at_s: float = 0.5
    hold_s: float = 0.5
    release_at_s: float | None = None
    tremor_n: float = 0.2
    tremor_hz: float = 5.0
    gait_ripple_n: float = 1.0
    gait_hz: float = 0.9
    grip_offset_n: float = 0.5
    speed_hold_gain_ns_per_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind == "script" and not self.script:
            raise ConfigError("user.kind 'script' needs a non-empty user.script")
        for wp in self.waypoints:
            if len(wp) != 2:
                raise ConfigError(f"user.waypoints entries must be [x, y], got {list(wp)!r}")
        for name in ("grip_n", "tremor_n", "gait_ripple_n", "grip_offset_n", "max_force_n",
                     "max_torque_nm", "waypoint_radius_m", "hold_s", "ramp_s"):
            if getattr(self, name) < 0:
                raise ConfigError(f"user.{name} must be >= 0, got {getattr(self, name)!r}")
        _check_bound("user.", "max_force_n", self.max_force_n, MAX_USER_FORCE_N)
        _check_bound("user.", "max_torque_nm", self.max_torque_nm, MAX_USER_TORQUE_NM)
        _check_bound("user.", "grip_n", self.grip_n, MAX_GRIP_N)
        _check_bound("user.", "speed_mps", self.speed_mps, MAX_USER_SPEED_MPS)


@dataclass(frozen=True)
class Region:
    """An axis-aligned goal region in the map frame, metres."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float

    def __post_init__(self) -> None:
        if not (self.x_max > self.x_min and self.y_max > self.y_min):
            raise ConfigError(f"region needs x_min < x_max and y_min < y_max, got {self}")

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


@dataclass(frozen=True)
class Patch:
    """A low-friction floor patch (wheel slip), map frame."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float
    friction: float = 0.05

    def __post_init__(self) -> None:
        if not (self.x_max > self.x_min and self.y_max > self.y_min):
            raise ConfigError(f"patch needs x_min < x_max and y_min < y_max, got {self}")
        if not 0.0 <= self.friction <= MAX_FRICTION:
            raise ConfigError(f"patch friction must be within 0..{MAX_FRICTION:g}, "
                              f"got {self.friction:g}")


def _point(where: str, value: tuple[float, ...]) -> None:
    if len(value) != 2:
        raise ConfigError(f"{where} must be [x, y] (m, map frame), got {list(value)!r}")


@dataclass(frozen=True)
class PersonSpec:
    """A person walking nearby (SPEC 15), map frame, metres and seconds of run time.

    Attributes:
        start: [x, y] where the person stands at the start of the run.
        goal: [x, y] where they walk to and stop; or give `route`.
        route: [[x, y], ...] waypoints walked in order (the last one is the goal).
        loop: walk the route again from its first waypoint after the last one.
        speed_mps: desired walking speed (Helbing & Molnar 1995: 1.34 m/s on average).
        start_at_s: the person stands still until this run time.
        start_when_robot_within_m: and, if set, until the robot's origin comes this close to
            the person's start (a person who waits for the rollator to come near, then walks).
        group: people with the same group name walk together (shared pace, cohesion).
    """

    start: tuple[float, ...]
    goal: tuple[float, ...] = ()
    route: tuple[tuple[float, ...], ...] = ()
    loop: bool = False
    speed_mps: float = 1.34
    start_at_s: float = 0.0
    start_when_robot_within_m: float | None = None
    group: str | None = None

    def __post_init__(self) -> None:
        _point("start", self.start)
        if bool(self.goal) == bool(self.route):
            raise ConfigError("a person needs either goal: [x, y] or route: [[x, y], ...]")
        if self.goal:
            _point("goal", self.goal)
        for i, wp in enumerate(self.route):
            _point(f"route[{i}]", wp)
        if self.loop and len(self.route) < 2:
            raise ConfigError("loop needs a route of at least two waypoints")
        if not 0.0 < self.speed_mps <= MAX_PERSON_SPEED_MPS:
            raise ConfigError(f"speed_mps must be within 0..{MAX_PERSON_SPEED_MPS:g} m/s "
                              f"(the physical bounds of SPEC 10), got {self.speed_mps:g}")
        if self.start_at_s < 0:
            raise ConfigError(f"start_at_s must be >= 0 s, got {self.start_at_s:g}")
        d = self.start_when_robot_within_m
        if d is not None and d <= 0:
            raise ConfigError(f"start_when_robot_within_m must be > 0 m, got {d:g}")

    @property
    def waypoints(self) -> tuple[tuple[float, float], ...]:
        """The points walked to, in order."""
        pts = self.route or (self.goal,)
        return tuple((float(p[0]), float(p[1])) for p in pts)


@dataclass(frozen=True)
class CrowdSpec:
    """N people placed at random in a region who wander in it: each walks to a random goal in
    the region, then to another (SPEC 15). Drawn from the run's seed.

    Attributes:
        n: number of people.
        region: where they start and where their goals are.
        speed_mps, speed_std_mps: desired speeds are normal with this mean and deviation
            (Helbing & Molnar 1995: 1.34 and 0.26 m/s), clipped to 0.5..2.0 m/s.
        start_at_s: they stand still until this run time.
        clear_of_robot_m: nobody starts closer than this to the rollator (and its user).
        seed_offset: another crowd for the same seed (the layout is drawn from the run's seed
            and this number).
    """

    n: int
    region: Region
    speed_mps: float = 1.34
    speed_std_mps: float = 0.26
    start_at_s: float = 0.0
    clear_of_robot_m: float = 2.0
    seed_offset: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.n <= MAX_CROWD:
            raise ConfigError(f"n must be within 1..{MAX_CROWD}, got {self.n}")
        if not 0.0 < self.speed_mps <= MAX_PERSON_SPEED_MPS:
            raise ConfigError(f"speed_mps must be within 0..{MAX_PERSON_SPEED_MPS:g} m/s, "
                              f"got {self.speed_mps:g}")
        for name in ("speed_std_mps", "start_at_s", "clear_of_robot_m"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name):g}")


@dataclass(frozen=True)
class ObstacleSpec:
    """A box that appears at a run time (someone puts it down), map frame (SPEC 15).

    Attributes:
        at_s: when it appears, s of run time.
        center: [x, y] of its centre, m.
        size: [x, y] or [x, y, z] side lengths, m (z, the height, 0.8 m if not given).
        yaw_rad: its heading.
    """

    at_s: float
    center: tuple[float, ...]
    size: tuple[float, ...]
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.at_s < 0:
            raise ConfigError(f"at_s must be >= 0 s, got {self.at_s:g}")
        _point("center", self.center)
        if len(self.size) not in (2, 3) or not all(
                0.0 < v <= MAX_OBSTACLE_SIZE_M for v in self.size):
            raise ConfigError(f"size must be [x, y] or [x, y, z], each within "
                              f"0..{MAX_OBSTACLE_SIZE_M:g} m, got {list(self.size)!r}")

    @property
    def extent_m(self) -> tuple[float, float, float]:
        """(x, y, z) side lengths, m."""
        z = self.size[2] if len(self.size) == 3 else 0.8
        return float(self.size[0]), float(self.size[1]), float(z)


LIDAR_FAULT_KINDS = ("nan", "blocked", "dropout")
GATE_NAMES = ("ft_stale", "lidar_stale", "hands_off")
"""The control loop's gates (`walker.runtime.loop`), for `success.gates_fired`."""


@dataclass(frozen=True)
class LidarFault:
    """A lidar fault during [start_s, end_s) of simulated time (s since the run began).

    The times are those of the scan stamps, so a fault is placed on the same clock as the
    scenario's duration (the user's script counts from the start of pushing instead).

    Attributes:
        kind: "nan": every beam reads NaN (a lidar returning only invalid readings);
            "blocked": every beam within `sector_rad` reads too close, -inf after REP 117
            (something against the window); "dropout": no scan is delivered at all.
        start_s, end_s: the window, s; end_s > start_s >= 0.
        sector_rad: [a_min, a_max] beam angles in the lidar frame (rad, counter-clockwise,
            0 = straight ahead) that a "blocked" fault covers; empty: every beam.
    """

    kind: Literal["nan", "blocked", "dropout"]
    start_s: float
    end_s: float
    sector_rad: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise ConfigError(f"start_s must be a finite time >= 0 s, got {self.start_s!r}")
        if not (math.isfinite(self.end_s) and self.end_s > self.start_s):
            raise ConfigError(
                f"end_s must be after start_s, got start_s {self.start_s!r}, end_s {self.end_s!r}"
            )
        if self.sector_rad and self.kind != "blocked":
            raise ConfigError(f"sector_rad applies to kind 'blocked' only, not {self.kind!r}")
        if self.sector_rad and not (len(self.sector_rad) == 2
                                    and all(math.isfinite(a) for a in self.sector_rad)
                                    and self.sector_rad[0] < self.sector_rad[1]):
            raise ConfigError(
                f"sector_rad must be [a_min, a_max] with a_min < a_max (rad), "
                f"got {list(self.sector_rad)!r}"
            )

    def active(self, t_s: float) -> bool:
        """Whether the fault holds at simulated time t_s (the window is half open)."""
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True)
class Success:
    """Success criteria; each one that is set must hold.

    Attributes:
        no_collision: no contact between the robot and a wall.
        exit: name of the goal region the robot must reach.
        states_include: states that must be visited.
        states_exclude: states that must not be visited.
        decision: the branch ('left', 'right', 'straight') the voting must decide.
        min_distance_m: ground-truth path length at least this.
        min_yaw_change_rad: signed net heading change at least this (negative: at most).
        max_abs_net_yaw_rad: |net heading change| at most this (straight motions).
        min_yaw_span_rad: max minus min heading over the run at least this (left-right turns).
        max_speed_in_idle_mps: |true speed| while in idle at most this.
        min_turn_in_idle_rad: |heading change| accumulated while idle at least this.
        min_clearance_m: the smallest body-to-wall distance over the run at least this.
        max_distance_during_faults_m: for every lidar fault window [start_s, end_s), the
            ground-truth path length of the robot-frame origin over the trace samples with
            start_s <= t < end_s at most this (the braking distance of a robot that must not
            advance on a faulty lidar); needs `lidar_faults`.
        no_fault: the run ended without a controller or simulation fault.
        gates_fired: loop gates (`ft_stale`, `lidar_stale`, `hands_off`) that must have fired
            at least once (a stale lidar must stop forward motion).
        no_person_collision: no contact between the robot and a person (SPEC 15).
        min_person_clearance_m: the smallest body-to-person distance over the run at least
            this; needs people.
        max_stuck_s: the user never pushes for longer than this while the rollator stands
            (`walker.sim.metrics.stuck_episodes`): no deadlock.
    """

    no_collision: bool = True
    exit: str | None = None
    states_include: tuple[str, ...] = ()
    states_exclude: tuple[str, ...] = ()
    decision: str | None = None
    min_distance_m: float | None = None
    min_yaw_change_rad: float | None = None
    max_abs_net_yaw_rad: float | None = None
    min_yaw_span_rad: float | None = None
    max_speed_in_idle_mps: float | None = None
    min_turn_in_idle_rad: float | None = None
    min_clearance_m: float | None = None
    max_distance_during_faults_m: float | None = None
    no_fault: bool = True
    gates_fired: tuple[str, ...] = ()
    no_person_collision: bool = True
    min_person_clearance_m: float | None = None
    max_stuck_s: float | None = None

    def __post_init__(self) -> None:
        for g in self.gates_fired:
            if g not in GATE_NAMES:
                raise ConfigError(f"success.gates_fired must be among {GATE_NAMES}, got {g!r}")
        for s in (*self.states_include, *self.states_exclude):
            if s not in STATE_NAMES:
                raise ConfigError(f"success states must be among {STATE_NAMES}, got {s!r}")
        if self.decision not in (None, "left", "right", "straight"):
            raise ConfigError(
                f"success.decision must be left, right or straight, got {self.decision!r}"
            )


@dataclass(frozen=True)
class Scenario:
    """One runnable scenario."""

    name: str
    map: str
    description: str = ""
    start: tuple[float, ...] = (0.0, 0.0, 0.0)
    duration_s: float = 20.0
    motorised: bool = True
    floor_friction: float = 0.9
    patches: tuple[Patch, ...] = ()
    user: UserSpec = field(default_factory=UserSpec)
    goals: dict[str, Region] = field(default_factory=dict)
    success: Success = field(default_factory=Success)
    aliases: tuple[str, ...] = ()
    thesis: bool = False
    fuse_map: bool = False
    lidar_faults: tuple[LidarFault, ...] = ()
    people: tuple[PersonSpec, ...] = ()
    crowd: tuple[CrowdSpec, ...] = ()
    obstacles: tuple[ObstacleSpec, ...] = ()

    def __post_init__(self) -> None:
        if len(self.start) != 3:
            raise ConfigError(f"start must be [x, y, yaw], got {list(self.start)!r}")
        if self.success.min_person_clearance_m is not None and not self.has_people:
            raise ConfigError("success.min_person_clearance_m needs people or a crowd")
        if self.success.max_distance_during_faults_m is not None and not self.lidar_faults:
            raise ConfigError("success.max_distance_during_faults_m needs lidar_faults")
        if not (math.isfinite(self.duration_s) and 0 < self.duration_s <= MAX_DURATION_S):
            raise ConfigError(f"duration_s must be within 0..{MAX_DURATION_S:g} s, "
                              f"got {self.duration_s!r}")
        if not 0.0 < self.floor_friction <= MAX_FRICTION:
            raise ConfigError(f"floor_friction must be within 0..{MAX_FRICTION:g}, "
                              f"got {self.floor_friction!r}")
        if self.success.exit is not None and self.success.exit not in self.goals:
            raise ConfigError(
                f"success.exit {self.success.exit!r} is not a goal "
                f"(goals: {', '.join(self.goals) or 'none'})"
            )

    @property
    def start_pose(self) -> Pose2D:
        return Pose2D(*self.start)

    @property
    def has_people(self) -> bool:
        """Whether anyone but the user is in the scene (`people:` or `crowd:`)."""
        return bool(self.people or self.crowd)

    def with_duration(self, duration_s: float) -> Scenario:
        return dataclasses.replace(self, duration_s=duration_s)


def _scenario_from_dict(data: dict[str, Any], where: str) -> Scenario:
    data = dict(data)
    goals = data.pop("goals", None) or {}
    if not isinstance(goals, dict):
        raise ScenarioError(f"{where}: goals: expected a mapping of name -> region")
    user = data.pop("user", None)
    patches = data.pop("patches", None) or []
    success = data.pop("success", None)
    faults = data.pop("lidar_faults", None)
    people = data.pop("people", None)
    crowd = data.pop("crowd", None)
    obstacles = data.pop("obstacles", None)
    try:
        scenario = build_dataclass(Scenario, data, where)
        return dataclasses.replace(
            scenario,
            user=build_user(user, f"{where}.user"),
            goals={str(k): build_dataclass(Region, v, f"{where}.goals.{k}")
                   for k, v in goals.items()},
            patches=tuple(build_dataclass(Patch, p, f"{where}.patches[{i}]")
                          for i, p in enumerate(patches)),
            success=build_dataclass(Success, success, f"{where}.success"),
            lidar_faults=build_lidar_faults(faults, f"{where}.lidar_faults"),
            people=build_list(PersonSpec, people, f"{where}.people"),
            crowd=build_list(CrowdSpec, [crowd] if isinstance(crowd, dict) else crowd,
                             f"{where}.crowd"),
            obstacles=build_list(ObstacleSpec, obstacles, f"{where}.obstacles"),
        )
    except ConfigError as exc:
        # Checks across sections (Scenario.__post_init__) do not know the file and name.
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith(where) else f"{where}: {msg}") from None


def build_list(cls: type, data: Any, where: str) -> tuple[Any, ...]:
    """Dataclasses from a YAML list of mappings (None: none), each named `where[i]` in errors."""
    if data is None:
        return ()
    if not isinstance(data, list):
        raise ConfigError(f"{where}: expected a list, got {type(data).__name__}")
    return tuple(build_dataclass(cls, entry, f"{where}[{i}]") for i, entry in enumerate(data))


def build_lidar_faults(data: Any, where: str) -> tuple[LidarFault, ...]:
    """LidarFaults from YAML: a list of {kind, start_s, end_s[, sector_rad]} mappings.

    The required keys are checked here so that a missing one is named (the dataclass builder
    would only see a missing constructor argument).
    """
    if data is None:
        return ()
    if not isinstance(data, list):
        raise ConfigError(f"{where}: expected a list of faults, got {type(data).__name__}")
    out = []
    for i, entry in enumerate(data):
        at = f"{where}[{i}]"
        if isinstance(entry, dict):
            missing = [k for k in ("kind", "start_s", "end_s") if k not in entry]
            if missing:
                raise ConfigError(f"{at}: missing key {missing[0]!r} (kinds: "
                                  f"{', '.join(LIDAR_FAULT_KINDS)})")
        out.append(build_dataclass(LidarFault, entry, at))
    return tuple(out)


def build_user(data: Any, where: str) -> UserSpec:
    """UserSpec from YAML: `script` entries become ForceSegments (kind defaults to script)."""
    if data is not None and not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    data = dict(data or {})
    script = data.pop("script", None) or []
    if not isinstance(script, list):
        raise ConfigError(f"{where}.script: expected a list of segments")
    kind = data.pop("kind", "script" if script else "walker")
    if kind not in ("script", "walker"):
        raise ConfigError(f"{where}.kind: expected 'script' or 'walker', got {kind!r}")
    segments = tuple(build_dataclass(ForceSegment, seg, f"{where}.script[{i}]")
                     for i, seg in enumerate(script))
    base = build_dataclass(UserSpec, data, where)
    try:
        return dataclasses.replace(base, kind=kind, script=segments)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _expand_family(family: dict[str, Any], where: str) -> list[dict[str, Any]]:
    """Movements x speeds: each movement's script is scaled by the speed's force gain.

    `family: {name_format, base: {...scenario keys...}, speeds: {slow: gain, ...},
    movements: {forward: {script: [...], success: {...}}, ...}}`.
    """
    for key in ("base", "speeds", "movements"):
        if key not in family:
            raise ScenarioError(f"{where}: family needs a {key!r} mapping")
    unknown = set(family) - {"base", "speeds", "movements", "name_format"}
    if unknown:
        raise ScenarioError(f"{where}: family has unknown key {sorted(unknown)[0]!r}")
    fmt = family.get("name_format", "{movement}-{speed}")
    out = []
    for movement, mdef in family["movements"].items():
        for speed, gain in family["speeds"].items():
            entry = {**family["base"], **{k: v for k, v in mdef.items()
                                          if k not in ("script", "user")}}
            user = {**family["base"].get("user", {}), **mdef.get("user", {})}
            user["script"] = [
                {**seg, "force_n": gain * seg.get("force_n", 0.0),
                 "torque_nm": gain * seg.get("torque_nm", 0.0)}
                for seg in mdef.get("script", [])
            ]
            entry["user"] = user
            entry["name"] = fmt.format(movement=movement.replace("_", "-"), speed=speed)
            entry.setdefault("description", f"{movement.replace('_', ' ')}, {speed}")
            out.append(entry)
    return out


GRID_FUNCTIONS: dict[str, Any] = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "sqrt": math.sqrt,
    "radians": math.radians, "degrees": math.degrees, "abs": abs, "min": min, "max": max,
}
"""Functions a `grid:` expression may call."""
GRID_CONSTANTS = {"pi": math.pi}
_GRID_OPERATORS: dict[type, Any] = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b,
    ast.USub: lambda a: -a, ast.UAdd: lambda a: +a,
}


def expand_grid(grid: Any, where: str) -> list[dict[str, Any]]:
    """One templated scenario over the product of named axes.

    `grid: {name_format: "push-into-wall-{force}n-{angle}deg", axes: {force: [10, 25, ...],
    angle: [0, 30, ...]}, base: {...scenario keys...}}` gives one scenario per combination,
    the first axis outermost; `name_format` must use every axis, so names are distinct.

    Templating is applied to every string value inside `base` (keys are never templated),
    with the combination's axis values:

    - a string that is exactly one placeholder, `"{force}"`, becomes the axis value itself
      (a number stays a number);
    - a string that starts with `=` is an arithmetic expression, evaluated after the
      placeholders are replaced: numbers, `+ - * / **`, parentheses, `pi` and the functions
      of `GRID_FUNCTIONS` (`"=2.0 - 3.22 * cos(radians({angle}))"`);
    - any other string gets every `{axis}` replaced by the value's text (str.format rules:
      `{{` and `}}` are literal braces).
    """
    if not isinstance(grid, dict):
        raise ScenarioError(f"{where}: grid: expected a mapping with base, axes, name_format")
    for key in ("base", "axes", "name_format"):
        if key not in grid:
            raise ScenarioError(f"{where}: grid needs a {key!r} key")
    unknown = set(grid) - {"base", "axes", "name_format"}
    if unknown:
        raise ScenarioError(f"{where}: grid has unknown key {sorted(unknown)[0]!r} "
                            "(known: base, axes, name_format)")
    axes = _grid_axes(grid["axes"], where)
    fmt, base = grid["name_format"], grid["base"]
    if not isinstance(fmt, str):
        raise ScenarioError(f"{where}: grid.name_format: expected a string, got {fmt!r}")
    used = _placeholders(fmt, axes, f"{where}: grid.name_format")
    if set(axes) - used:
        raise ScenarioError(f"{where}: grid.name_format must use every axis, "
                            f"{sorted(set(axes) - used)[0]!r} is missing")
    if not isinstance(base, dict):
        raise ScenarioError(f"{where}: grid.base: expected a mapping of scenario keys")
    if "name" in base:
        raise ScenarioError(f"{where}: grid.base must not set 'name' (name_format does)")
    out = []
    for combo in itertools.product(*axes.values()):
        values = dict(zip(axes, combo, strict=True))
        entry = _fill_template(base, values, f"{where}: grid.base")
        entry["name"] = fmt.format_map(values)
        out.append(entry)
    return out


def _grid_axes(axes: Any, where: str) -> dict[str, list[Any]]:
    """Validated axes: identifier names, each a non-empty list of numbers or strings."""
    if not isinstance(axes, dict) or not axes:
        raise ScenarioError(f"{where}: grid.axes: expected a mapping of axis -> list of values")
    for name, values in axes.items():
        if not (isinstance(name, str) and name.isidentifier()):
            raise ScenarioError(f"{where}: grid.axes: axis name {name!r} is not an identifier")
        if not (isinstance(values, list) and values and all(
                isinstance(v, (int, float, str)) and not isinstance(v, bool) for v in values)):
            raise ScenarioError(
                f"{where}: grid.axes.{name}: expected a non-empty list of numbers or strings")
    return axes


def _placeholders(text: str, axes: dict[str, Any], where: str) -> set[str]:
    """Axis names a template string refers to; an unknown name or a bad brace is an error."""
    try:
        fields = {f for _, f, _, _ in string.Formatter().parse(text) if f is not None}
    except ValueError as exc:
        raise ScenarioError(f"{where}: {exc} in {text!r} (write {{{{ for a brace)") from None
    for f in fields:
        if f not in axes:
            raise ScenarioError(f"{where}: {{{f}}} is not a grid axis "
                                f"(axes: {', '.join(axes)})")
    return fields


def _fill_template(value: Any, values: dict[str, Any], where: str) -> Any:
    """A copy of a YAML value with every string templated (`expand_grid` rules)."""
    if isinstance(value, dict):
        return {k: _fill_template(v, values, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list):
        return [_fill_template(v, values, f"{where}[{i}]") for i, v in enumerate(value)]
    if not isinstance(value, str):
        return value
    _placeholders(value, values, where)
    name = value[1:-1]
    if value == f"{{{name}}}" and name in values:
        return values[name]
    text = value.format_map(values)
    if text.startswith("="):
        return _evaluate(text[1:], f"{where} ({text!r})")
    return text


def _evaluate(expression: str, where: str) -> float:
    """The value of a `grid:` arithmetic expression (no names but pi and GRID_FUNCTIONS)."""
    try:
        tree = ast.parse(expression.strip(), mode="eval")
        value = _evaluate_node(tree.body)
    except (SyntaxError, ValueError, TypeError, ZeroDivisionError, OverflowError) as exc:
        raise ScenarioError(f"{where}: cannot evaluate: {exc}") from None
    return float(value) + 0.0  # + 0.0 turns -0.0 into 0.0


def _evaluate_node(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        return float(node.value)  # float powers overflow at once; int powers could run on
    if isinstance(node, ast.Name) and node.id in GRID_CONSTANTS:
        return GRID_CONSTANTS[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _GRID_OPERATORS:
        return _GRID_OPERATORS[type(node.op)](_evaluate_node(node.left),
                                              _evaluate_node(node.right))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _GRID_OPERATORS:
        return _GRID_OPERATORS[type(node.op)](_evaluate_node(node.operand))
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in GRID_FUNCTIONS and not node.keywords):
        return GRID_FUNCTIONS[node.func.id](*(_evaluate_node(a) for a in node.args))
    raise ValueError(f"{ast.unparse(node)!r} is not allowed (numbers, + - * / **, pi, "
                     f"{', '.join(GRID_FUNCTIONS)})")


def _expand_items(items: list[Any], where: str) -> list[Any]:
    """A `scenarios:` list with every `{grid: ...}` item replaced by its scenarios."""
    out: list[Any] = []
    for item in items:
        if isinstance(item, dict) and "grid" in item:
            out.extend(_grid_only(item, where))
        else:
            out.append(item)
    return out


def _grid_only(data: dict[str, Any], where: str) -> list[dict[str, Any]]:
    """Expand a mapping that holds a `grid:` and nothing else (other keys would be lost)."""
    extra = set(data) - {"grid"}
    if extra:
        raise ScenarioError(f"{where}: a grid entry holds only 'grid', "
                            f"found {sorted(extra)[0]!r} beside it (put it in grid.base)")
    return expand_grid(data["grid"], where)


def load_scenario_file(path: Path | Any) -> list[Scenario]:
    """All scenarios of one YAML file: a single one, a `scenarios:` list (whose items may be
    `grid:` entries), a `family:` or a `grid:`."""
    data = read_yaml(path, ScenarioError, "scenario file")
    where = str(getattr(path, "name", path))
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping at the top level")
    if "family" in data:
        entries = _expand_family(data["family"], where)
    elif "grid" in data:
        entries = _grid_only(data, where)
    elif "scenarios" in data:
        entries = data["scenarios"]
        if not isinstance(entries, list):
            raise ScenarioError(f"{where}: scenarios: expected a list")
        entries = _expand_items(entries, where)
    else:
        entries = [data]
    out = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or "name" not in entry:
            raise ScenarioError(f"{where}: scenario {i} needs a 'name'")
        sc = _scenario_from_dict(entry, f"{where}: {entry['name']}")
        if isinstance(path, (str, Path)):
            sc = dataclasses.replace(sc, map=_map_beside(sc.map, Path(path), f"{where}: {sc.name}"))
        out.append(sc)
    return out


def _map_beside(map_ref: str, scenario_file: Path, where: str) -> str:
    """A `map:` that is a path (it ends in .yaml or names a folder) is relative to the scenario
    file that names it, not to the working directory; a bare name is a shipped map."""
    ref = Path(map_ref)
    if ref.suffix not in (".yaml", ".yml") and len(ref.parts) == 1:
        return map_ref
    target = ref if ref.is_absolute() else scenario_file.parent / ref
    if not target.is_file():
        raise ScenarioError(f"{where}: map {map_ref!r} not found (looked for {target}, "
                            "relative to the scenario file)")
    return str(target)


def _names_in_file(name: str) -> bool:
    """`FILE.yaml:NAME` (and not a Windows drive letter or a plain name)."""
    head, sep, tail = name.rpartition(":")
    return bool(sep and tail and Path(head).suffix in (".yaml", ".yml"))


def builtin_scenarios() -> dict[str, Scenario]:
    """Every scenario shipped in `worlds/scenarios/`, by name (aliases not included)."""
    folder = importlib.resources.files("walker.worlds").joinpath("scenarios")
    out: dict[str, Scenario] = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith((".yaml", ".yml")):
            for sc in load_scenario_file(entry):
                if sc.name in out:
                    raise ScenarioError(f"{entry.name}: scenario {sc.name!r} defined twice")
                out[sc.name] = sc
    return out


def find_scenario(name: str) -> Scenario:
    """A shipped scenario by name or alias, a scenario YAML file by path, or one scenario of a
    file that holds several, as `FILE.yaml:NAME`."""
    file_part, _, wanted = name.rpartition(":") if _names_in_file(name) else (name, "", "")
    path = Path(file_part)
    if path.suffix in (".yaml", ".yml"):
        if not path.exists():
            raise ScenarioError(f"{path}: scenario file not found")
        scenarios = load_scenario_file(path)
        if wanted:
            for sc in scenarios:
                if wanted == sc.name or wanted in sc.aliases:
                    return sc
            names = [sc.name for sc in scenarios]
            close = difflib.get_close_matches(wanted, names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(f"{path}: no scenario {wanted!r}{hint} "
                                f"(it holds {', '.join(names)})")
        if len(scenarios) != 1:
            shown = ", ".join(sc.name for sc in scenarios[:6])
            more = ", ..." if len(scenarios) > 6 else ""
            raise ScenarioError(f"{path}: holds {len(scenarios)} scenarios ({shown}{more}); "
                                f"run one as {path}:NAME")
        return scenarios[0]
    registry = builtin_scenarios()
    if name in registry:
        return registry[name]
    for sc in registry.values():
        if name in sc.aliases:
            return sc
    names = sorted(registry) + sorted(a for sc in registry.values() for a in sc.aliases)
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ScenarioError(f"unknown scenario {name!r}{hint} (walker sim --list shows them)")
