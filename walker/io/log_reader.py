"""Reading a run back: a walker run log, or any ROS 1/ROS 2 bag with the sensor topics (SPEC 17.1).

`read_run(path, topics)` returns the recorded streams on the loop's clock: both handle wrenches,
the scans, the wheel odometry and the commands; from a walker run log also what the loop wrote
to replay it (`/walker/setup`: configuration, controller, safety rules; `/walker/tare`: the
tare's frames), the controller's records (`/walker/record`), the map and the simulator's
ground truth.

Times. A walker log's header stamps are the loop's stamps moved onto the wall clock in integer
nanoseconds (`walker.io.runlog`); `metadata.yaml`'s `custom_data` (`walker.wall_start_ns`,
`walker.stamp_origin_ns`) maps them back. The records carry the exact float stamps of the
messages the controller was stepped on (`in`), so `RecordedRun.scan_at(stamp)` finds a scan
by its nanosecond key and hands it back with that exact stamp. A foreign bag's stamps are seconds
since its first message.

Bad input. A path that is not a bag, a bag without one of the sensor topics (the message lists
the bag's topics), a message of the wrong type or an undecodable message is one `InputError`
naming the path. A log whose writer was killed reads up to its last flushed chunk; one killed
inside a flush needs `walker log recover` first, which the error says.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.errors import InputError
from walker.io.bags import open_bag
from walker.io.ros_types import LASER_SCAN, ODOMETRY, TWIST, WRENCH_STAMPED
from walker.io.runlog import (
    TOPIC_CMD_VEL,
    TOPIC_GROUND_TRUTH,
    TOPIC_LEFT_WRENCH,
    TOPIC_MAP,
    TOPIC_ODOM,
    TOPIC_RECORD,
    TOPIC_RIGHT_WRENCH,
    TOPIC_SCAN,
    TOPIC_SETUP,
    TOPIC_TARE,
    seconds_ns,
)

_NS = 1_000_000_000


@dataclass(frozen=True)
class ReplayTopics:
    """Which topics hold the sensor streams (remap them for a foreign bag)."""

    left_wrench: str = TOPIC_LEFT_WRENCH
    right_wrench: str = TOPIC_RIGHT_WRENCH
    scan: str = TOPIC_SCAN
    odom: str = TOPIC_ODOM
    cmd_vel: str = TOPIC_CMD_VEL


@dataclass(frozen=True)
class LoggedMap:
    """The log's `/map` (row 0 the lowest y): occupied and unknown cells, resolution, origin."""

    occupied: np.ndarray
    unknown: np.ndarray
    resolution_m: float
    origin: Pose2D


@dataclass
class RecordedRun:
    """A run as recorded (module doc); lists in time order, stamps in the loop's clock, s."""

    path: Path
    left: list[Wrench]
    right: list[Wrench]
    scans: list[LaserScan]
    odoms: list[Odometry]
    commands: list[tuple[float, Command]]
    records: list[dict[str, Any]] = field(default_factory=list)
    setup: dict[str, Any] | None = None
    tare: tuple[list[Wrench], list[Wrench]] | None = None
    map: LoggedMap | None = None
    truth: list[tuple[float, float, float, float]] = field(default_factory=list)
    """The simulator's true pose (t, x, y, yaw), for figures only."""
    scan_by_ns: dict[int, LaserScan] = field(default_factory=dict)
    """The scans by their stamp in integer ns of the loop clock (`walker.io.runlog.seconds_ns`
    of the loop's stamp), for an exact look-up."""

    @property
    def is_walker_log(self) -> bool:
        """Written by walker's control loop with what a bit-exact replay needs."""
        return (self.setup is not None and self.tare is not None and bool(self.records)
                and all(k in self.records[0] for k in ("seq", "dt", "in")))

    def scan_at(self, stamp_s: float) -> LaserScan | None:
        """The scan the loop stamped `stamp_s`, with that exact float stamp (None: not in the
        log)."""
        scan = self.scan_by_ns.get(seconds_ns(stamp_s))
        return None if scan is None else dataclasses.replace(scan, stamp_s=stamp_s)


def _custom_data(path: Path) -> dict[str, str]:
    meta = path / "metadata.yaml" if path.is_dir() else path.parent / "metadata.yaml"
    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8")) if meta.exists() else None
    except (OSError, yaml.YAMLError):
        return {}
    if not isinstance(info, dict):
        return {}
    data = (info.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec)


def _wrench(stamp_s: float, msg: Any) -> Wrench:
    f, t = msg.wrench.force, msg.wrench.torque
    return Wrench(stamp_s, (float(f.x), float(f.y), float(f.z)),
                  (float(t.x), float(t.y), float(t.z)))


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _odometry(stamp_s: float, msg: Any) -> Odometry:
    p = msg.pose.pose
    return Odometry(stamp_s, float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z),
                    float(p.position.x), float(p.position.y), _yaw(p.orientation))


