"""Run log: everything a control run saw and decided, as a ROS 2 bag in MCAP storage (SPEC 1).

One `RunLog` is one ROS 2 bag folder (`metadata.yaml` + `<folder>.mcap`, rosbag2 metadata
version 9), written by `walker.io.bag_writer` with the official MCAP library (`mcap`) and CDR
messages serialised by `rosbags` (both optional: `pip install 'walker[ros]'`, imported when a
log is opened). The topics are those of CONTRACTS.md "Recordings", so `walker identify`
(`walker.learn.recordings.load_recordings`), `ros2 bag play`, Foxglove and any MCAP reader read
a run log as they read a demonstration:

    topic                 type                              from
    /left_ft/wrench       geometry_msgs/msg/WrenchStamped   `wrenches` (left handle)
    /right_ft/wrench      geometry_msgs/msg/WrenchStamped   `wrenches` (right handle)
    /odom                 nav_msgs/msg/Odometry             `odometry` (wheel encoders)
    /scan                 sensor_msgs/msg/LaserScan         `scan` (float32 ranges)
    /cmd_vel              geometry_msgs/msg/Twist           `command`
    /ground_truth/odom    nav_msgs/msg/Odometry             `ground_truth` (simulator only)
    /tf                   tf2_msgs/msg/TFMessage            odom -> base_link from `odometry`;
                                                            map -> odom from `ground_truth`
    /map                  nav_msgs/msg/OccupancyGrid        `map` or `occupancy_map=` (latched)
    /walker/record        std_msgs/msg/String               `record`: one compact JSON object
    /walker/state         std_msgs/msg/String               `record`: the state name
    /walker/paths         visualization_msgs/msg/MarkerArray `paths` (the loop, planning
                                                            steps at most 10 Hz): the paths
                                                            as line strips, frame base_link
    /tf_static            tf2_msgs/msg/TFMessage            base_link -> laser from
                                                            `laser_mount=` (latched)

and, from the simulator with people in the scene (SPEC 15):

    /people/markers       visualization_msgs/msg/MarkerArray `people`: one cylinder per person

`/map` (and `/tf_static`) is offered with transient-local durability (reliable, keep last 1;
in the topic's `offered_qos_profiles`), so `ros2 bag play` latches it as map_server does. The
map -> odom transform is the true pose (`ground_truth`) composed with the inverse of the latest
wheel odometry pose written before it; there is none before the first odometry.

Times. The loop stamps its messages in its own clock (`time.monotonic()` on the robot,
simulated seconds in the simulator). The log puts them on the wall clock of the run: the first
stamp it is given becomes the wall-clock time at which the log was opened (`time.time()`, or
`wall_start_s`), and every stamp keeps its distance from the first:

    header stamp (ns since 1970) = wall_start_ns + round(stamp_s * 1e9) - round(first_stamp_s * 1e9)

computed in integer nanoseconds, so differences of stamps (all `walker identify` uses) are
those of the loop, exactly. `metadata.yaml`'s `custom_data` keeps `walker.wall_start_ns` and
`walker.stamp_origin_ns` (the first stamp, loop clock) to map back; the JSON of
`/walker/record` keeps the loop's own `stamp`. A message's bag (log) time is its header stamp,
except that bag time never goes backwards: a message stamped before one already written (a
lidar scan carries the time it was measured, and is logged after newer F/T frames) gets the bag
time of the latest message. Messages are written in call order.

The live view (SPEC 17.2). Each message is built and serialised to CDR once, then handed to
every outlet (`walker.io.outlets`): the bag folder's MCAP file and the `outlets=` given, such as
the Foxglove WebSocket server of `walker.io.live_view`, which publishes the same topics with the
same `ros2msg` schemas and bytes; so Foxglove shows a live run and its recorded log with the
same panels. `RunLog(None, outlets=...)` writes no folder, only to the outlets (`--live`
without `--log`). The methods may be called from more than one thread (the simulator writes
its people from the loop's thread, the rest comes from the log thread): the message order per
topic is the call order.

What survives an interruption. `close()` (the context manager closes on every exit, an
exception included; the CLI turns Ctrl-C and SIGTERM into a normal close) writes everything.
Between closes, messages collect in an MCAP chunk in memory; a flush (every `flush_interval_s`
of bag time, 1 s by default, at `flush()`, and whenever a chunk reaches about 1 MiB) writes it
and leaves the folder a complete bag, `metadata.yaml` included. A process killed outright
(SIGKILL, SIGTERM without a handler, the loop's device-side watchdog case) leaves a bag that
rosbags, `ros2 bag` and MCAP readers read up to its last flush. Only a kill inside a flush can
leave a file without its closing magic (or a `metadata.yaml` that runs ahead of it), and logs of
earlier walker versions have no footer at all: `walker log recover DIR`
(`walker.io.log_recover.recover_run_log`) repairs both, like `ros2 bag reindex`.
"""

