"""Demonstration recordings: CSV files and ROS bags, with their movement labels (SPEC 4).

Identification (SPEC 4, thesis 3.4 and 5.3, equations T-13..T-19) learns the admittance
parameters from demonstrations of the unmotorised rollator: the push force of each handle sensor
and the encoder velocity, 100 Hz. This module turns the files of CONTRACTS.md "Recordings" into
`Recording` objects and refuses, with a message naming the file and the problem, anything that
would make the fit meaningless (a missing column or topic, NaN, infinite or physically impossible
samples, time that does not strictly increase or is not in seconds, a recording too short for the
smoothing window, an unknown movement).

Time base. Recordings are 100 Hz (SPEC 4), so the median sample period must lie within
`SAMPLE_PERIOD_RANGE_S`, 0.1 ms to 0.1 s: a hundred times faster to ten times slower than
0.01 s, which every sensor walker meets passes (10 Hz odometry to kHz force sensors), while time
written in milliseconds, microseconds or nanoseconds (a period a thousand times too long or more)
is refused, naming the period found and the likely unit. The median ignores a few long steps, so a
recording with gaps (logging paused) passes here; the identification splits it at the gaps
(`walker.learn.identification`).

Plausible values. A push force beyond 10 kN, a speed beyond 20 m/s or a yaw rate beyond
50 rad/s (`PLAUSIBLE_LIMITS`) cannot come from a pushed rollator; such a sample (a corrupt cell,
a sensor glitch, 1e300) is refused by file, line and column before it can overflow the fit.

Formats:

- CSV, one file per demonstration: required columns `t, left_fz, right_fz, v, omega`; any other
  column is kept in `Recording.extras` (numbers as float arrays, text such as `state` as strings).
  A UTF-8 byte-order mark (Excel's "CSV UTF-8") is accepted.
- ROS 1 `.bag` files, ROS 2 bag folders (`.db3` or `.mcap` storage with `metadata.yaml`) and bare
  `.db3` / `.mcap` files without it, read with `rosbags` >= 0.11 (optional:
  `pip install walker[ros]`). Only the topics walker needs are decoded, with the standard ROS 2
  definitions of their three types (the same in every ROS 2 distribution), so other topics
  (service events of `ros2 bag record --all-services`, custom types) never matter. Forces come from
  `geometry_msgs/msg/WrenchStamped` (`wrench.force.z`), velocity from `nav_msgs/msg/Odometry`
  (`twist.twist.linear.x`, `twist.twist.angular.z`) or from a `sensor_msgs/msg/JointState` of the
  two driven wheels. Header stamps are the time; streams at different rates are aligned on one of
  them (the velocity stream by default) by linear interpolation, over the interval all cover.

Labels come from a `manifest.yaml` beside the files (a list of `{file, movement, speed}`), else
from the name `<movement>_<speed>_<n>.<ext>`.
"""

from __future__ import annotations

import csv
import math
import re
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from walker.core.kinematics import DiffDrive
from walker.errors import ConfigError, RecordingError
from walker.io.bags import open_bag
from walker.io.ros_types import JOINT_STATE, ODOMETRY, WRENCH_STAMPED
from walker.io.runlog import TOPIC_LEFT_WRENCH, TOPIC_ODOM, TOPIC_RIGHT_WRENCH

MOVEMENTS: tuple[str, ...] = (
    "forward", "backward", "back_forth", "turn360_left", "turn360_right", "left_right",
    "l_curve_left", "l_curve_right", "s_curve_left", "s_curve_right",
)
"""Movement labels of CONTRACTS.md, in the thesis' order (5.3)."""

SPEEDS: tuple[str, ...] = ("slow", "medium", "fast")
"""Speed labels of CONTRACTS.md."""

REQUIRED_COLUMNS: tuple[str, ...] = ("t", "left_fz", "right_fz", "v", "omega")
"""CSV columns every recording must have: s, N, N, m/s, rad/s."""

MANIFEST_NAME = "manifest.yaml"

EXPECTED_SAMPLE_PERIOD_S = 0.01
"""Recordings are 100 Hz (SPEC 4)."""

SAMPLE_PERIOD_RANGE_S: tuple[float, float] = (1e-4, 0.1)
"""Accepted median sample period, s: 100x faster to 10x slower than 100 Hz (module docstring)."""

PLAUSIBLE_LIMITS: dict[str, tuple[float, str, str]] = {
    "t": (1e10, "s", "time"),
    "left_fz": (1e4, "N", "push force"),
    "right_fz": (1e4, "N", "push force"),
    "v": (20.0, "m/s", "speed"),
    "omega": (50.0, "rad/s", "yaw rate"),
}
"""Largest magnitude (unit, what) a sample of each required column can have. Far beyond any
pushed rollator (a person pushes below 1 kN and walks below 2 m/s; 1e10 s still holds Unix
times), so only corrupt data is refused, and the fit can never overflow."""

