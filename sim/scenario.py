"""Scenarios: a map, a start pose, a user, a duration, goal regions and success criteria.

Scenario files are YAML in `worlds/scenarios/` (package data). A file holds one scenario or a
`scenarios:` list; a `family:` block expands a movement table over speeds (the thesis'
free-space movements: forward-slow ... s-curve-right-fast). Loading is strict: unknown keys get
a "did you mean", wrong types name the file and key (the configuration loader's rules).
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib.resources
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from walker.config import build_dataclass, read_yaml
from walker.errors import ConfigError, ScenarioError
from walker.messages import Pose2D

STATE_NAMES = ("normal", "observing", "assistive", "idle")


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
        no_fault: the run ended without a controller or simulation fault.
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
    no_fault: bool = True

    def __post_init__(self) -> None:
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

    def __post_init__(self) -> None:
        if len(self.start) != 3:
            raise ConfigError(f"start must be [x, y, yaw], got {list(self.start)!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigError(f"duration_s must be > 0, got {self.duration_s!r}")
        if self.success.exit is not None and self.success.exit not in self.goals:
            raise ConfigError(
                f"success.exit {self.success.exit!r} is not a goal "
                f"(goals: {', '.join(self.goals) or 'none'})"
            )

    @property
    def start_pose(self) -> Pose2D:
        return Pose2D(*self.start)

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
        )
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None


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


def load_scenario_file(path: Path | Any) -> list[Scenario]:
    """All scenarios of one YAML file (a single one, a `scenarios:` list or a `family:`)."""
    data = read_yaml(path, ScenarioError, "scenario file")
    where = str(getattr(path, "name", path))
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping at the top level")
    if "family" in data:
        entries = _expand_family(data["family"], where)
    elif "scenarios" in data:
        entries = data["scenarios"]
        if not isinstance(entries, list):
            raise ScenarioError(f"{where}: scenarios: expected a list")
    else:
        entries = [data]
    out = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or "name" not in entry:
            raise ScenarioError(f"{where}: scenario {i} needs a 'name'")
        out.append(_scenario_from_dict(entry, f"{where}: {entry['name']}"))
    return out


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
    """A shipped scenario by name or alias, or a scenario YAML file by path."""
    path = Path(name)
    if path.suffix in (".yaml", ".yml"):
        if not path.exists():
            raise ScenarioError(f"{path}: scenario file not found")
        scenarios = load_scenario_file(path)
        if len(scenarios) != 1:
            raise ScenarioError(f"{path}: holds {len(scenarios)} scenarios; name one of them")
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
