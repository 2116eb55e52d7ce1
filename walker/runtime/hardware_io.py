"""The real robot behind the `RobotIO` interface: the drivers of `walker.hardware` (SPEC 11).

`HardwareIO(profile)` builds, from a robot profile (`walker.runtime.profile`), the two handle
sensors (`SensONEReader`, `BotaDriverSensor`, or ROS topics), the lidar (`HokuyoLidar`) and
the wheel drives (`CiA402Drive` or `RoboClawDrive`), and adds what the loop expects on top of
the raw drivers:

- Handle wrenches in the canonical handle frame (`walker.runtime.robot_io`): the profile's
  per-handle axis mapping moves the push axis to `fz` and the grip axis to `fy`, with their
  signs, and keeps the four other axes in their order in the remaining slots (`fx, tx, ty, tz`).
  So two sensors mounted differently feed one controller configuration, and the run log's
  `wrench.force.z` is the push, as `walker identify` reads it (CONTRACTS.md).
- Odometry from the encoders (`walker.hardware.odometry.WheelOdometry`) and wheel speeds from
  commands (`walker.core.kinematics.DiffDrive.wheel_speeds`, scaled down to the wheel speed limit
  keeping the curvature).

Device libraries are imported by the drivers when they open (`pip install 'walker[hardware]'`).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

from walker.core.kinematics import DiffDrive
from walker.core.messages import WRENCH_AXES, Command, LaserScan, Odometry, Wrench
from walker.errors import HardwareError
from walker.hardware.interfaces import ForceTorqueSensor, Lidar, SensorCounters, WheelDrive
from walker.hardware.odometry import WheelOdometry
from walker.io.ros_types import WRENCH_STAMPED, python_class
from walker.optional import optional_import
from walker.runtime.profile import HandleSensor, RobotProfile

_PUSH_SLOT, _GRIP_SLOT = WRENCH_AXES.index("fz"), WRENCH_AXES.index("fy")


def axis_permutation(handle: HandleSensor) -> tuple[tuple[int, float], ...]:
    """(source axis index, sign) for each canonical axis fx, fy, fz, tx, ty, tz."""
    push, grip = WRENCH_AXES.index(handle.push_axis), WRENCH_AXES.index(handle.grip_axis)
    rest = iter(i for i in range(6) if i not in (push, grip))
    out: list[tuple[int, float]] = []
    for slot in range(6):
        if slot == _PUSH_SLOT:
            out.append((push, handle.push_sign))
        elif slot == _GRIP_SLOT:
            out.append((grip, handle.grip_sign))
        else:
            out.append((next(rest), 1.0))
    return tuple(out)


def canonical_wrench(w: Wrench, permutation: tuple[tuple[int, float], ...]) -> Wrench:
    """A sensor-frame wrench in the canonical handle frame (module docstring)."""
    raw = (*w.force_n, *w.torque_nm)
    v = [sign * raw[i] for i, sign in permutation]
    return Wrench(w.stamp_s, (v[0], v[1], v[2]), (v[3], v[4], v[5]))


class RosWrenchSensor:
    """A handle sensor published on a ROS 2 `geometry_msgs/msg/WrenchStamped` topic (rclpy).

    Messages are stamped on receipt with `time.monotonic()`, like the serial readers; the
    subscription is spun in a background thread. Needs a sourced ROS 2 environment.

    Args:
        topic: the topic name.
        name: label for messages.
    """

    def __init__(self, topic: str, *, name: str = "ROS wrench") -> None:
        self.topic = topic
        self.name = name
        self._latest: Wrench | None = None
        self._frames = 0
        self._node: Any = None
        self._executor: Any = None
        self._thread: threading.Thread | None = None

    def open(self) -> None:
        module, cls = python_class(WRENCH_STAMPED)
        rclpy, executors, msgs = (
            optional_import(name, package=name.split(".")[0],
                            needed_for=f"{self.name} (ros F/T backend)",
                            install="source a ROS 2 installation's setup.bash first",
                            error=HardwareError)
            for name in ("rclpy", "rclpy.executors", module))
        if not rclpy.ok():
            rclpy.init()
        self._node = rclpy.create_node(f"walker_{self.name.replace(' ', '_')}")
        self._node.create_subscription(getattr(msgs, cls), self.topic, self._on_message, 10)
        self._executor = executors.SingleThreadedExecutor()
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True,
                                        name=f"ros-{self.name}")
        self._thread.start()

    def _on_message(self, msg: Any) -> None:
        f, t = msg.wrench.force, msg.wrench.torque
        self._latest = Wrench(time.monotonic(), (f.x, f.y, f.z), (t.x, t.y, t.z))
        self._frames += 1

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None
        if self._node is not None:
            self._node.destroy_node()
            self._node = None

    def read_latest(self) -> Wrench | None:
        return self._latest

    def counters(self) -> SensorCounters:
        return SensorCounters(frames_ok=self._frames)


def build_ft(profile: RobotProfile) -> tuple[ForceTorqueSensor, ForceTorqueSensor]:
    """The (left, right) handle sensors of a profile (not opened)."""
    ft = profile.ft
    if ft.backend == "sensone":
        from walker.hardware.sensone import SensONEReader, SensONESettings

        settings = SensONESettings(baudrate=ft.baudrate, configure=ft.configure,
                                   sinc_length=ft.sinc_length)
        return (SensONEReader(ft.left.port, settings, name="left handle"),
                SensONEReader(ft.right.port, settings, name="right handle"))
    if ft.backend == "bota":
        from walker.hardware.bota import BotaDriverSensor

        return (BotaDriverSensor(ft.left.bota_config, name="left handle"),
                BotaDriverSensor(ft.right.bota_config, name="right handle"))
    return (RosWrenchSensor(ft.left.topic, name="left handle"),
            RosWrenchSensor(ft.right.topic, name="right handle"))


def build_lidar(profile: RobotProfile) -> Lidar:
    """The profile's lidar (not opened)."""
    from walker.hardware.hokuyo import HokuyoLidar, HokuyoSettings

    lp = profile.lidar
    return HokuyoLidar(HokuyoSettings(host=lp.host, port=lp.port,
                                      open_timeout_s=lp.open_timeout_s), name="lidar")