_ROS2_STORAGE_SUFFIXES = (".db3", ".mcap")
_NAME_PATTERN = re.compile(
    rf"^(?P<movement>{'|'.join(MOVEMENTS)})_(?P<speed>{'|'.join(SPEEDS)})_(?P<n>\d+)$"
)

Format = Literal["csv", "ros1", "ros2"]


def _bad(path: Path | str, problem: str) -> RecordingError:
    """A RecordingError "PATH: problem" that also keeps both parts for skip lists."""
    err = RecordingError(f"{path}: {problem}")
    err.path = Path(path)  # type: ignore[attr-defined]
    err.problem = problem  # type: ignore[attr-defined]
    return err


def _problem(err: RecordingError) -> str:
    return str(getattr(err, "problem", err))


@dataclass(frozen=True, eq=False)
class Recording:
    """One demonstration: handle push forces and robot velocity on one time base.

    Attributes:
        path: the file (or ROS 2 bag folder) it was read from.
        movement: one of `MOVEMENTS`.
        speed: one of `SPEEDS`.
        t: sample times, s, shape (n,), strictly increasing, median period within
            `SAMPLE_PERIOD_RANGE_S` (gaps are allowed). CSV times are kept as written; bag
            times are seconds from the first aligned sample.
        left_fz, right_fz: push force of the left and right handle sensor, N, shape (n,), as
            measured (the static bias is removed by the identification, not here).
        v: forward speed from the encoders, m/s, shape (n,).
        omega: yaw rate from the encoders, rad/s, shape (n,), positive turns left.
        extras: any further columns by name, each shape (n,) (float, or str for text columns).
    """

    path: Path
    movement: str
    speed: str
    t: NDArray[np.float64] = field(repr=False)
    left_fz: NDArray[np.float64] = field(repr=False)
    right_fz: NDArray[np.float64] = field(repr=False)
    v: NDArray[np.float64] = field(repr=False)
    omega: NDArray[np.float64] = field(repr=False)
    extras: Mapping[str, NDArray[Any]] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        if self.movement not in MOVEMENTS:
            raise _bad(self.path, f"unknown movement {self.movement!r}; expected one of "
                       f"{', '.join(MOVEMENTS)}")
        if self.speed not in SPEEDS:
            raise _bad(self.path, f"unknown speed {self.speed!r}; expected one of "
                       f"{', '.join(SPEEDS)}")
        columns = {}
        for name in REQUIRED_COLUMNS:
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.flags.writeable = False
            columns[name] = arr
            object.__setattr__(self, name, arr)
        check_samples(self.path, columns)
        n = columns["t"].size
        extras = {}
        for name, values in self.extras.items():
            arr = np.asarray(values)
            if arr.shape != (n,):
                raise _bad(self.path, f"extra column {name!r} has shape {arr.shape}, "
                           f"expected ({n},)")
            extras[name] = arr
        object.__setattr__(self, "extras", MappingProxyType(extras))

    @property
    def n_samples(self) -> int:
        return int(self.t.size)

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def dt_s(self) -> float:
        """Median sample period, s."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else math.nan


def check_samples(
    path: Path | str,
    columns: Mapping[str, NDArray[np.float64]],
    *,
    line_numbers: NDArray[np.int64] | None = None,
    what: str = "column",
    min_samples: int = 1,
) -> None:
    """Refuse series that cannot be identified from: NaN/inf, non-increasing time, too short.

    Args:
        path: file named in the messages.
        columns: equal-length 1-D arrays by name; must contain `t` (s).
        line_numbers: file line of each sample (CSV), so messages can point at it; without it
            messages give the sample index.
        what: how a series is called in messages ("column", "topic").
        min_samples: fewest samples accepted (the smoothing window).

    Raises:
        RecordingError: naming the file, the series and the sample.
    """
    t = columns["t"]
    n = t.size
    for name, arr in columns.items():
        if arr.shape != (n,):
            raise _bad(path, f"{what} {name!r} has {arr.size} samples, t has {n}")

    def at(i: int, name: str) -> str:
        where = f"line {int(line_numbers[i])}" if line_numbers is not None else f"sample {i}"
        return where if name == "t" or not math.isfinite(t[i]) else f"{where} (t={t[i]:.6g} s)"

    for name, arr in columns.items():
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            more = f" and {bad.size - 1} more" if bad.size > 1 else ""
            raise _bad(path, f"{what} {name!r} has a non-finite value ({arr[i]}) at "
                       f"{at(i, name)}{more}")
    for name, arr in columns.items():
        if name == "t" or name not in PLAUSIBLE_LIMITS:
            continue  # time is judged by its steps below, then by its size
        i = _first_implausible(name, arr)
        if i is not None:
            raise _bad(path, f"{what} {name!r} is {arr[i]:.6g} at {at(i, name)}; "
                       f"{_limit_text(name)}")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = int(bad[0])
        kind = "repeats" if step[i] == 0 else "goes backwards"
        raise _bad(path, f"time {kind} at {at(i + 1, 't')}: t={float(t[i])!r} s then "
                   f"t={float(t[i + 1])!r} s "
                   f"(index {i} to {i + 1}); time must strictly increase")
    if n < max(min_samples, 2):
        raise _bad(path, f"{n} samples is too short for the filter window of "
                   f"{max(min_samples, 2)} samples")
    check_time_base(path, t, what=what)
    i = _first_implausible("t", t)
    if i is not None:
        raise _bad(path, f"{what} 't' is {t[i]:.6g} at {at(i, 't')}; {_limit_text('t')}")


def check_time_base(path: Path | str, t: NDArray[np.float64], *, what: str = "column") -> None:
    """Refuse a time base that is not seconds at a sensor rate (module docstring, "Time base").

    Args:
        path: file named in the message.
        t: strictly increasing sample times, shape (n,), n >= 2.
        what: how a series is called in the message.

    Raises:
        RecordingError: the median sample period is outside `SAMPLE_PERIOD_RANGE_S`.
    """
    period = float(np.median(np.diff(t)))
    low, high = SAMPLE_PERIOD_RANGE_S
    slack = 1e-6  # periods from decimal stamps are off by rounding: 10 Hz may be 0.1000000001
    if low * (1 - slack) <= period <= high * (1 + slack):
        return
    raise _bad(path, f"{what} 't' has a median sample period of {period:.6g}{_unit_guess(period)} "
               f"where {EXPECTED_SAMPLE_PERIOD_S:g} s (100 Hz) is expected; time must be in "
               f"seconds, with a period between {low:g} and {high:g} s")


def _unit_guess(period: float) -> str:
    """The likely unit, as " (ms?)", of a period that is 100 Hz in a unit smaller than s."""
    for unit, factor in (("ms", 1e3), ("us", 1e6), ("ns", 1e9)):
        if 0.1 <= period / (EXPECTED_SAMPLE_PERIOD_S * factor) <= 10:
            return f" ({unit}?)"
    return ""


def _first_implausible(name: str, arr: NDArray[np.float64]) -> int | None:
    """Index of the first sample beyond `PLAUSIBLE_LIMITS[name]`, or None."""
    bad = np.flatnonzero(np.abs(arr) > PLAUSIBLE_LIMITS[name][0])
    return int(bad[0]) if bad.size else None


def _limit_text(name: str) -> str:
    limit, unit, kind = PLAUSIBLE_LIMITS[name]
    return f"expected a {kind} within +-{limit:g} {unit}"


# ---------------------------------------------------------------------------------------------
# Labels


@dataclass(frozen=True)
class ManifestEntry:
    """One labelled file of a `manifest.yaml`."""

    file: str
    movement: str
    speed: str


def read_manifest(path: Path) -> dict[Path, ManifestEntry]:
    """Read a `manifest.yaml` (list of `{file, movement, speed}`), keyed by resolved file path.

    Labels are not checked here, so that one wrong entry only affects its own file.

    Raises:
        RecordingError: the manifest is unreadable or not a list of such mappings.
    """
    from walker.core.config import read_yaml

    try:
        data = read_yaml(path)
    except ConfigError as exc:
        raise _bad(path, str(exc).removeprefix(f"{path}: ")) from None
    if data is None:
        return {}
    if not isinstance(data, list):
        raise _bad(path, f"expected a list of {{file, movement, speed}}, got {type(data).__name__}")
    entries: dict[Path, ManifestEntry] = {}
    for i, item in enumerate(data):
        if not isinstance(item, dict):
            raise _bad(path, f"entry {i + 1}: expected a mapping {{file, movement, speed}}, "
                       f"got {item!r}")
        missing = [k for k in ("file", "movement", "speed") if k not in item]
        if missing:
            raise _bad(path, f"entry {i + 1}: missing key(s) {', '.join(missing)} (has "
                       f"{', '.join(map(str, item)) or 'nothing'})")
        entry = ManifestEntry(str(item["file"]), str(item["movement"]), str(item["speed"]))
        entries[(path.parent / entry.file).resolve()] = entry
    return entries


def label_from_name(path: Path) -> tuple[str, str] | None:
    """(movement, speed) from a name `<movement>_<speed>_<n>[.ext]`, or None.

    A ROS 2 storage file named as `ros2 bag record` names it, `<bag>_<k>.mcap` inside the
    folder `<bag>`, takes the folder's label (its metadata.yaml may be lost).
    """
    name = path.name
    for suffix in (".csv", ".bag", *_ROS2_STORAGE_SUFFIXES):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    match = _NAME_PATTERN.match(name)
    bag = path.parent.name
    if (match is None and path.suffix.lower() in _ROS2_STORAGE_SUFFIXES and bag
            and re.fullmatch(rf"{re.escape(bag)}_\d+", name)):
        match = _NAME_PATTERN.match(bag)
    return (match["movement"], match["speed"]) if match else None


def resolve_label(
    path: Path, manifests: dict[Path, dict[Path, ManifestEntry] | RecordingError] | None = None
) -> tuple[str, str]:
    """The (movement, speed) of a recording: its manifest entry, else its file name.

    Args:
        path: the recording (file or ROS 2 bag folder).
        manifests: cache of manifests read so far, keyed by folder (filled in here).

    Raises:
        RecordingError: no usable label, or a manifest label that is not in CONTRACTS.md.
    """
    cache = {} if manifests is None else manifests
    folder = path.resolve().parent
    if folder not in cache:
        manifest = folder / MANIFEST_NAME
        try:
            cache[folder] = read_manifest(manifest) if manifest.is_file() else {}
        except RecordingError as exc:
            cache[folder] = exc
    entries = cache[folder]
    if isinstance(entries, RecordingError):
        raise _bad(path, f"cannot use {folder / MANIFEST_NAME}: {_problem(entries)}")
    entry = entries.get(path.resolve())
    if entry is not None:
        if entry.movement not in MOVEMENTS:
            raise _bad(path, f"unknown movement label {entry.movement!r} in {MANIFEST_NAME}; "
                       f"expected one of {', '.join(MOVEMENTS)}")
        if entry.speed not in SPEEDS:
            raise _bad(path, f"unknown speed label {entry.speed!r} in {MANIFEST_NAME}; "
                       f"expected one of {', '.join(SPEEDS)}")
        return entry.movement, entry.speed
    label = label_from_name(path)
    if label is None:
        raise _bad(path, f"unknown movement label: no {MANIFEST_NAME} entry, and the name is not "
                   f"<movement>_<speed>_<n> with movement one of {', '.join(MOVEMENTS)} and "
                   f"speed one of {', '.join(SPEEDS)}")
    return label


# ---------------------------------------------------------------------------------------------
# CSV


def read_csv(
    path: Path | str, movement: str, speed: str, *, min_samples: int = 1
) -> Recording:
    """Read one CSV demonstration (CONTRACTS.md "Recordings").

    Args:
        path: the CSV file: header row, comma-separated, one sample per row.
        movement, speed: its labels (see `resolve_label`).
        min_samples: fewest samples accepted (the smoothing window).

    Raises:
        RecordingError: unreadable file, missing columns (the message lists those present),
            ragged rows, text where a number belongs, NaN/inf, time not strictly increasing,
            too few samples.
    """
    p = Path(path)
    fast = _read_numeric_csv(p, movement, speed, min_samples)
    if fast is not None:
        return fast
    # The careful reader: slower, but it knows the line of every cell for the messages.
    try:
        with p.open(newline="", encoding="utf-8-sig") as fh:  # -sig: Excel's byte-order mark
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise _bad(p, "empty file; expected a header row with "
                           f"{','.join(REQUIRED_COLUMNS)}")
            header = [h.strip() for h in header]
            rows: list[list[str]] = []
            lines: list[int] = []
            for row in reader:
                if len(row) != len(header):
                    if all(not cell.strip() for cell in row):
                        continue  # blank line
                    raise _bad(p, f"line {reader.line_num}: {len(row)} fields, the header has "
                               f"{len(header)}")
                rows.append(row)
                lines.append(reader.line_num)
    except OSError as exc:
        raise _bad(p, f"cannot read ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise _bad(p, f"not a readable CSV file ({exc})") from None
    dupes = sorted({h for h in header if header.count(h) > 1})
    if dupes:
        raise _bad(p, f"duplicate column(s) {', '.join(dupes)}")
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise _bad(p, f"missing column(s) {', '.join(missing)}; the file has: "
                   f"{', '.join(header) or 'no columns'}")
    if not rows:
        raise _bad(p, "no data rows after the header")
    cells = list(zip(*rows, strict=True))
    line_numbers = np.asarray(lines, dtype=np.int64)
    columns: dict[str, NDArray[np.float64]] = {}
    extras: dict[str, NDArray[Any]] = {}
    for j, name in enumerate(header):
        try:
            values = np.array(cells[j], dtype=np.float64)
        except ValueError:
            if name not in REQUIRED_COLUMNS:
                extras[name] = np.array([c.strip() for c in cells[j]])
                continue
            i = next(i for i, c in enumerate(cells[j]) if not _is_float(c))
            raise _bad(p, f"line {lines[i]}: column {name!r} is {cells[j][i]!r}, not a "
                       "number") from None
        (columns if name in REQUIRED_COLUMNS else extras)[name] = values
    check_samples(p, {c: columns[c] for c in REQUIRED_COLUMNS}, line_numbers=line_numbers,
                  min_samples=min_samples)
    return _recording(p, movement, speed, columns, extras)


def _recording(path: Path, movement: str, speed: str,
               columns: Mapping[str, NDArray[np.float64]],
               extras: Mapping[str, NDArray[Any]] | None = None) -> Recording:
    return Recording(path, movement, speed, t=columns["t"], left_fz=columns["left_fz"],
                     right_fz=columns["right_fz"], v=columns["v"], omega=columns["omega"],
                     extras=dict(extras or {}))


def _read_numeric_csv(path: Path, movement: str, speed: str, min_samples: int
                      ) -> Recording | None:
    """Fast path for the common file (all columns numeric, nothing wrong), else None."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:  # -sig: Excel's byte-order mark
            header = [h.strip() for h in next(csv.reader(fh), [])]
            if len(set(header)) != len(header) or not set(REQUIRED_COLUMNS) <= set(header):
                return None
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "no data": the careful reader reports it
                data = np.loadtxt(fh, delimiter=",", comments=None, ndmin=2, dtype=np.float64)
    except (OSError, ValueError, UnicodeDecodeError, csv.Error):
        return None
    if data.shape[0] == 0 or data.shape[1] != len(header):
        return None
    columns = {name: data[:, j] for j, name in enumerate(header)}
    required = {c: columns[c] for c in REQUIRED_COLUMNS}
    try:
        check_samples(path, required, min_samples=min_samples)
    except RecordingError:
        return None
    extras = {k: np.ascontiguousarray(v) for k, v in columns.items() if k not in REQUIRED_COLUMNS}
    return _recording(path, movement, speed, required, extras)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_csv(recording: Recording, path: Path | str) -> Path:
    """Write a recording as a CONTRACTS.md CSV (required columns first, then the extras).

    Floats are written with `repr`, so reading the file back gives the same values bit for bit.
    """
    p = Path(path)
    names = list(REQUIRED_COLUMNS) + [k for k in recording.extras if k not in REQUIRED_COLUMNS]
    series = [getattr(recording, c) for c in REQUIRED_COLUMNS]
    series += [recording.extras[k] for k in names[len(REQUIRED_COLUMNS):]]
    with p.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for row in zip(*series, strict=True):
            writer.writerow([repr(float(x)) if isinstance(x, (float, np.floating)) else x
                             for x in row])
    return p