from __future__ import annotations

import json
import math
import shutil
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.core.record import Cluster, ControllerRecord
from walker.errors import WalkerError
from walker.io.bag_writer import QOS_LATCHED, BagTopic, BagWriter, import_mcap
from walker.io.log_recover import Recovery, recover_run_log  # noqa: F401 - re-exported
from walker.io.outlets import Outlet, Outlets
from walker.io.plan_markers import PathStrip, plan_strips
from walker.io.ros_types import (
    LASER_SCAN,
    MARKER_ARRAY,
    OCCUPANCY_GRID,
    ODOMETRY,
    STRING,
    TF_MESSAGE,
    TWIST,
    WRENCH_STAMPED,
)
from walker.optional import optional_import

TOPIC_LEFT_WRENCH = "/left_ft/wrench"
TOPIC_RIGHT_WRENCH = "/right_ft/wrench"
TOPIC_ODOM = "/odom"
TOPIC_SCAN = "/scan"
TOPIC_CMD_VEL = "/cmd_vel"
TOPIC_GROUND_TRUTH = "/ground_truth/odom"
TOPIC_TF = "/tf"
TOPIC_MAP = "/map"
TOPIC_RECORD = "/walker/record"
TOPIC_STATE = "/walker/state"
TOPIC_PEOPLE = "/people/markers"
TOPIC_PATHS = "/walker/paths"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_SETUP = "/walker/setup"
TOPIC_TARE = "/walker/tare"

TOPICS: dict[str, str] = {
    TOPIC_LEFT_WRENCH: WRENCH_STAMPED,
    TOPIC_RIGHT_WRENCH: WRENCH_STAMPED,
    TOPIC_ODOM: ODOMETRY,
    TOPIC_SCAN: LASER_SCAN,
    TOPIC_CMD_VEL: TWIST,
    TOPIC_GROUND_TRUTH: ODOMETRY,
    TOPIC_TF: TF_MESSAGE,
    TOPIC_MAP: OCCUPANCY_GRID,
    TOPIC_RECORD: STRING,
    TOPIC_STATE: STRING,
}
"""Every topic of a control run, with its message type."""

SIM_TOPICS: dict[str, str] = {TOPIC_PEOPLE: MARKER_ARRAY}
"""Topics only the simulator writes, with their message types."""
LOOP_TOPICS: dict[str, str] = {TOPIC_SETUP: STRING, TOPIC_TARE: STRING}
"""What the control loop writes once per run so the run can be replayed (SPEC 17.1): the setup
(configuration, controller, safety rules; latched) and the tare's frames."""
VIEW_TOPICS: dict[str, str] = {TOPIC_PATHS: MARKER_ARRAY, TOPIC_TF_STATIC: TF_MESSAGE}
"""What a viewer needs beyond the data (SPEC 17.2): the planner's paths (`paths`, which the
loop writes from planning steps, at most 10 Hz) and the lidar's mount (`laser_mount=`)."""
_TYPES = {**TOPICS, **SIM_TOPICS, **LOOP_TOPICS, **VIEW_TOPICS}

LATCHED_TOPICS = frozenset({TOPIC_MAP, TOPIC_SETUP, TOPIC_TF_STATIC})
"""Topics offered with transient-local durability (`walker.io.bag_writer.QOS_LATCHED`)."""

FRAME_LEFT_FT = "left_ft"
FRAME_RIGHT_FT = "right_ft"
FRAME_ODOM = "odom"
FRAME_MAP = "map"
FRAME_BASE = "base_link"
FRAME_LASER = "laser"

_NS = 1_000_000_000


class GridMap(Protocol):
    """What the run log needs of a map: `walker.world.maps.OccupancyMap` is one.

    Attributes:
        occupied, unknown: bool arrays, shape (height, width); row 0 is the lowest y.
        resolution_m: cell side, m.
        origin: pose of the lower-left corner of cell (0, 0) in the map frame.
    """

    @property
    def occupied(self) -> NDArray[np.bool_]: ...

    @property
    def unknown(self) -> NDArray[np.bool_]: ...

    @property
    def resolution_m(self) -> float: ...

    @property
    def origin(self) -> Pose2D: ...


def wrench_row(w: Wrench) -> list[float]:
    """A frame as `[stamp, fx, fy, fz, tx, ty, tz]`, for the JSON of the tare and the records."""
    return [w.stamp_s, *w.force_n, *w.torque_nm]


def seconds_ns(seconds: float) -> int:
    """Seconds as integer nanoseconds, whole seconds apart so that large values (wall-clock
    times) stay exact to the nanosecond; a stamp's key in the log (`walker.io.log_reader`)."""
    whole = math.floor(seconds)
    return int(whole) * _NS + int(round((seconds - whole) * _NS))


