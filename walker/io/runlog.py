"""Run log: everything a control run saw and decided, as a ROS 2 bag in MCAP storage (SPEC 1).

One `RunLog` is one ROS 2 bag folder (`metadata.yaml` + `<folder>.mcap`), written with the
pure-Python `rosbags` package (optional: `pip install 'walker[ros]'`, imported when a log is
opened). The topics are those of CONTRACTS.md "Recordings", so `walker identify`
(`walker.learn.recordings.load_recordings`), `ros2 bag play` and Foxglove read a run log as
they read a demonstration:

    topic                 type                              from
    /left_ft/wrench       geometry_msgs/msg/WrenchStamped   `wrenches` (left handle)
    /right_ft/wrench      geometry_msgs/msg/WrenchStamped   `wrenches` (right handle)
    /odom                 nav_msgs/msg/Odometry             `odometry` (wheel encoders)
    /scan                 sensor_msgs/msg/LaserScan         `scan` (float32 ranges)
    /cmd_vel              geometry_msgs/msg/Twist           `command`
    /ground_truth/odom    nav_msgs/msg/Odometry             `ground_truth` (simulator only)
    /walker/record        std_msgs/msg/String               `record`: one compact JSON object
    /walker/state         std_msgs/msg/String               `record`: the state name

Times: a message's header stamp is the stamp it was given (seconds, in whatever clock the caller
runs: `time.monotonic()` on the robot, simulated time in the simulator). Its bag (log) time is
the same stamp in nanoseconds, except that bag time never goes backwards: a message stamped
before one already written (a lidar scan carries the time it was measured, and is logged after
newer F/T frames) gets the bag time of the latest message. Messages are written in call order,
so even a log without its index reads back in order.

What survives an interruption. `rosbags` writes the MCAP summary (index, statistics) and
`metadata.yaml` in `close()`; the context manager closes on every exit, an exception included
(rosbags' own writer would abort and leave no `metadata.yaml`), and the CLI turns Ctrl-C and
SIGTERM into a normal close. Between closes, messages collect in an MCAP chunk in memory;
`flush_interval_s` (1 s of bag time by default) closes the chunk and hands it to the operating
system, so if the process is killed outright (SIGKILL, or the loop's device-side watchdog case) the
folder keeps an `.mcap` file that ends after the last flushed chunk, with no summary, no footer
and no `metadata.yaml`. `recover_run_log(folder)` turns it back into a complete bag: it cuts the
file after its last complete record, closes it with an MCAP footer (no index), reads it back in
order and rewrites the folder through the normal writer.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.core.record import Cluster, ControllerRecord
from walker.errors import WalkerError
from walker.io.ros_types import LASER_SCAN, ODOMETRY, STRING, TWIST, WRENCH_STAMPED
from walker.optional import optional_import

TOPIC_LEFT_WRENCH = "/left_ft/wrench"
TOPIC_RIGHT_WRENCH = "/right_ft/wrench"
TOPIC_ODOM = "/odom"
TOPIC_SCAN = "/scan"
TOPIC_CMD_VEL = "/cmd_vel"
TOPIC_GROUND_TRUTH = "/ground_truth/odom"
TOPIC_RECORD = "/walker/record"
TOPIC_STATE = "/walker/state"

TOPICS: dict[str, str] = {
    TOPIC_LEFT_WRENCH: WRENCH_STAMPED,
    TOPIC_RIGHT_WRENCH: WRENCH_STAMPED,
    TOPIC_ODOM: ODOMETRY,
    TOPIC_SCAN: LASER_SCAN,
    TOPIC_CMD_VEL: TWIST,
    TOPIC_GROUND_TRUTH: ODOMETRY,
    TOPIC_RECORD: STRING,
    TOPIC_STATE: STRING,
}
"""Every topic a run log may hold, with its message type."""

FRAME_LEFT_FT = "left_ft"
FRAME_RIGHT_FT = "right_ft"
FRAME_ODOM = "odom"
FRAME_MAP = "map"
FRAME_BASE = "base_link"
FRAME_LASER = "laser"

_NS = 1_000_000_000


def _stamp_ns(stamp_s: float) -> int:
    if not (isinstance(stamp_s, (int, float)) and math.isfinite(stamp_s) and stamp_s >= 0):
        raise WalkerError(f"run log: stamps must be finite seconds >= 0, got {stamp_s!r}")
    return int(round(stamp_s * _NS))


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


def _import_rosbags() -> tuple[Any, Any, Any, Any]:
    # rosbags is optional: the controller, the simulator and the drivers run without it.
    rosbag2, typesys = (
        optional_import(module, package="rosbags", needed_for="writing a run log", extra="ros")
        for module in ("rosbags.rosbag2", "rosbags.typesys"))
    return (rosbag2.Writer, rosbag2.WriterError, rosbag2.StoragePlugin,
            typesys.get_typestore(typesys.Stores.ROS2_HUMBLE))


def _is_bag_folder(path: Path) -> bool:
    """True for an empty folder or one holding only what a ROS 2 bag writer leaves."""
    for child in path.iterdir():
        if child.is_dir():
            return False
        if child.name not in ("metadata.yaml", "metadata.yaml.tmp") and \
                child.suffix not in (".mcap", ".db3", ".zstd"):
            return False
    return True


_MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER = 0x02
_OP_DATA_END = 0x0F


def _complete_records_end(data: bytes) -> int:
    """Offset just after the last complete top-level MCAP record (opcode u8, length u64)."""
    pos = len(_MCAP_MAGIC)
    while pos + 9 <= len(data):
        length = int.from_bytes(data[pos + 1 : pos + 9], "little")
        end = pos + 9 + length
        if end > len(data):
            break
        pos = end
    return pos


def recover_run_log(directory: str | Path) -> Path:
    """Make a run log whose writer never closed (a killed process) readable again.

    The MCAP file is cut after its last complete record and closed with a data-end record and
    a footer without summary (MCAP allows an unindexed file); its messages are read back in
    order and written again through the normal writer, which adds the index and
    `metadata.yaml`. Only what was flushed before the kill is there (`flush_interval_s`). The
    original folder is replaced only once the new one is complete.

    Args:
        directory: the run log folder.

    Returns:
        The folder, now a complete bag.

    Raises:
        WalkerError: rosbags is missing, the folder is not an unfinished run log, or its file
            is damaged beyond the last complete record.
    """
    folder = Path(directory)
    Writer, WriterError, plugin, ts = _import_rosbags()
    from rosbags.highlevel import AnyReader

    mcaps = sorted(folder.glob("*.mcap")) if folder.is_dir() else []
    if (folder / "metadata.yaml").is_file():
        return folder  # closed normally: nothing to do
    if len(mcaps) != 1:
        raise WalkerError(f"{folder}: not an unfinished run log (expected one .mcap file and "
                          "no metadata.yaml)")
    data = mcaps[0].read_bytes()
    if not data.startswith(_MCAP_MAGIC):
        raise WalkerError(f"{mcaps[0]}: not an MCAP file")
    end = _complete_records_end(data)
    footer = (bytes([_OP_DATA_END]) + (4).to_bytes(8, "little") + bytes(4)
              + bytes([_OP_FOOTER]) + (20).to_bytes(8, "little") + bytes(20) + _MCAP_MAGIC)
    work = folder.parent / f".{folder.name}.recovering"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    try:
        raw = work / "raw.mcap"
        raw.write_bytes(data[:end] + footer)
        rebuilt = work / folder.name
        with AnyReader([raw]) as reader, Writer(rebuilt, version=9,
                                                storage_plugin=plugin.MCAP) as writer:
            conns = {}
            for conn in reader.connections:
                if conn.topic not in conns:
                    conns[conn.topic] = writer.add_connection(conn.topic, conn.msgtype,
                                                              typestore=ts)
            for conn, t_ns, payload in reader.messages():
                writer.write(conns[conn.topic], t_ns, payload)
        shutil.rmtree(folder)
        rebuilt.rename(folder)
    except (WriterError, OSError, ValueError, KeyError) as exc:
        raise WalkerError(f"{folder}: cannot recover the run log: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - rosbags reader errors have no common base
        if type(exc).__module__.startswith("rosbags"):
            raise WalkerError(f"{folder}: cannot recover the run log: {exc}") from None
        raise
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return folder


class RunLog:
    """Writer of one run log (a ROS 2 bag folder, MCAP storage); see the module docstring.

    Args:
        directory: the bag folder to create (its parents are created too).
        overwrite: replace an existing folder, which must be a bag folder (or empty); any other
            existing path is refused so that a typo cannot delete unrelated files.
        flush_interval_s: bag time between flushes of the pending chunk to the file, s; None
            flushes only at `close()`.

    Raises:
        WalkerError: rosbags is missing, the folder exists (without `overwrite`), or it cannot
            be created.

    Example:
        >>> with RunLog("runs/today") as log:  # doctest: +SKIP
        ...     log.wrenches(t, left, right)
        ...     log.record(controller.step(left, right, scan, odom, dt))
    """

    def __init__(self, directory: str | Path, *, overwrite: bool = False,
                 flush_interval_s: float | None = 1.0) -> None:
        self.path = Path(directory)
        Writer, self._writer_error, plugin, self._ts = _import_rosbags()
        if flush_interval_s is not None and not (math.isfinite(flush_interval_s)
                                                 and flush_interval_s > 0):
            raise WalkerError(f"run log: flush_interval_s must be > 0 or None, "
                              f"got {flush_interval_s!r}")
        if self.path.exists() or self.path.is_symlink():
            if not overwrite:
                raise WalkerError(f"{self.path}: already exists; choose another log folder or "
                                  "allow overwriting it")
            if not self.path.is_dir() or not _is_bag_folder(self.path):
                raise WalkerError(f"{self.path}: exists and is not a bag folder; refusing to "
                                  "overwrite it")
            shutil.rmtree(self.path)
        self._writer = Writer(self.path, version=9, storage_plugin=plugin.MCAP)
        try:
            self._writer.open()
        except (self._writer_error, OSError) as exc:
            raise WalkerError(f"{self.path}: cannot create the run log: {exc}") from None
        self._flush_ns = None if flush_interval_s is None else int(flush_interval_s * _NS)
        self._last_flush_ns: int | None = None
        self._connections: dict[str, Any] = {}
        self._counts: dict[str, int] = {}
        self._last_ns = 0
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
        # Unknown covariance (all zeros): shared, never mutated.
        self._cov = np.zeros(36, dtype=np.float64)
        self._no_intensities = np.zeros(0, dtype=np.float32)
        self._warm_up()

    def _warm_up(self) -> None:
        """Serialise one message of each type now: rosbags generates its serialisers on first
        use (tens of ms), which must not happen in the middle of a real-time run."""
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
        }
        for msgtype, msg in samples.items():
            self._ts.serialize_cdr(msg, msgtype)

    # ---- lifecycle ---------------------------------------------------------------------------
    @property
    def mcap_path(self) -> Path:
        """The MCAP storage file inside the bag folder."""
        return self.path / f"{self.path.name}.mcap"

    @property
    def closed(self) -> bool:
        return self._closed

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self._counts)

    def flush(self) -> None:
        """Hand the messages written so far to the operating system (see the module docstring).

        Uses the rosbags MCAP writer's chunk handling; with a rosbags version that lacks it,
        the messages stay buffered until `close()`.
        """
        storage = getattr(self._writer, "storage", None)
        chunk = getattr(storage, "chunk", None)
        close_chunk = getattr(storage, "close_chunk", None)
        if chunk is None or close_chunk is None:
            return
        if getattr(chunk, "msgs", None):
            close_chunk()
        bio = getattr(storage, "bio", None)
        if bio is not None:
            bio.flush()

    def close(self) -> None:
        """Write the MCAP summary and `metadata.yaml`; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        except (self._writer_error, OSError) as exc:
            raise WalkerError(f"{self.path}: cannot finish the run log: {exc}") from None

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        # Close (not abort) on an exception too: what was written must stay readable.
        self.close()

    # ---- writing -----------------------------------------------------------------------------
    def _write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        if self._closed:
            raise WalkerError(f"{self.path}: run log is closed")
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, TOPICS[topic], typestore=self._ts)
            self._connections[topic] = conn
            self._counts[topic] = 0
        log_ns = max(stamp_ns, self._last_ns)
        self._last_ns = log_ns
        self._writer.write(conn, log_ns, self._ts.serialize_cdr(msg, TOPICS[topic]))
        self._counts[topic] += 1
        if self._flush_ns is not None:
            if self._last_flush_ns is None:
                self._last_flush_ns = log_ns
            elif log_ns - self._last_flush_ns >= self._flush_ns:
                self.flush()
                self._last_flush_ns = log_ns

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        sec, nanosec = divmod(stamp_ns, _NS)
        return self._Header(stamp=self._Time(sec=sec, nanosec=nanosec), frame_id=frame_id)

    def _vec(self, x: float, y: float, z: float) -> Any:
        return self._Vector3(x=float(x), y=float(y), z=float(z))

    def _wrench_msg(self, stamp_ns: int, frame: str, w: Wrench) -> Any:
        f, t = w.force_n, w.torque_nm
        return self._WrenchStamped(header=self._header(stamp_ns, frame),
                                   wrench=self._Wrench(force=self._vec(*f), torque=self._vec(*t)))

    def _odometry_msg(self, stamp_ns: int, frame: str, x: float, y: float, yaw: float,
                      v: float, omega: float) -> Any:
        half = 0.5 * yaw
        pose = self._Pose(position=self._Point(x=float(x), y=float(y), z=0.0),
                          orientation=self._Quaternion(x=0.0, y=0.0, z=math.sin(half),
                                                       w=math.cos(half)))
        twist = self._Twist(linear=self._vec(v, 0.0, 0.0), angular=self._vec(0.0, 0.0, omega))
        return self._Odometry(header=self._header(stamp_ns, frame), child_frame_id=FRAME_BASE,
                              pose=self._PoseCov(pose=pose, covariance=self._cov),
                              twist=self._TwistCov(twist=twist, covariance=self._cov))

    def wrenches(self, stamp_s: float, left: Wrench, right: Wrench) -> None:
        """Both handle wrenches (sensor frames, N and N·m) at `stamp_s` (s).

        Written to `/left_ft/wrench` and `/right_ft/wrench` with header stamp `stamp_s` and
        frames `left_ft`, `right_ft`.
        """
        ns = _stamp_ns(stamp_s)
        self._write(TOPIC_LEFT_WRENCH, ns, self._wrench_msg(ns, FRAME_LEFT_FT, left))
        self._write(TOPIC_RIGHT_WRENCH, ns, self._wrench_msg(ns, FRAME_RIGHT_FT, right))

    def odometry(self, odom: Odometry) -> None:
        """Wheel odometry to `/odom`: pose (x, y, yaw) in frame `odom`, twist in `base_link`
        (`twist.twist.linear.x` = v in m/s, `twist.twist.angular.z` = omega in rad/s)."""
        ns = _stamp_ns(odom.stamp_s)
        self._write(TOPIC_ODOM, ns, self._odometry_msg(ns, FRAME_ODOM, odom.x_m, odom.y_m,
                                                       odom.yaw_rad, odom.v_mps,
                                                       odom.omega_radps))

    def ground_truth(self, stamp_s: float, pose: Pose2D, v_mps: float,
                     omega_radps: float) -> None:
        """The simulator's true pose (frame `map`) and velocity to `/ground_truth/odom`."""
        ns = _stamp_ns(stamp_s)
        self._write(TOPIC_GROUND_TRUTH, ns, self._odometry_msg(
            ns, FRAME_MAP, pose.x_m, pose.y_m, pose.yaw_rad, v_mps, omega_radps))

    def scan(self, scan: LaserScan) -> None:
        """A lidar scan to `/scan` (frame `laser`; ranges and intensities as float32, inf and
        NaN kept)."""
        ns = _stamp_ns(scan.stamp_s)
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
        ns = _stamp_ns(stamp_s)
        self._write(TOPIC_CMD_VEL, ns, self._Twist(linear=self._vec(cmd.u_mps, 0.0, 0.0),
                                                   angular=self._vec(0.0, 0.0,
                                                                     cmd.omega_radps)))

    def record(self, rec: ControllerRecord, extra: dict[str, Any] | None = None) -> None:
        """One controller step to `/walker/record` (compact JSON, see `record_json`) and its
        state name to `/walker/state`, both at the record's stamp."""
        ns = _stamp_ns(rec.stamp_s)
        text = json.dumps(record_json(rec, extra), separators=(",", ":"), allow_nan=False)
        self._write(TOPIC_RECORD, ns, self._String(data=text))
        self._write(TOPIC_STATE, ns, self._String(data=rec.state))