# ---------------------------------------------------------------------------------------------
# ROS bags


@dataclass(frozen=True)
class BagTopics:
    """Which bag topics hold the demonstration, and how to turn them into (F, v, omega).

    Attributes:
        left_wrench, right_wrench: `geometry_msgs/msg/WrenchStamped` topics of the left and right
            handle sensor; `wrench.force.z` is the push force, N.
        odom: `nav_msgs/msg/Odometry` topic; `twist.twist.linear.x` (m/s) and
            `twist.twist.angular.z` (rad/s). Ignored when `joint_states` is set.
        joint_states: optional `sensor_msgs/msg/JointState` topic with the driven wheels'
            velocities (rad/s), used instead of `odom`: v = r (w_l + w_r) / 2,
            omega = r (w_r - w_l) / track.
        wheel_radius_m, track_m: wheel radius and distance between the driven wheels, m;
            required with `joint_states`.
        left_wheel_joint, right_wheel_joint: joint names in the JointState; None takes the first
            name containing "left" (resp. "right").
        time_base: the stream whose stamps become the recording's time: "velocity" (odometry or
            joint states), "left" or "right"; the others are interpolated onto it.
    """

    left_wrench: str = TOPIC_LEFT_WRENCH
    right_wrench: str = TOPIC_RIGHT_WRENCH
    odom: str = TOPIC_ODOM
    joint_states: str | None = None
    wheel_radius_m: float | None = None
    track_m: float | None = None
    left_wheel_joint: str | None = None
    right_wheel_joint: str | None = None
    time_base: Literal["velocity", "left", "right"] = "velocity"

    def __post_init__(self) -> None:
        for name in ("left_wrench", "right_wrench", "odom"):
            if not getattr(self, name):
                raise ConfigError(f"topics.{name} must be a topic name, got "
                                  f"{getattr(self, name)!r}")
        if self.time_base not in ("velocity", "left", "right"):
            raise ConfigError("topics.time_base must be 'velocity', 'left' or 'right', got "
                              f"{self.time_base!r}")
        for name in ("wheel_radius_m", "track_m"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ConfigError(f"topics.{name} must be a positive number, got {value!r}")
            if self.joint_states and value is None:
                raise ConfigError(f"topics.{name} is required with a joint_states topic "
                                  f"({self.joint_states!r})")


@dataclass(frozen=True)
class _Stream:
    topic: str
    stamps_ns: NDArray[np.int64]
    values: dict[str, NDArray[np.float64]]


def _open_bag(path: Path) -> AbstractContextManager[tuple[Any, Callable[[bytes, str], Any]]]:
    """Open a bag (`walker.io.bags.open_bag`); errors name the recording."""
    return open_bag(path, error=lambda message: _bad(path, message))


def _is_service_event(topic: str, msgtype: str | None) -> bool:
    """A service-event topic of ROS 2 service introspection (`/svc/_service_event`)."""
    return topic.endswith("/_service_event") or bool(
        msgtype and re.fullmatch(r"[^/]+/srv/[^/]+_Event", msgtype))


def _topic_listing(present: Mapping[str, str | None]) -> str:
    """The bag's topics for a message: one summary for all service events, which are many."""
    services = [t for t, msgtype in present.items() if _is_service_event(t, msgtype)]
    listing = ", ".join(f"{t} ({present[t]})" for t in sorted(present) if t not in services)
    if services:
        count = f"{len(services)} service-event topic(s)"
        listing = f"{listing} and {count}" if listing else count
    return listing or "none"


def _one_line(text: str, limit: int = 300) -> str:
    """A library's message on one line (parse errors quote whole type definitions)."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def _fmt_ns(ns: int) -> str:
    """A stamp in seconds with all nine decimals, exact (float seconds would round)."""
    sign = "-" if ns < 0 else ""
    sec, nsec = divmod(abs(int(ns)), 1_000_000_000)
    return f"{sign}{sec}.{nsec:09d}"


def _stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _pick_joint(names: Sequence[str], wanted: str | None, side: str) -> int | None:
    if wanted is not None:
        return names.index(wanted) if wanted in names else None
    return next((i for i, n in enumerate(names) if side in n.lower()), None)


def read_bag(
    path: Path | str, movement: str, speed: str, *, topics: BagTopics | None = None,
    min_samples: int = 1,
) -> Recording:
    """Read one demonstration from a ROS 1 `.bag`, a ROS 2 bag folder or a bare `.db3`/`.mcap`.

    Args:
        path: the `.bag` file, the ROS 2 bag folder (with `metadata.yaml`), or one ROS 2 storage
            file without it (rosbags >= 0.11).
        movement, speed: its labels.
        topics: topic names and the wheel geometry (see `BagTopics`).
        min_samples: fewest aligned samples accepted (the smoothing window).

    Returns:
        The recording on the time base of `topics.time_base`, restricted to the interval every
        stream covers, other streams linearly interpolated onto it; t starts at 0 s.

    Raises:
        RecordingError: rosbags missing, unreadable bag, missing topic (the message lists the
            bag's topics, service events summed up in one count) or wrong message type,
            NaN/inf or implausible values, header stamps not strictly increasing on a topic,
            streams that do not overlap, too few samples.
    """
    p = Path(path)
    topics = topics or BagTopics()
    velocity_topic = topics.joint_states or topics.odom
    velocity_type = JOINT_STATE if topics.joint_states else ODOMETRY
    roles = {"left": (topics.left_wrench, WRENCH_STAMPED),
             "right": (topics.right_wrench, WRENCH_STAMPED),
             "velocity": (velocity_topic, velocity_type)}
    wanted = {name: msgtype for name, msgtype in roles.values()}
    stamps: dict[str, list[int]] = {name: [] for name in wanted}
    values: dict[str, list[tuple[float, ...]]] = {name: [] for name in wanted}
    joint_index: tuple[int, int] | None = None
    try:
        with _open_bag(p) as (reader, deserialize):
            present = {name: info.msgtype for name, info in reader.topics.items()}
            for name, msgtype in roles.values():
                if name not in present:
                    raise _bad(p, f"topic {name!r} not in the bag; its topics: "
                               f"{_topic_listing(present)}")
                if present[name] != msgtype:
                    raise _bad(p, f"topic {name!r} is {present[name]}, expected {msgtype}")
            connections = [c for c in reader.connections if c.topic in wanted]
            for connection, _, raw in reader.messages(connections=connections):
                msg = deserialize(raw, connection.msgtype)
                name = connection.topic
                stamps[name].append(_stamp_ns(msg))
                if wanted[name] == WRENCH_STAMPED:
                    values[name].append((float(msg.wrench.force.z),))
                elif wanted[name] == ODOMETRY:
                    twist = msg.twist.twist
                    values[name].append((float(twist.linear.x), float(twist.angular.z)))
                else:
                    if joint_index is None:
                        names = list(msg.name)
                        left = _pick_joint(names, topics.left_wheel_joint, "left")
                        right = _pick_joint(names, topics.right_wheel_joint, "right")
                        if left is None or right is None:
                            side = "left" if left is None else "right"
                            raise _bad(p, f"topic {name!r}: no {side} wheel joint among "
                                       f"{', '.join(names) or 'no joints'}")
                        joint_index = (left, right)
                    vel = np.asarray(msg.velocity, dtype=np.float64)
                    if vel.size <= max(joint_index):
                        raise _bad(p, f"topic {name!r}: message {len(stamps[name]) - 1} has "
                                   f"{vel.size} velocities for {len(msg.name)} joints")
                    values[name].append((float(vel[joint_index[0]]), float(vel[joint_index[1]])))
    except RecordingError:
        raise
    except Exception as exc:  # rosbags raises many types for a broken or foreign file
        hint = ""
        if p.is_file() and p.suffix.lower() in _ROS2_STORAGE_SUFFIXES:
            hint = ("; a storage file without its metadata.yaml needs rosbags >= 0.11 "
                    "(pip install -U rosbags), or pass the bag folder")
        raise _bad(p, f"not a readable ROS bag ({type(exc).__name__}: "
                   f"{_one_line(str(exc))}){hint}") from None

    streams: dict[str, _Stream] = {}
    for key, (name, msgtype) in roles.items():
        arr = np.asarray(values[name], dtype=np.float64).reshape(len(values[name]), -1)
        if msgtype == WRENCH_STAMPED:
            cols = {"fz": arr[:, 0]}
        elif msgtype == ODOMETRY:
            cols = {"v": arr[:, 0], "omega": arr[:, 1]}
        else:
            axle = DiffDrive(float(topics.wheel_radius_m or 0), float(topics.track_m or 0))
            with np.errstate(over="ignore"):  # absurd wheel speeds become inf: reported below
                v, omega = axle.twist(arr[:, 0], arr[:, 1])
            cols = {"v": v, "omega": omega}
        streams[key] = _Stream(name, np.asarray(stamps[name], dtype=np.int64), cols)
    for s in streams.values():
        if s.stamps_ns.size == 0:
            raise _bad(p, f"topic {s.topic!r} has no messages")
        _check_stream(p, s)

    t0 = max(int(s.stamps_ns[0]) for s in streams.values())
    t1 = min(int(s.stamps_ns[-1]) for s in streams.values())
    base = streams[topics.time_base]
    keep = (base.stamps_ns >= t0) & (base.stamps_ns <= t1)
    if t1 <= t0 or not keep.any():
        spans = "; ".join(f"{s.topic} {_fmt_ns(s.stamps_ns[0])}..{_fmt_ns(s.stamps_ns[-1])} s"
                          for s in streams.values())
        raise _bad(p, f"the topics do not overlap in time ({spans})")
    base_ns = base.stamps_ns[keep]
    origin = int(base_ns[0])
    # Integer nanoseconds relative to one origin keep full precision before going to float.
    t = (base_ns - origin).astype(np.float64) * 1e-9

    def on_base(s: _Stream, key: str) -> NDArray[np.float64]:
        if s is base:
            return s.values[key][keep]
        return np.interp(t, (s.stamps_ns - origin).astype(np.float64) * 1e-9, s.values[key])

    columns = {
        "t": t,
        "left_fz": on_base(streams["left"], "fz"),
        "right_fz": on_base(streams["right"], "fz"),
        "v": on_base(streams["velocity"], "v"),
        "omega": on_base(streams["velocity"], "omega"),
    }
    check_samples(p, columns, min_samples=min_samples)
    return _recording(p, movement, speed, columns)


def _check_stream(path: Path, stream: _Stream) -> None:
    ns = stream.stamps_ns
    for key, arr in stream.values.items():
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise _bad(path, f"topic {stream.topic!r}: {key} is {arr[i]} in message {i} "
                       f"(stamp {_fmt_ns(ns[i])} s)")
        column = "left_fz" if key == "fz" else key  # both handles share one force limit
        i = _first_implausible(column, arr)
        if i is not None:
            raise _bad(path, f"topic {stream.topic!r}: {key} is {arr[i]:.6g} in message {i} "
                       f"(stamp {_fmt_ns(ns[i])} s); {_limit_text(column)}")
    step = np.diff(ns)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = int(bad[0])
        kind = "repeats" if step[i] == 0 else "goes backwards"
        hint = " (unstamped messages: header.stamp is 0)" if ns[i] == 0 else ""
        raise _bad(path, f"topic {stream.topic!r}: header stamp {kind} at message {i + 1}: "
                   f"{_fmt_ns(ns[i])} s then {_fmt_ns(ns[i + 1])} s{hint}")


# ---------------------------------------------------------------------------------------------
# Finding and loading


def recording_format(path: Path) -> Format:
    """The reader for a path: "csv", "ros1" (.bag) or "ros2" (bag folder, .db3 or .mcap file).

    Raises:
        RecordingError: not a recording format walker reads.
    """
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "ros2"
        raise _bad(path, "a folder that is not a ROS 2 bag (no metadata.yaml)")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return "csv"
    if suffix == ".bag":
        return "ros1"
    if suffix in _ROS2_STORAGE_SUFFIXES:
        return "ros2"
    raise _bad(path, f"unsupported recording format {path.suffix or '(no extension)'!r}; expected "
               ".csv, .bag, a ROS 2 bag folder, or a .db3/.mcap file")


def expand_paths(paths: Iterable[Path | str]) -> list[tuple[Path, RecordingError | None]]:
    """Expand files and folders into recordings, in a stable order, without duplicates.

    A folder with `metadata.yaml` is one ROS 2 bag; any other folder contributes its `.csv`,
    `.bag`, `.db3` and `.mcap` files and the ROS 2 bag folders inside it, recursively (sorted by
    name). A `.db3` or `.mcap` file (or `metadata.yaml`) beside a `metadata.yaml` stands for the
    bag folder that holds it; without one it is a recording of its own (a bag whose
    `metadata.yaml` was lost or never copied).

    Returns:
        (path, None) for each recording found, (path, error) for a path that is unusable as given
        (missing, unsupported, an empty folder), so the caller can raise or skip it.
    """
    out: list[tuple[Path, RecordingError | None]] = []
    seen: set[Path] = set()
    recording_suffixes = (".csv", ".bag", *_ROS2_STORAGE_SUFFIXES)

    def add(p: Path, err: RecordingError | None = None) -> None:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            out.append((p, err))

    def walk(folder: Path) -> int:
        # Only folders without metadata.yaml are walked, so storage files here are bare.
        found = 0
        for child in sorted(folder.iterdir()):
            if child.is_dir():
                if (child / "metadata.yaml").is_file():
                    add(child)
                    found += 1
                else:
                    found += walk(child)
            elif child.suffix.lower() in recording_suffixes:
                add(child)
                found += 1
        return found

    for raw in paths:
        p = Path(raw)
        if not p.exists():
            add(p, _bad(p, "no such file or folder"))
        elif p.is_dir() and not (p / "metadata.yaml").is_file():
            if walk(p) == 0:
                add(p, _bad(p, "no recordings in this folder (.csv, .bag, .db3, .mcap or ROS 2 "
                            "bag folders)"))
        elif p.is_file() and (p.parent / "metadata.yaml").is_file() and (
                p.suffix.lower() in _ROS2_STORAGE_SUFFIXES or p.name == "metadata.yaml"):
            add(p.parent)
        else:
            add(p)
    return out


def load_recording(
    path: Path | str, *, topics: BagTopics | None = None, min_samples: int = 1,
    manifests: dict[Path, Any] | None = None,
) -> Recording:
    """Read one recording of any format with its label (manifest, else file name).

    Args:
        path: a CSV file, a `.bag` file, a ROS 2 bag folder or a bare `.db3`/`.mcap` file.
        topics: bag topics (ignored for CSV).
        min_samples: fewest samples accepted (the smoothing window).
        manifests: cache shared between calls so each `manifest.yaml` is read once.

    Raises:
        RecordingError: see `read_csv`, `read_bag`, `resolve_label`.
    """
    p = Path(path)
    fmt = recording_format(p)
    movement, speed = resolve_label(p, manifests)
    if fmt == "csv":
        return read_csv(p, movement, speed, min_samples=min_samples)
    return read_bag(p, movement, speed, topics=topics, min_samples=min_samples)


@dataclass(frozen=True)
class LoadResult:
    """Recordings read, and those skipped with the reason (when `skip_bad`).

    Attributes:
        recordings: the usable recordings, in the order found.
        skipped: (path, problem) for each recording refused.
    """

    recordings: tuple[Recording, ...]
    skipped: tuple[tuple[Path, str], ...] = ()


def load_recordings(
    paths: Iterable[Path | str],
    topics: BagTopics | None = None,
    skip_bad: bool = False,
    *,
    min_samples: int = 1,
    progress: Callable[[int, int, Path], None] | None = None,
) -> LoadResult:
    """Load every recording under the given files and folders.

    Args:
        paths: CSV files, `.bag` files, ROS 2 bag folders, or folders holding them.
        topics: bag topics and wheel geometry.
        skip_bad: collect refused recordings in `LoadResult.skipped` instead of raising.
        min_samples: fewest samples accepted per recording (the smoothing window).
        progress: called as `progress(done, total, path)` after each recording.

    Raises:
        RecordingError: the first refused recording, unless `skip_bad`.
    """
    found = expand_paths(paths)
    manifests: dict[Path, Any] = {}
    recordings: list[Recording] = []
    skipped: list[tuple[Path, str]] = []
    for i, (p, err) in enumerate(found):
        try:
            if err is not None:
                raise err
            recordings.append(load_recording(p, topics=topics, min_samples=min_samples,
                                             manifests=manifests))
        except RecordingError as exc:
            if not skip_bad:
                raise
            skipped.append((p, _problem(exc)))
        if progress is not None:
            progress(i + 1, len(found), p)
    return LoadResult(tuple(recordings), tuple(skipped))