def _stamp_ns(stamp_s: float) -> int:
    if not (isinstance(stamp_s, (int, float)) and math.isfinite(stamp_s) and stamp_s >= 0):
        raise WalkerError(f"run log: stamps must be finite seconds >= 0, got {stamp_s!r}")
    return seconds_ns(stamp_s)


def _num(x: float | None) -> float | None:
    """A JSON-safe number: non-finite values become null (strict JSON has no NaN)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def cluster_json(cluster: Cluster | None) -> dict[str, Any] | None:
    """The JSON form of a cluster (SPEC 6), angles in rad, lengths in m, curvatures in 1/m."""
    if cluster is None:
        return None
    return {
        "level_radius_m": _num(cluster.level_radius_m),
        "phi_rad": _num(cluster.phi_rad),
        "span_m": _num(cluster.span_m),
        "kappa": _num(cluster.kappa),
        "kappa_min": _num(cluster.kappa_min),
        "kappa_max": _num(cluster.kappa_max),
        "track_id": cluster.track_id,
        "votes": _num(cluster.votes),
    }


def record_json(rec: ControllerRecord, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The `/walker/record` object of one controller step.

    Keys: `stamp` (s), `state`, `mode`, `planned`, `u_d`, `omega_d` (admittance, m/s, rad/s),
    `phi_h` (rad), `u_cmd`, `omega_cmd` (the controller's command after its limits), `F_h` (N),
    `tau_h` (N·m), `hands_on`, `hands_on_left`, `hands_on_right`, `damping` (N·s/m, for the next
    step), `alpha`, `beta`, `phi_shared`, `kappa_shared`, `selected` (cluster or null),
    `levels` (per level: `radius_m`, `n_paths`, `n_free`, `clusters` with their votes),
    `decided`, `decision_time_s`, `raw_state` (the planner's state before the SPEC 13
    hysteresis), `blind` (SPEC 12.2), `u_req`, `omega_req` (the command before the shield) and
    `shield` (`{reason, scale, speed_limit_mps, contact_distance_m, clearance_m}`, SPEC 12.1;
    distances beyond the shield's horizon or reach are null); then the keys of `extra` (e.g.
    the safety gate of the loop).
    """
    inputs = rec.inputs
    out: dict[str, Any] = {
        "stamp": _num(rec.stamp_s),
        "state": rec.state,
        "mode": rec.mode,
        "planned": rec.planned,
        "u_d": _num(rec.u_d),
        "omega_d": _num(rec.omega_d),
        "phi_h": _num(rec.phi_h),
        "u_cmd": _num(rec.command.u_mps),
        "omega_cmd": _num(rec.command.omega_radps),
        "F_h": _num(inputs.force_n),
        "tau_h": _num(inputs.torque_nm),
        "hands_on": inputs.hands_on,
        "hands_on_left": inputs.hands_on_left,
        "hands_on_right": inputs.hands_on_right,
        "damping": _num(rec.damping_ns_per_m),
        "alpha": _num(rec.alpha),
        "beta": _num(rec.beta),
        "phi_shared": _num(rec.phi_shared),
        "kappa_shared": _num(rec.kappa_shared),
        "selected": cluster_json(rec.selected),
        "levels": [
            {"radius_m": _num(level.radius_m), "n_paths": level.n_paths, "n_free": level.n_free,
             "clusters": [cluster_json(c) for c in level.clusters]}
            for level in rec.levels
        ],
        "decided": rec.decided,
        "decision_time_s": _num(rec.decision_time_s),
        "raw_state": rec.raw_state,
        "blind": rec.blind,
    }
    if rec.requested is not None:
        out["u_req"] = _num(rec.requested.u_mps)
        out["omega_req"] = _num(rec.requested.omega_radps)
    if rec.shield is not None:
        sh = rec.shield
        out["shield"] = {"reason": sh.reason, "scale": _num(sh.scale),
                         "speed_limit_mps": _num(sh.speed_limit_mps),
                         "contact_distance_m": _num(sh.contact_distance_m),
                         "clearance_m": _num(sh.clearance_m)}
    if extra:
        out.update(extra)
    return out


def _import_typestore() -> Any:
    # rosbags is optional: the controller, the simulator and the drivers run without it. Only
    # its public typestore is used: message classes, CDR serialisation, message definitions.
    typesys = optional_import("rosbags.typesys", package="rosbags",
                              needed_for="writing a run log", extra="ros")
    return typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)


def _is_bag_folder(path: Path) -> bool:
    """True for an empty folder or one holding only what a ROS 2 bag writer leaves."""
    for child in path.iterdir():
        if child.is_dir():
            return False
        if child.name not in ("metadata.yaml", "metadata.yaml.tmp") and \
                child.suffix not in (".mcap", ".db3", ".zstd"):
            return False
    return True