def build_drive(profile: RobotProfile) -> WheelDrive:
    """The profile's wheel drives (not opened)."""
    d = profile.drive
    if d.backend == "roboclaw":
        from walker.hardware.roboclaw import RoboClawDrive, RoboClawSettings

        r = d.roboclaw
        return RoboClawDrive(r.port, RoboClawSettings(
            counts_per_rev=r.counts_per_rev, address=r.address, baudrate=r.baudrate,
            left_channel=r.left_channel, left_direction=r.left_direction,
            right_direction=r.right_direction))
    from walker.hardware.cia402 import CiA402Drive, CiA402Settings, CiA402Wheel

    c = d.cia402
    return CiA402Drive(
        CiA402Wheel(c.left_node_id, c.counts_per_rev, c.velocity_units_per_rev_s,
                    c.left_direction),
        CiA402Wheel(c.right_node_id, c.counts_per_rev, c.velocity_units_per_rev_s,
                    c.right_direction),
        CiA402Settings(interface=c.interface, channel=c.channel, bitrate=c.bitrate,
                       host_node_id=c.host_node_id, sync_period_s=c.sync_period_s,
                       heartbeat_period_s=c.heartbeat_period_s,
                       heartbeat_timeout_s=c.heartbeat_timeout_s,
                       quick_stop_option_code=c.quick_stop_option_code,
                       shutdown_option_code=c.shutdown_option_code))