def _scan(stamp_s: float, msg: Any) -> LaserScan:
    inten = np.asarray(msg.intensities, dtype=np.float64)
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    return LaserScan(stamp_s, float(msg.angle_min), float(msg.angle_increment),
                     float(msg.range_min), float(msg.range_max), ranges,
                     inten if inten.size == ranges.size else None)


def wrench_from_row(row: list[float]) -> Wrench:
    """A frame from its `[stamp, fx, fy, fz, tx, ty, tz]` row (`walker.io.runlog.wrench_row`)."""
    return Wrench(row[0], (row[1], row[2], row[3]), (row[4], row[5], row[6]))


def _map(msg: Any) -> LoggedMap:
    info = msg.info
    cells = np.asarray(msg.data, dtype=np.int8).reshape(int(info.height), int(info.width))
    # The resolution travels as float32: a map_server value (0.05) comes back to 7 digits.
    resolution = float(f"{float(info.resolution):.7g}")
    o = info.origin
    return LoggedMap(cells == 100, cells < 0, resolution,
                     Pose2D(float(o.position.x), float(o.position.y), _yaw(o.orientation)))


def read_run(path: str | Path, topics: ReplayTopics | None = None) -> RecordedRun:
    """The recorded streams of a run log or bag (module doc).

    Raises:
        InputError: not a bag, a missing sensor topic, a wrong type, an undecodable message.
    """
    p = Path(path)
    topics = topics or ReplayTopics()
    if not p.exists():
        raise InputError(f"{p}: no such run log or bag")
    custom = _custom_data(p)
    try:
        return _read(p, topics, custom)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags and mcap raise many kinds
        text = " ".join(str(exc).split())[:300] or type(exc).__name__
        raise InputError(f"{p}: cannot read it as a run log or ROS bag ({text}); a log whose "
                         "writer was killed inside a flush needs `walker log recover` "
                         "first") from None


def _read(p: Path, topics: ReplayTopics, custom: dict[str, str]) -> RecordedRun:
    wanted = {topics.left_wrench: WRENCH_STAMPED, topics.right_wrench: WRENCH_STAMPED,
              topics.scan: LASER_SCAN, topics.odom: ODOMETRY}
    with open_bag(p, error=lambda m: InputError(f"{p}: {m}")) as (reader, deserialize):
        present = {c.topic: c.msgtype for c in reader.connections}
        for topic, msgtype in wanted.items():
            if topic not in present:
                listing = ", ".join(f"{t} ({present[t]})" for t in sorted(present)) or "none"
                raise InputError(f"{p}: no topic {topic} ({msgtype}); the bag has {listing}")
            if present[topic] != msgtype:
                raise InputError(f"{p}: topic {topic} is {present[topic]}, expected {msgtype}")
        if "walker.wall_start_ns" in custom:
            origin = int(custom["walker.wall_start_ns"]) - int(
                custom.get("walker.stamp_origin_ns", "0"))
        else:
            origin = None  # a foreign bag: seconds since its first message
        run = RecordedRun(p, [], [], [], [], [])
        conns = [c for c in reader.connections
                 if c.topic in wanted or c.topic in (topics.cmd_vel, TOPIC_RECORD, TOPIC_SETUP,
                                                     TOPIC_TARE, TOPIC_MAP, TOPIC_GROUND_TRUTH)]
        for conn, log_ns, raw in reader.messages(connections=conns):
            msg = deserialize(raw, conn.msgtype)
            topic = conn.topic
            has_header = hasattr(msg, "header")
            ns = _stamp_ns(msg) if has_header else int(log_ns)
            if origin is None:
                origin = ns
            t = (ns - origin) / 1e9
            if topic == topics.left_wrench:
                run.left.append(_wrench(t, msg))
            elif topic == topics.right_wrench:
                run.right.append(_wrench(t, msg))
            elif topic == topics.scan:
                run.scans.append(_scan(t, msg))
                run.scan_by_ns[ns - origin] = run.scans[-1]
            elif topic == topics.odom:
                run.odoms.append(_odometry(t, msg))
            elif topic == topics.cmd_vel and conn.msgtype == TWIST:
                run.commands.append((t, Command(float(msg.linear.x), float(msg.angular.z))))
            elif topic == TOPIC_RECORD:
                run.records.append(json.loads(msg.data))
            elif topic == TOPIC_SETUP:
                run.setup = json.loads(msg.data)
            elif topic == TOPIC_TARE:
                tare = json.loads(msg.data)
                run.tare = ([wrench_from_row(r) for r in tare["left"]],
                            [wrench_from_row(r) for r in tare["right"]])
            elif topic == TOPIC_MAP:
                run.map = _map(msg)
            elif topic == TOPIC_GROUND_TRUTH:
                pose = msg.pose.pose
                run.truth.append((t, float(pose.position.x), float(pose.position.y),
                                  _yaw(pose.orientation)))
    for name, stream in (("left wrench", run.left), ("right wrench", run.right),
                         ("scan", run.scans), ("odometry", run.odoms)):
        if not stream:
            raise InputError(f"{p}: no {name} messages (topic present but empty)")
    for stream in (run.left, run.right, run.scans, run.odoms):
        stream.sort(key=lambda m: m.stamp_s)
    return run