class RunLog:
    """Writer of one run log (a ROS 2 bag folder, MCAP storage); see the module docstring.

    Writes are serialised by a lock, so a second thread may write too (the simulator's
    people); pass the map to the constructor, or call `map` before the run starts.

    Args:
        directory: the bag folder to create (its parents are created too); None: no folder,
            the messages go to `outlets` only.
        overwrite: replace an existing folder, which must be a bag folder (or empty); any other
            existing path is refused so that a typo cannot delete unrelated files.
        flush_interval_s: bag time between flushes, s; None flushes only at `flush()`,
            `close()` and when a chunk is full.
        occupancy_map: a static map (e.g. `walker.world.maps.OccupancyMap`) to write to the
            latched `/map` at the start of the log (stamped `wall_start_s`).
        wall_start_s: the wall-clock time the first stamp becomes, s since 1970; None: the
            time at open (`time.time()`). Given, the log does not depend on the wall clock.
        outlets: more outlets for every serialised message, after the bag (e.g. the live
            view, `walker.io.live_view.LiveServer`); closed with the log.
        laser_mount: the lidar's pose in `base_link` (x, y, yaw), written at the start as the
            latched base_link -> laser transform of `/tf_static`, so that a viewer can place
            the scan.

    Raises:
        WalkerError: rosbags or mcap is missing, an argument is out of range, the folder
            exists (without `overwrite`), or it cannot be created.

    Example:
        >>> with RunLog("runs/today", occupancy_map=world_map) as log:  # doctest: +SKIP
        ...     log.wrenches(t, left, right)
        ...     log.record(controller.step(left, right, scan, odom, dt))
    """

    def __init__(self, directory: str | Path | None, *, overwrite: bool = False,
                 flush_interval_s: float | None = 1.0, occupancy_map: GridMap | None = None,
                 wall_start_s: float | None = None, outlets: Sequence[Outlet] = (),
                 laser_mount: Pose2D | None = None) -> None:
        self.path = Path(directory) if directory is not None else None
        self._ts = _import_typestore()
        if self.path is not None:
            import_mcap()  # fail before touching the folder
        if flush_interval_s is not None and not (math.isfinite(flush_interval_s)
                                                 and flush_interval_s > 0):
            raise WalkerError(f"run log: flush_interval_s must be > 0 or None, "
                              f"got {flush_interval_s!r}")
        if wall_start_s is not None and not (isinstance(wall_start_s, (int, float))
                                             and math.isfinite(wall_start_s)
                                             and wall_start_s >= 0):
            raise WalkerError(f"run log: wall_start_s must be finite seconds >= 0 since 1970, "
                              f"got {wall_start_s!r}")
        if self.path is not None and (self.path.exists() or self.path.is_symlink()):
            if not overwrite:
                raise WalkerError(f"{self.path}: already exists; choose another log folder or "
                                  "allow overwriting it")
            if not self.path.is_dir() or not _is_bag_folder(self.path):
                raise WalkerError(f"{self.path}: exists and is not a bag folder; refusing to "
                                  "overwrite it")
            shutil.rmtree(self.path)
        self._wall_ns = time.time_ns() if wall_start_s is None else seconds_ns(wall_start_s)
        self._bag: BagWriter | None = None
        if self.path is not None:
            try:
                self._bag = BagWriter(self.path, library="walker run log",
                                      custom_data={"walker.wall_start_ns": str(self._wall_ns)})
            except OSError as exc:
                raise WalkerError(f"{self.path}: cannot create the run log: {exc}") from None
        self._out = Outlets([*([self._bag] if self._bag is not None else []), *outlets])
        self._where = str(self.path) if self.path is not None else "live view"
        self._lock = threading.Lock()
        self._origin_ns: int | None = None
        self._flush_ns = None if flush_interval_s is None else int(flush_interval_s * _NS)
        self._last_flush_ns: int | None = None
        self._channels: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._last_ns = 0
        self._odom_pose: tuple[float, float, float] | None = None
        self._closed = False
        T = self._ts.types
        self._Time = T["builtin_interfaces/msg/Time"]
        self._Header = T["std_msgs/msg/Header"]
        self._Vector3 = T["geometry_msgs/msg/Vector3"]
        self._Wrench = T["geometry_msgs/msg/Wrench"]
        self._WrenchStamped = T[WRENCH_STAMPED]
        self._Point = T["geometry_msgs/msg/Point"]
        self._Quaternion = T["geometry_msgs/msg/Quaternion"]
        self._Pose = T["geometry_msgs/msg/Pose"]
        self._PoseCov = T["geometry_msgs/msg/PoseWithCovariance"]
        self._Twist = T[TWIST]
        self._TwistCov = T["geometry_msgs/msg/TwistWithCovariance"]
        self._Odometry = T[ODOMETRY]
        self._LaserScan = T[LASER_SCAN]
        self._String = T[STRING]
        self._Transform = T["geometry_msgs/msg/Transform"]
        self._TransformStamped = T["geometry_msgs/msg/TransformStamped"]
        self._TFMessage = T[TF_MESSAGE]
        self._MapMetaData = T["nav_msgs/msg/MapMetaData"]
        self._OccupancyGrid = T[OCCUPANCY_GRID]
        # Unknown covariance (all zeros): shared, never mutated.
        self._cov = np.zeros(36, dtype=np.float64)
        self._no_intensities = np.zeros(0, dtype=np.float32)
        self._warm_up()
        if occupancy_map is not None:
            self.map(occupancy_map)
        if laser_mount is not None:
            ns = self._last_ns if self._counts else self._wall_ns
            self._write(TOPIC_TF_STATIC, ns, self._tf_msg(
                ns, FRAME_BASE, FRAME_LASER, laser_mount.x_m, laser_mount.y_m,
                laser_mount.yaw_rad))
        if occupancy_map is not None or laser_mount is not None:
            self.flush()

    def _warm_up(self) -> None:
        """Serialise one message of each per-cycle type now: rosbags generates its serialisers
        on first use (tens of ms), which must not happen in the middle of a real-time run."""
        empty = self._no_intensities
        samples = {
            WRENCH_STAMPED: self._wrench_msg(0, "", Wrench(0.0)),
            ODOMETRY: self._odometry_msg(0, "", 0.0, 0.0, 0.0, 0.0, 0.0),
            LASER_SCAN: self._LaserScan(
                header=self._header(0, ""), angle_min=0.0, angle_max=0.0, angle_increment=0.0,
                time_increment=0.0, scan_time=0.0, range_min=0.0, range_max=0.0,
                ranges=empty, intensities=empty),
            TWIST: self._Twist(linear=self._vec(0, 0, 0), angular=self._vec(0, 0, 0)),
            STRING: self._String(data=""),
            TF_MESSAGE: self._tf_msg(0, "", "", 0.0, 0.0, 0.0),
            MARKER_ARRAY: self._ts.types[MARKER_ARRAY](markers=[self._line_strip(
                self._header(0, ""), PathStrip("", 0, np.zeros((2, 2)), (0, 0, 0, 0), 0.0))]),
        }
        for msgtype, msg in samples.items():
            self._ts.serialize_cdr(msg, msgtype)

    # ---- lifecycle ---------------------------------------------------------------------------
    @property
    def mcap_path(self) -> Path:
        """The MCAP storage file inside the bag folder."""
        if self._bag is None:
            raise WalkerError("run log: no bag folder (opened for the live view only)")
        return self._bag.mcap_path

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def wall_start_s(self) -> float:
        """The wall-clock time the first stamp maps to, s since 1970 (see the module docstring)."""
        return self._wall_ns / _NS

    @property
    def stamp_origin_s(self) -> float | None:
        """The first stamp written (the loop's clock, s); None before the first message."""
        return None if self._origin_ns is None else self._origin_ns / _NS

    def counts(self) -> dict[str, int]:
        """Messages written so far (flushed or not), per topic."""
        return dict(self._counts)

    def flush(self) -> None:
        """Write the messages so far to the file: the folder is then a complete bag."""
        try:
            with self._lock:
                self._out.flush()
        except OSError as exc:
            raise WalkerError(f"{self._where}: cannot write the run log: {exc}") from None

    def close(self) -> None:
        """Write what is pending, the MCAP summary and `metadata.yaml`; safe to call twice."""
        if self._closed:
            return
        try:
            with self._lock:
                self._closed = True
                self._out.close()
        except OSError as exc:
            raise WalkerError(f"{self._where}: cannot finish the run log: {exc}") from None

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        # Close on an exception too: what was written must stay readable.
        self.close()

    # ---- writing -----------------------------------------------------------------------------
    def _epoch_ns(self, stamp_s: float) -> int:
        """A loop stamp (s) on the log's clock: ns since 1970 (see the module docstring)."""
        ns = _stamp_ns(stamp_s)
        if self._origin_ns is None:
            with self._lock:  # the first stamp may come from either writing thread
                if self._origin_ns is None:
                    self._origin_ns = ns
                    if self._bag is not None:
                        self._bag.set_custom_data("walker.stamp_origin_ns", str(ns))
        epoch = self._wall_ns + ns - self._origin_ns
        if epoch < 0:
            raise WalkerError(f"run log: stamp {stamp_s!r} s is {(self._origin_ns - ns) / _NS} s "
                              "before the first stamp, before 1970 on the log's clock")
        return epoch

    def _write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        data = bytes(self._ts.serialize_cdr(msg, _TYPES[topic]))  # outside the lock
        with self._lock:
            self._write_locked(topic, stamp_ns, data)

    def _write_locked(self, topic: str, stamp_ns: int, data: bytes) -> None:
        if self._closed:
            raise WalkerError(f"{self._where}: run log is closed")
        channel = self._channels.get(topic)
        if channel is None:
            msgtype = _TYPES[topic]
            msgdef, _ = self._ts.generate_msgdef(msgtype, ros_version=2)
            channel = self._out.add_topic(BagTopic(
                name=topic, msgtype=msgtype, msgdef=msgdef,
                type_hash=self._ts.hash_rihs01(msgtype),
                qos=QOS_LATCHED if topic in LATCHED_TOPICS else ()))
            self._channels[topic] = channel
            self._counts[topic] = 0
        log_ns = max(stamp_ns, self._last_ns)
        self._last_ns = log_ns
        self._out.write(channel, log_ns, data)
        self._counts[topic] += 1
        if self._flush_ns is not None:
            if self._last_flush_ns is None:
                self._last_flush_ns = log_ns
            elif log_ns - self._last_flush_ns >= self._flush_ns:
                self._out.flush()
                self._last_flush_ns = log_ns

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        return self._Header(stamp=self._time(stamp_ns), frame_id=frame_id)

    def _time(self, stamp_ns: int) -> Any:
        sec, nanosec = divmod(stamp_ns, _NS)
        return self._Time(sec=sec, nanosec=nanosec)

    def _vec(self, x: float, y: float, z: float) -> Any:
        return self._Vector3(x=float(x), y=float(y), z=float(z))

    def _quat(self, yaw: float) -> Any:
        half = 0.5 * yaw
        return self._Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))

    def _wrench_msg(self, stamp_ns: int, frame: str, w: Wrench) -> Any:
        f, t = w.force_n, w.torque_nm
        return self._WrenchStamped(header=self._header(stamp_ns, frame),
                                   wrench=self._Wrench(force=self._vec(*f), torque=self._vec(*t)))

    def _odometry_msg(self, stamp_ns: int, frame: str, x: float, y: float, yaw: float,
                      v: float, omega: float) -> Any:
        pose = self._Pose(position=self._Point(x=float(x), y=float(y), z=0.0),
                          orientation=self._quat(yaw))
        twist = self._Twist(linear=self._vec(v, 0.0, 0.0), angular=self._vec(0.0, 0.0, omega))
        return self._Odometry(header=self._header(stamp_ns, frame), child_frame_id=FRAME_BASE,
                              pose=self._PoseCov(pose=pose, covariance=self._cov),
                              twist=self._TwistCov(twist=twist, covariance=self._cov))

    def _tf_msg(self, stamp_ns: int, parent: str, child: str, x: float, y: float,
                yaw: float) -> Any:
        transform = self._Transform(translation=self._vec(x, y, 0.0), rotation=self._quat(yaw))
        return self._TFMessage(transforms=[self._TransformStamped(
            header=self._header(stamp_ns, parent), child_frame_id=child, transform=transform)])

    def wrenches(self, stamp_s: float, left: Wrench, right: Wrench) -> None:
        """Both handle wrenches (sensor frames, N and N·m) at `stamp_s` (s, loop clock).

        Written to `/left_ft/wrench` and `/right_ft/wrench` with frames `left_ft`, `right_ft`.
        """
        ns = self._epoch_ns(stamp_s)
        self._write(TOPIC_LEFT_WRENCH, ns, self._wrench_msg(ns, FRAME_LEFT_FT, left))
        self._write(TOPIC_RIGHT_WRENCH, ns, self._wrench_msg(ns, FRAME_RIGHT_FT, right))

    def odometry(self, odom: Odometry) -> None:
        """Wheel odometry to `/odom` (pose x, y, yaw in frame `odom`, twist in `base_link`:
        `twist.twist.linear.x` = v in m/s, `twist.twist.angular.z` = omega in rad/s), and the
        same pose as the odom -> base_link transform to `/tf`."""
        ns = self._epoch_ns(odom.stamp_s)
        self._write(TOPIC_ODOM, ns, self._odometry_msg(ns, FRAME_ODOM, odom.x_m, odom.y_m,
                                                       odom.yaw_rad, odom.v_mps,
                                                       odom.omega_radps))
        self._write(TOPIC_TF, ns, self._tf_msg(ns, FRAME_ODOM, FRAME_BASE, odom.x_m, odom.y_m,
                                               odom.yaw_rad))
        self._odom_pose = (float(odom.x_m), float(odom.y_m), float(odom.yaw_rad))

    def ground_truth(self, stamp_s: float, pose: Pose2D, v_mps: float,
                     omega_radps: float) -> None:
        """The simulator's true pose (frame `map`) and velocity to `/ground_truth/odom`, and
        the map -> odom transform that puts the latest odometry pose on it to `/tf` (none
        before the first `odometry`)."""
        ns = self._epoch_ns(stamp_s)
        self._write(TOPIC_GROUND_TRUTH, ns, self._odometry_msg(
            ns, FRAME_MAP, pose.x_m, pose.y_m, pose.yaw_rad, v_mps, omega_radps))
        if self._odom_pose is not None:
            # T_map_odom = T_map_base * inverse(T_odom_base), in the plane.
            ox, oy, oyaw = self._odom_pose
            yaw = pose.yaw_rad - oyaw
            c, s = math.cos(yaw), math.sin(yaw)
            x = pose.x_m - (c * ox - s * oy)
            y = pose.y_m - (s * ox + c * oy)
            self._write(TOPIC_TF, ns, self._tf_msg(ns, FRAME_MAP, FRAME_ODOM, x, y,
                                                   math.atan2(math.sin(yaw), math.cos(yaw))))

    def scan(self, scan: LaserScan) -> None:
        """A lidar scan to `/scan` (frame `laser`; ranges and intensities as float32, inf and
        NaN kept)."""
        ns = self._epoch_ns(scan.stamp_s)
        intensities = (self._no_intensities if scan.intensities is None
                       else np.asarray(scan.intensities, dtype=np.float32))
        msg = self._LaserScan(
            header=self._header(ns, FRAME_LASER),
            angle_min=float(scan.angle_min), angle_max=float(scan.angle_max),
            angle_increment=float(scan.angle_increment), time_increment=0.0, scan_time=0.0,
            range_min=float(scan.range_min), range_max=float(scan.range_max),
            ranges=np.asarray(scan.ranges, dtype=np.float32), intensities=intensities)
        self._write(TOPIC_SCAN, ns, msg)

    def command(self, stamp_s: float, cmd: Command) -> None:
        """The velocity command sent to the base to `/cmd_vel` (`linear.x` m/s, `angular.z`
        rad/s); a Twist has no header, so `stamp_s` is its bag time."""
        ns = self._epoch_ns(stamp_s)
        self._write(TOPIC_CMD_VEL, ns, self._Twist(linear=self._vec(cmd.u_mps, 0.0, 0.0),
                                                   angular=self._vec(0.0, 0.0,
                                                                     cmd.omega_radps)))

    def setup(self, stamp_s: float, setup: dict[str, Any]) -> None:
        """What the run was set up with, to the latched `/walker/setup` (one JSON object: the
        configuration, the controller, the loop's safety rules; SPEC 17.1)."""
        text = json.dumps(setup, separators=(",", ":"), allow_nan=False)
        self._write(TOPIC_SETUP, self._epoch_ns(stamp_s), self._String(data=text))

    def tare(self, stamp_s: float, left: list[Wrench], right: list[Wrench]) -> None:
        """The frames the tare used, to `/walker/tare`: `{"left": [...], "right": [...]}`, each
        frame a `wrench_row` (exact: JSON keeps every float64 digit)."""
        text = json.dumps({"left": [wrench_row(w) for w in left],
                           "right": [wrench_row(w) for w in right]},
                          separators=(",", ":"), allow_nan=False)
        self._write(TOPIC_TARE, self._epoch_ns(stamp_s), self._String(data=text))

    def record(self, rec: ControllerRecord, extra: dict[str, Any] | None = None) -> None:
        """One controller step to `/walker/record` (compact JSON, see `record_json`) and its
        state name to `/walker/state`, both at the record's stamp."""
        ns = self._epoch_ns(rec.stamp_s)
        text = json.dumps(record_json(rec, extra), separators=(",", ":"), allow_nan=False)
        self._write(TOPIC_RECORD, ns, self._String(data=text))
        self._write(TOPIC_STATE, ns, self._String(data=rec.state))

    def map(self, grid: GridMap, stamp_s: float | None = None) -> None:
        """A static map to the latched `/map` (`nav_msgs/OccupancyGrid`, frame `map`).

        Cells row-major from cell (0, 0) at `grid.origin` (row 0 the lowest y): 100 occupied,
        -1 unknown, 0 free; `info.map_load_time` is the header stamp.

        Args:
            grid: the map (`walker.world.maps.OccupancyMap` or anything with its fields).
            stamp_s: its stamp in the loop's clock, s; None: the latest bag time (the start
                of the log, `wall_start_s`, when nothing was written yet).
        """
        occupied = np.asarray(grid.occupied, dtype=bool)
        unknown = np.asarray(grid.unknown, dtype=bool)
        if occupied.ndim != 2 or unknown.shape != occupied.shape:
            raise WalkerError(f"run log: a map needs 2-D occupied and unknown arrays of one "
                              f"shape, got {occupied.shape} and {unknown.shape}")
        if stamp_s is not None:
            ns = self._epoch_ns(stamp_s)
        else:
            ns = self._last_ns if self._counts else self._wall_ns
        cells = np.where(occupied, 100, np.where(unknown, -1, 0)).astype(np.int8).ravel()
        origin = grid.origin
        info = self._MapMetaData(
            map_load_time=self._time(ns), resolution=float(grid.resolution_m),
            width=int(occupied.shape[1]), height=int(occupied.shape[0]),
            origin=self._Pose(position=self._Point(x=float(origin.x_m), y=float(origin.y_m),
                                                   z=0.0),
                              orientation=self._quat(origin.yaw_rad)))
        self._write(TOPIC_MAP, ns, self._OccupancyGrid(header=self._header(ns, FRAME_MAP),
                                                       info=info, data=cells))

    def people(self, stamp_s: float, xy: NDArray[np.float64], radius_m: float,
               height_m: float) -> None:
        """The simulator's people to `/people/markers`: one CYLINDER marker per person (frame
        `map`, namespace `people`, id = the person's index, standing on the floor), replaced
        at the next call (no lifetime)."""
        ns = self._epoch_ns(stamp_s)
        T = self._ts.types
        Marker, ColorRGBA = T["visualization_msgs/msg/Marker"], T["std_msgs/msg/ColorRGBA"]
        header = self._header(ns, FRAME_MAP)
        markers = [self._marker(
            header, "people", i, Marker.CYLINDER, Marker.ADD,
            self._Pose(position=self._Point(x=float(x), y=float(y), z=height_m / 2),
                       orientation=self._quat(0.0)),
            self._vec(2 * radius_m, 2 * radius_m, height_m),
            ColorRGBA(r=0.2, g=0.45, b=0.75, a=0.8))
            for i, (x, y) in enumerate(np.asarray(xy, dtype=np.float64).reshape(-1, 2))]
        self._write(TOPIC_PEOPLE, ns, T[MARKER_ARRAY](markers=markers))

    def paths(self, rec: ControllerRecord) -> None:
        """The latest plan of a record to `/walker/paths` (frame `base_link`, at the record's
        stamp): a DELETEALL marker that clears the previous plan, then one LINE_STRIP per
        path of `walker.io.plan_markers.plan_strips` (namespaces `level0`, `level1`, `tight`,
        `selected`; `scale.x` is the line width)."""
        ns = self._epoch_ns(rec.stamp_s)
        T = self._ts.types
        Marker = T["visualization_msgs/msg/Marker"]
        header = self._header(ns, FRAME_BASE)
        clear = self._marker(header, "", 0, Marker.LINE_STRIP, Marker.DELETEALL,
                             self._Pose(position=self._Point(x=0.0, y=0.0, z=0.0),
                                        orientation=self._quat(0.0)),
                             self._vec(0.0, 0.0, 0.0),
                             T["std_msgs/msg/ColorRGBA"](r=0.0, g=0.0, b=0.0, a=0.0))
        markers = [clear, *(self._line_strip(header, strip) for strip in plan_strips(rec))]
        self._write(TOPIC_PATHS, ns, T[MARKER_ARRAY](markers=markers))

    def _line_strip(self, header: Any, strip: PathStrip) -> Any:
        T = self._ts.types
        Marker = T["visualization_msgs/msg/Marker"]
        r, g, b, a = (float(c) for c in strip.rgba)
        return self._marker(
            header, strip.namespace, strip.index, Marker.LINE_STRIP, Marker.ADD,
            self._Pose(position=self._Point(x=0.0, y=0.0, z=0.0), orientation=self._quat(0.0)),
            self._vec(strip.width_m, 0.0, 0.0), T["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a),
            points=[self._Point(x=float(x), y=float(y), z=0.0) for x, y in strip.points])

    def _marker(self, header: Any, namespace: str, index: int, kind: int, action: int,
                pose: Any, scale: Any, color: Any, points: list[Any] | None = None) -> Any:
        """A `visualization_msgs/Marker` with the given fields and every other one empty (no
        lifetime: a marker stays until replaced or deleted)."""
        T = self._ts.types
        no_bytes = np.zeros(0, dtype=np.uint8)
        return T["visualization_msgs/msg/Marker"](
            header=header, ns=namespace, id=index, type=kind, action=action, pose=pose,
            scale=scale, color=color,
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False, points=points if points is not None else [], colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](header=self._header(0, ""), format="",
                                                         data=no_bytes),
            uv_coordinates=[], text="", mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=no_bytes),
            mesh_use_embedded_materials=False)