class HardwareIO:
    """A robot profile's devices as a `walker.runtime.robot_io.RobotIO`.

    Args:
        profile: the robot profile.
        ft, lidar, drive: drivers to use instead of building them from the profile (tests,
            other hardware); the profile still gives the mapping and geometry.
    """

    def __init__(self, profile: RobotProfile, *, ft: tuple[ForceTorqueSensor,
                 ForceTorqueSensor] | None = None, lidar: Lidar | None = None,
                 drive: WheelDrive | None = None) -> None:
        self.profile = profile
        self._ft = ft
        self._lidar = lidar
        self._drive = drive
        self._perm = (axis_permutation(profile.ft.left), axis_permutation(profile.ft.right))
        geo = profile.geometry
        self.geometry = DiffDrive(geo.wheel_radius_m, geo.track_m)
        self._odometry = WheelOdometry(self.geometry)
        self._odom: Odometry | None = None
        self._opened: list[Any] = []
        self._cache: list[tuple[Wrench | None, Wrench | None]] = [(None, None), (None, None)]

    @property
    def drive(self) -> WheelDrive:
        if self._drive is None:
            raise HardwareError("hardware IO is not open")
        return self._drive

    def open(self) -> None:
        """Open the drives (motors disabled), the lidar and both handle sensors.

        Raises:
            HardwareError: a device cannot be opened or does not answer (the ones already
                opened are closed again).
        """
        if self._opened:
            return
        p = self.profile
        self._ft = self._ft or build_ft(p)
        self._lidar = self._lidar or build_lidar(p)
        self._drive = self._drive or build_drive(p)
        try:
            for device in (self._drive, self._lidar, *self._ft):
                device.open()
                self._opened.append(device)
        except BaseException:
            self.close()
            raise
        self._odometry.reset()
        self._odom = None

    def close(self) -> None:
        """Close every opened device, drives first (their close stops the motors)."""
        errors = []
        while self._opened:
            device = self._opened.pop(0)
            try:
                device.close()
            except Exception as exc:  # noqa: BLE001 - close the rest whatever happens
                errors.append(str(exc))
        if errors:
            raise HardwareError("; ".join(errors))

    def read_wrenches(self) -> tuple[Wrench | None, Wrench | None]:
        """Newest wrenches of both handles in the canonical frame (`canonical_wrench`)."""
        assert self._ft is not None
        out: list[Wrench | None] = []
        for i, sensor in enumerate(self._ft):
            raw = sensor.read_latest()
            last_raw, last_mapped = self._cache[i]
            if raw is not last_raw:  # map each frame once
                last_raw, last_mapped = raw, (None if raw is None
                                              else canonical_wrench(raw, self._perm[i]))
                self._cache[i] = (last_raw, last_mapped)
            out.append(last_mapped)
        return out[0], out[1]

    def read_scan(self) -> LaserScan | None:
        assert self._lidar is not None
        return self._lidar.latest_scan()

    def read_odometry(self) -> Odometry | None:
        """Odometry from a fresh encoder reading (a drive round trip on the RoboClaw)."""
        self._odom = self._odometry.update(self.drive.read_encoders())
        return self._odom

    def send_command(self, command: Command) -> None:
        if not (math.isfinite(command.u_mps) and math.isfinite(command.omega_radps)):
            raise HardwareError(f"non-finite command {command}")
        left, right = self.geometry.wheel_speeds(command.u_mps, command.omega_radps,
                                                 self.profile.limits.max_wheel_speed_radps)
        self.drive.command_wheels(left, right)

    def enable(self) -> None:
        self.drive.enable()

    def disable(self) -> None:
        self.drive.disable()

    def fault(self) -> str | None:
        return self.drive.fault()

    def set_watchdog(self, timeout_s: float) -> None:
        self.drive.set_watchdog(timeout_s)

    def counters(self) -> dict[str, SensorCounters]:
        out: dict[str, SensorCounters] = {}
        if self._ft is not None:
            out["left_ft"] = self._ft[0].counters()
            out["right_ft"] = self._ft[1].counters()
        if self._lidar is not None:
            out["lidar"] = self._lidar.counters()
        return out
