"""Robot profiles: which devices a rollator has and how they are mounted (SPEC 2, 9, 11).

A profile is a YAML file (the shipped ones are `worlds/robots/*.yaml`, documented in
`worlds/robots/README.md`) with the sections of `RobotProfile`:

- `ft`: the handle F/T sensors: backend (`sensone` serial gen0 reader, `bota` vendor driver
  with a JSON configuration, `ros` WrenchStamped topics), connection of each handle, the axis
  mapping of each handle (which sensor axis is the push and which the grip, and their signs:
  SPEC 2 "axis mapping is configuration").
- `lidar`: the Hokuyo's address and its mounting in the robot frame (feeds the local grid).
- `drive`: `cia402` (CAN interface, channel, node ids) or `roboclaw` (port, address), encoder
  resolution and wheel directions.
- `geometry`: wheel radius, track (odometry and wheel commands) and handle offset d (T-6).
- `limits`: base speed and acceleration limits (SPEC 9 "limits apply last") and the wheel
  speed limit of the drives.
- `safety`: the loop's thresholds (`walker.runtime.loop.SafetyConfig`: F/T 30 ms, lidar
  150 ms, device watchdog, sensor range beyond which an F/T frame is dropped, tare window).

Loading is strict, as for the controller configuration (`walker.core.config.build_dataclass`):
an unknown key is an error with a "did you mean ...?", a wrong type names the key path.

Environment variables: in any string value, `${NAME}` is replaced by the variable's value and
`${NAME:-fallback}` by the fallback when it is unset; an unset variable without fallback is an
error naming the key. A value that is exactly one `${...}` takes the type YAML gives the
variable's text, so `port: ${WALKER_LIDAR_PORT}` becomes an integer. This is how
`emulated.yaml` reaches emulators whose pty paths and TCP port are chosen at run time.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from walker.core.config import LimitsConfig, WalkerConfig, build_dataclass, read_yaml
from walker.core.messages import WRENCH_AXES
from walker.errors import ConfigError
from walker.runtime.loop_config import SafetyConfig

_VAR = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?::-([^}]*))?\}")


@dataclass(frozen=True)
class HandleSensor:
    """One handle's F/T sensor: its connection and its axis mapping.

    Attributes:
        port: serial device or pyserial URL (`sensone`).
        bota_config: vendor JSON configuration file (`bota`).
        topic: `geometry_msgs/WrenchStamped` topic (`ros`).
        push_axis, push_sign: the sensor axis that reads the push, and +1/-1 so that a forward
            push is positive.
        grip_axis, grip_sign: the sensor axis that reads the grip (hand resting on the
            handle), and +1/-1 so that holding is positive.
    """

    port: str = ""
    bota_config: str = ""
    topic: str = ""
    push_axis: str = "fz"
    push_sign: float = 1.0
    grip_axis: str = "fy"
    grip_sign: float = 1.0

    def __post_init__(self) -> None:
        for name in ("push_axis", "grip_axis"):
            if getattr(self, name) not in WRENCH_AXES:
                raise ConfigError(f"{name} must be one of {', '.join(WRENCH_AXES)}, got "
                                  f"{getattr(self, name)!r}")
        if self.push_axis == self.grip_axis:
            raise ConfigError(f"push_axis and grip_axis must differ, both are {self.push_axis!r}")
        for name in ("push_sign", "grip_sign"):
            if getattr(self, name) not in (1.0, -1.0):
                raise ConfigError(f"{name} must be 1 or -1, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class FtProfile:
    """The two handle sensors (SPEC 2, 11).

    Attributes:
        backend: `sensone` (gen0 serial, `walker.hardware.sensone`), `bota` (vendor
            `bota-driver`, `walker.hardware.bota`) or `ros` (WrenchStamped topics via rclpy).
        left, right: each handle's connection and axis mapping.
        baudrate, configure, sinc_length: `sensone` serial and filter settings.
    """

    backend: Literal["sensone", "bota", "ros"] = "sensone"
    left: HandleSensor = field(default_factory=lambda: HandleSensor(port="/dev/ttyUSB0"))
    right: HandleSensor = field(default_factory=lambda: HandleSensor(port="/dev/ttyUSB1"))
    baudrate: int = 460800
    configure: bool = True
    sinc_length: int = 512

    def __post_init__(self) -> None:
        need = {"sensone": "port", "bota": "bota_config", "ros": "topic"}[self.backend]
        for side in ("left", "right"):
            if not getattr(getattr(self, side), need):
                raise ConfigError(f"{side}.{need} is required with backend {self.backend!r}")


@dataclass(frozen=True)
class LidarProfile:
    """The lidar (Hokuyo UST-20LX over SCIP 2.0) and its mounting in the robot frame.

    Attributes:
        backend: `hokuyo` (`walker.hardware.hokuyo`).
        host, port: the sensor's address.
        x_m, y_m, yaw_rad: scan origin and heading in the robot frame (feeds the local grid).
        open_timeout_s: wait for the first scan at start-up, s.
    """

    backend: Literal["hokuyo"] = "hokuyo"
    host: str = "192.168.0.10"
    port: int = 10940
    x_m: float = 0.40
    y_m: float = 0.0
    yaw_rad: float = 0.0
    open_timeout_s: float = 5.0


@dataclass(frozen=True)
class RoboClawProfile:
    """A RoboClaw driving both wheels (`walker.hardware.roboclaw`).

    Attributes:
        port: serial device or pyserial URL.
        address: packet serial address, 0x80..0x87 (128..135).
        baudrate: serial rate, baud.
        counts_per_rev: encoder counts per wheel revolution, gearing included.
        left_channel: motor channel of the left wheel ("M1" or "M2").
        left_direction, right_direction: +1 or -1 so that positive rolls forward.
    """

    port: str = "/dev/ttyACM0"
    address: int = 0x80
    baudrate: int = 38400
    counts_per_rev: float = 4096.0
    left_channel: Literal["M1", "M2"] = "M1"
    left_direction: int = 1
    right_direction: int = 1


@dataclass(frozen=True)
class CiA402Profile:
    """Two CANopen CiA 402 drives (`walker.hardware.cia402`).

    Attributes:
        interface, channel, bitrate: python-can bus (bitrate None leaves it to the interface).
        left_node_id, right_node_id: CANopen node ids.
        counts_per_rev: position counts per wheel revolution, gearing included.
        velocity_units_per_rev_s: velocity units for one revolution per second (None: counts/s).
        left_direction, right_direction: +1 or -1 so that positive rolls forward.
        host_node_id: node id of this computer's heartbeat (the drives' watchdog).
        sync_period_s, heartbeat_period_s, heartbeat_timeout_s: bus timing, s.
        quick_stop_option_code: 0x605A written to each drive, 1..8 (SPEC 11.1: 2 = quick-stop
            ramp, then power off; 5..8 hold zero speed instead), or null to keep the drive's.
        shutdown_option_code: 0x605B, 0 (power off at once) or 1 (ramp first), or null.
    """

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int | None = 1_000_000
    left_node_id: int = 1
    right_node_id: int = 2
    counts_per_rev: float = 4096.0
    velocity_units_per_rev_s: float | None = None
    left_direction: int = 1
    right_direction: int = -1
    host_node_id: int = 127
    sync_period_s: float = 0.01
    heartbeat_period_s: float = 0.1
    heartbeat_timeout_s: float = 0.35
    quick_stop_option_code: int | None = 2
    shutdown_option_code: int | None = 1

    def __post_init__(self) -> None:
        if self.quick_stop_option_code not in (None, *range(1, 9)):
            raise ConfigError(f"quick_stop_option_code must be 1..8 or null (0 lets the wheels "
                              f"coast), got {self.quick_stop_option_code!r}")
        if self.shutdown_option_code not in (None, 0, 1):
            raise ConfigError(f"shutdown_option_code must be 0, 1 or null, got "
                              f"{self.shutdown_option_code!r}")


@dataclass(frozen=True)
class DriveProfile:
    """The rear-wheel drives: `backend` picks the section that applies."""

    backend: Literal["cia402", "roboclaw"] = "cia402"
    cia402: CiA402Profile = field(default_factory=CiA402Profile)
    roboclaw: RoboClawProfile = field(default_factory=RoboClawProfile)


@dataclass(frozen=True)
class GeometryProfile:
    """Geometry of the rollator, m.

    Attributes:
        wheel_radius_m: rear (driven) wheel radius.
        track_m: distance between the rear wheels' contact points.
        handle_offset_m: distance d of each handle from the rotation axis (T-6).
    """

    wheel_radius_m: float = 0.10
    track_m: float = 0.50
    handle_offset_m: float = 0.243

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "track_m", "handle_offset_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class LimitsProfile:
    """Base limits, applied last (SPEC 9), and the drives' wheel speed limit.

    Attributes:
        u_max_mps, omega_max_radps: speed limits, m/s and rad/s.
        accel_max_mps2, alpha_max_radps2: acceleration limits, m/s² and rad/s².
        max_wheel_speed_radps: wheel speed limit; a faster command is scaled down keeping its
            curvature, rad/s.
    """

    u_max_mps: float = 1.0
    omega_max_radps: float = 1.0
    accel_max_mps2: float = 1.5
    alpha_max_radps2: float = 3.0
    max_wheel_speed_radps: float = 12.0

    def __post_init__(self) -> None:
        if not self.max_wheel_speed_radps > 0:
            raise ConfigError(f"max_wheel_speed_radps must be > 0, got "
                              f"{self.max_wheel_speed_radps!r}")
        self.base()  # validates the rest

    def base(self) -> LimitsConfig:
        """The controller's `LimitsConfig` with these values."""
        return LimitsConfig(self.u_max_mps, self.omega_max_radps, self.accel_max_mps2,
                            self.alpha_max_radps2)


@dataclass(frozen=True)
class BrakingProfile:
    """How this base stops: the motion shield's braking model (SPEC 12.1).

    Attributes:
        latency_s: sensing to command at the drives, s.
        drive_lag_s: the drives' velocity loop, s.
        decel_mps2, alpha_radps2: the deceleration the base is sure to reach against the
            user's push, m/s² and rad/s².
    """

    latency_s: float = 0.05
    drive_lag_s: float = 0.10
    decel_mps2: float = 1.0
    alpha_radps2: float = 2.0

    def __post_init__(self) -> None:
        for name in ("latency_s", "drive_lag_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"braking.{name} must be a number >= 0, got {v!r}")
        for name in ("decel_mps2", "alpha_radps2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"braking.{name} must be a number > 0, got {v!r}")


SANITY_BOUNDS: dict[str, tuple[str, str, float, str]] = {
    # key: (section, field, bound, unit). A judgement: what a rollator at a walking pace with
    # a user holding it can need, with room to spare (SPEC 9 limits, the loop's safety rules).
    # A larger value is a typo more often than a choice, so it needs `unsafe: true`.
    "limits.u_max_mps": ("limits", "u_max_mps", 1.5, "m/s"),
    "limits.omega_max_radps": ("limits", "omega_max_radps", 2.0, "rad/s"),
    "limits.accel_max_mps2": ("limits", "accel_max_mps2", 3.0, "m/s²"),
    "limits.alpha_max_radps2": ("limits", "alpha_max_radps2", 6.0, "rad/s²"),
    "safety.ft_stale_s": ("safety", "ft_stale_s", 0.1, "s"),
    "safety.lidar_stale_s": ("safety", "lidar_stale_s", 0.5, "s"),
    "safety.watchdog_s": ("safety", "watchdog_s", 0.5, "s"),
    "safety.fault_check_s": ("safety", "fault_check_s", 0.5, "s"),
}


@dataclass(frozen=True)
class RobotProfile:
    """Everything `walker run --hardware` needs to know about one rollator.

    Safety-relevant settings beyond `SANITY_BOUNDS` (a 50 m/s speed limit, a 100 s staleness
    limit) are refused unless the profile says `unsafe: true`.
    """

    name: str = "robot"
    description: str = ""
    ft: FtProfile = field(default_factory=FtProfile)
    lidar: LidarProfile = field(default_factory=LidarProfile)
    drive: DriveProfile = field(default_factory=DriveProfile)
    geometry: GeometryProfile = field(default_factory=GeometryProfile)
    limits: LimitsProfile = field(default_factory=LimitsProfile)
    braking: BrakingProfile = field(default_factory=BrakingProfile)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    unsafe: bool = False

    def __post_init__(self) -> None:
        if self.unsafe:
            return
        for key, (section, name, bound, unit) in SANITY_BOUNDS.items():
            value = getattr(getattr(self, section), name)
            if value > bound:
                raise ConfigError(f"{key} = {value:g} {unit} is beyond the sanity bound "
                                  f"{bound:g} {unit}; set 'unsafe: true' in the profile to "
                                  "allow it")

    def controller_config(self, base: WalkerConfig | None = None) -> WalkerConfig:
        """The controller configuration for this robot.

        The IO delivers wrenches in the canonical handle frame (push `fz`, grip `fy`, both
        positive: `walker.runtime.robot_io`), so the wrench section gets that mapping and the
        handle offset; the grid gets the lidar mounting, the limits and the shield's braking
        model this profile's.
        """
        cfg = base or WalkerConfig()
        wrench = dataclasses.replace(cfg.wrench, push_axis="fz", grip_axis="fy", push_sign=1.0,
                                     handle_offset_m=self.geometry.handle_offset_m)
        grid = dataclasses.replace(cfg.grid, lidar_x_m=self.lidar.x_m, lidar_y_m=self.lidar.y_m,
                                   lidar_yaw_rad=self.lidar.yaw_rad)
        b = self.braking
        shield = dataclasses.replace(cfg.shield, latency_s=b.latency_s, drive_lag_s=b.drive_lag_s,
                                     brake_decel_mps2=b.decel_mps2,
                                     brake_alpha_radps2=b.alpha_radps2)
        return dataclasses.replace(cfg, wrench=wrench, grid=grid, limits=self.limits.base(),
                                   shield=shield)


def substitute_env(data: Any, env: Mapping[str, str], where: str = "profile") -> Any:
    """Replace `${NAME}` / `${NAME:-fallback}` in every string of a YAML tree (module doc).

    Args:
        data: the tree read from YAML.
        env: the variables.
        where: file name for messages.

    Raises:
        ConfigError: a variable is unset and has no fallback (the message names the key).
    """
    return _substitute(data, env, where.rstrip(":"), "")


def _substitute(data: Any, env: Mapping[str, str], where: str, key: str) -> Any:
    if isinstance(data, dict):
        return {k: _substitute(v, env, where, f"{key}.{k}" if key else str(k))
                for k, v in data.items()}
    if isinstance(data, list):
        return [_substitute(v, env, where, f"{key}[{i}]") for i, v in enumerate(data)]
    if not isinstance(data, str) or "${" not in data:
        return data

    def value(m: re.Match[str]) -> str:
        name, fallback = m.group(1), m.group(2)
        if name in env:
            return env[name]
        if fallback is not None:
            return fallback
        raise ConfigError(f"{where}: {key}: environment variable {name} is not set (used as "
                          f"{m.group(0)})")

    out = _VAR.sub(value, data)
    if _VAR.fullmatch(data):
        try:
            typed = yaml.safe_load(out) if out.strip() else out
        except yaml.YAMLError:
            return out
        return typed if isinstance(typed, (int, float, bool, str)) else out
    return out


ROBOTS_PACKAGE = "walker.worlds"
ROBOTS_FOLDER = "robots"


def shipped_profile_names() -> list[str]:
    """Names of the profiles in `worlds/robots/` (without `.yaml`)."""
    folder = importlib.resources.files(ROBOTS_PACKAGE) / ROBOTS_FOLDER
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def resolve_profile_path(name: str | Path) -> Path:
    """A profile file: the path as given if it exists, else a shipped profile by name.

    `emulated`, `emulated.yaml` and `worlds/robots/emulated.yaml` all find the shipped one.

    Raises:
        ConfigError: neither a file nor a shipped profile.
    """
    p = Path(name)
    if p.is_file():
        return p
    stem = p.name[:-5] if p.name.endswith(".yaml") else p.name
    if stem in shipped_profile_names():
        resource = importlib.resources.files(ROBOTS_PACKAGE) / ROBOTS_FOLDER / f"{stem}.yaml"
        return Path(str(resource))
    raise ConfigError(f"{name}: no such robot profile file, and not a shipped profile "
                      f"({', '.join(shipped_profile_names())})")


def profile_from_dict(data: Any, where: str = "profile",
                      env: Mapping[str, str] | None = None) -> RobotProfile:
    """Build a `RobotProfile` from a YAML tree, substituting environment variables first."""
    data = substitute_env(data, os.environ if env is None else env, where)
    return build_dataclass(RobotProfile, data, where)


def load_profile(path: str | Path, env: Mapping[str, str] | None = None) -> RobotProfile:
    """Load a robot profile file (or a shipped profile by name, see `resolve_profile_path`).

    Args:
        path: the YAML file, or a shipped profile's name.
        env: variables for `${...}` substitution; default `os.environ`.

    Raises:
        ConfigError: unreadable file, unknown key, wrong type or value, unset variable.
    """
    p = resolve_profile_path(path)
    return profile_from_dict(read_yaml(p), f"{p.name}:", env)
