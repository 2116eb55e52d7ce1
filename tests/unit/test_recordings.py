"""Recordings (CONTRACTS.md "Recordings"): CSV, ROS 1/2 bags, labels, and every bad input."""

from __future__ import annotations

import re
import shutil
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from walker.errors import ConfigError, RecordingError
from walker.learn.identification import identify
from walker.learn.recordings import (
    BagTopics,
    Recording,
    expand_paths,
    load_recording,
    load_recordings,
    read_csv,
    resolve_label,
    write_csv,
)
from walker.learn.synthetic_recordings import synthesize_recording

HEADER = "t,left_fz,right_fz,v,omega"


def write_text(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def good_rows(n: int = 8) -> str:
    return "".join(f"{0.01 * i:.2f},{i},{2 * i},{0.1 * i},{-0.1 * i}\n" for i in range(n))


# ---------------------------------------------------------------------------------------------
# CSV


def test_csv_reads_required_and_extra_columns(tmp_path):
    path = write_text(tmp_path / "forward_slow_1.csv",
                      " t , left_fz,right_fz,v,omega,cmd_v,state\n"
                      "0.00,1.5,2.5,0.0,0.00,0.1,normal\n"
                      "0.01,1.0,2.0,0.1,-0.02,0.2,observing\n\n")
    rec = read_csv(path, "forward", "slow")
    assert rec.n_samples == 2
    np.testing.assert_array_equal(rec.t, [0.0, 0.01])
    np.testing.assert_array_equal(rec.left_fz, [1.5, 1.0])
    np.testing.assert_array_equal(rec.right_fz, [2.5, 2.0])
    np.testing.assert_array_equal(rec.v, [0.0, 0.1])
    np.testing.assert_array_equal(rec.omega, [0.0, -0.02])
    np.testing.assert_array_equal(rec.extras["cmd_v"], [0.1, 0.2])
    assert list(rec.extras["state"]) == ["normal", "observing"]


def test_csv_write_read_round_trip_is_exact(tmp_path):
    rec = synthesize_recording("back_forth", "fast", np.random.default_rng(0), duration_s=4.0)
    path = write_csv(rec, tmp_path / "back_forth_fast_1.csv")
    back = load_recording(path)
    assert (back.movement, back.speed) == ("back_forth", "fast")
    for name in ("t", "left_fz", "right_fz", "v", "omega"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))


def test_labels_from_the_file_name(tmp_path):
    assert resolve_label(tmp_path / "turn360_right_medium_12.csv") == ("turn360_right", "medium")
    assert resolve_label(tmp_path / "s_curve_left_fast_3.bag") == ("s_curve_left", "fast")
    assert resolve_label(tmp_path / "left_right_slow_1") == ("left_right", "slow")


def test_manifest_labels_win_over_the_file_name(tmp_path):
    write_text(tmp_path / "manifest.yaml",
               "- {file: forward_slow_1.csv, movement: backward, speed: fast}\n"
               "- {file: run7.csv, movement: l_curve_right, speed: medium}\n")
    write_text(tmp_path / "forward_slow_1.csv", HEADER + "\n" + good_rows())
    write_text(tmp_path / "run7.csv", HEADER + "\n" + good_rows())
    write_text(tmp_path / "left_right_fast_2.csv", HEADER + "\n" + good_rows())
    loaded = load_recordings([tmp_path])
    labels = {r.path.name: (r.movement, r.speed) for r in loaded.recordings}
    assert labels == {
        "forward_slow_1.csv": ("backward", "fast"),
        "run7.csv": ("l_curve_right", "medium"),
        "left_right_fast_2.csv": ("left_right", "fast"),  # not in the manifest: its name
    }


def test_manifest_with_an_unknown_movement_names_the_file(tmp_path):
    write_text(tmp_path / "manifest.yaml", "- {file: a.csv, movement: moonwalk, speed: slow}\n")
    path = write_text(tmp_path / "a.csv", HEADER + "\n" + good_rows())
    with pytest.raises(RecordingError, match=r"a\.csv: unknown movement label 'moonwalk'"):
        load_recording(path)


def test_malformed_manifest_is_reported(tmp_path):
    write_text(tmp_path / "manifest.yaml", "file: a.csv\n")
    path = write_text(tmp_path / "forward_slow_1.csv", HEADER + "\n" + good_rows())
    with pytest.raises(RecordingError, match=r"forward_slow_1\.csv: cannot use .*manifest\.yaml: "
                       "expected a list"):
        load_recording(path)


BAD_CSV = [
    ("missing column",
     "t,left_fz,v,omega\n0,1,0,0\n0.01,1,0,0\n",
     r"missing column\(s\) right_fz; the file has: t, left_fz, v, omega"),
    ("nan",
     HEADER + "\n0.00,1,2,0,0\n0.01,1,2,nan,0\n0.02,1,2,0,0\n",
     r"column 'v' has a non-finite value \(nan\) at line 3 \(t=0\.01 s\)"),
    ("inf",
     HEADER + "\n0.00,1,2,0,0\n0.01,1,inf,0,0\n",
     r"column 'right_fz' has a non-finite value \(inf\) at line 3"),
    ("time backwards",
     HEADER + "\n0.00,1,2,0,0\n0.02,1,2,0,0\n0.01,1,2,0,0\n",
     r"time goes backwards at line 4: t=0\.02 s then t=0\.01 s \(index 1 to 2\)"),
    ("time repeats",
     HEADER + "\n0.00,1,2,0,0\n0.01,1,2,0,0\n0.01,1,2,0,0\n",
     r"time repeats at line 4: t=0\.01 s then t=0\.01 s \(index 1 to 2\)"),
    ("not a number",
     HEADER + "\n0.00,1,2,0,0\n0.01,1,two,0,0\n",
     r"line 3: column 'right_fz' is 'two', not a number"),
    ("ragged row",
     HEADER + "\n0.00,1,2,0,0\n0.01,1,2,0\n",
     r"line 3: 4 fields, the header has 5"),
    ("empty", "", r"empty file"),
    ("header only", HEADER + "\n", r"no data rows"),
]


@pytest.mark.parametrize("text, message", [c[1:] for c in BAD_CSV], ids=[c[0] for c in BAD_CSV])
def test_bad_csv_is_refused_naming_file_and_problem(tmp_path, text, message):
    path = write_text(tmp_path / "forward_slow_1.csv", text)
    with pytest.raises(RecordingError, match=rf"forward_slow_1\.csv: {message}"):
        load_recording(path)


# Time base, plausible values, byte-order mark (hostile-tester report, items 1, 4, 5)


def rows_with(t, left=None) -> str:
    """CSV rows of a recording at times t (s or any unit) with a given left force column."""
    left = np.arange(t.size, dtype=float) if left is None else left
    return "".join(f"{float(ti)!r},{float(fl)!r},2.0,0.1,0.0\n"
                   for ti, fl in zip(t, left, strict=True))


@pytest.mark.parametrize("scale, found", [
    (1e3, r"median sample period of 10 \(ms\?\)"),
    (1e6, r"median sample period of 10000 \(us\?\)"),
    (50.0, r"median sample period of 0\.5"),  # 2 Hz: no unit explains it
])
def test_a_time_base_that_is_not_seconds_at_100_hz_is_refused(tmp_path, scale, found):
    t = np.arange(60) * 0.01 * scale
    path = write_text(tmp_path / "forward_slow_1.csv", HEADER + "\n" + rows_with(t))
    with pytest.raises(RecordingError, match=rf"forward_slow_1\.csv: column 't' has a {found}.* "
                       r"where 0\.01 s \(100 Hz\) is expected; time must be in seconds"):
        load_recording(path)


@pytest.mark.parametrize("period_s", [1e-3, 0.0025, 0.01, 0.05, 0.1])
def test_sensor_rates_from_10_hz_to_1_khz_pass_the_time_base_check(tmp_path, period_s):
    t = np.arange(60) * period_s
    path = write_text(tmp_path / "forward_slow_1.csv", HEADER + "\n" + rows_with(t))
    assert load_recording(path).dt_s == pytest.approx(period_s, rel=1e-9)


@pytest.mark.parametrize("cell, shown", [("1e300", "1e+300"), ("-2e4", "-20000")])
def test_an_implausible_value_names_file_line_and_column(tmp_path, cell, shown):
    left = [str(float(i)) for i in range(60)]
    left[3] = cell  # data row 4 is file line 5
    rows = "".join(f"{0.01 * i!r},{left[i]},2.0,0.1,0.0\n" for i in range(60))
    path = write_text(tmp_path / "forward_slow_1.csv", HEADER + "\n" + rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow warning may escape
        with pytest.raises(RecordingError, match=rf"forward_slow_1\.csv: column 'left_fz' is "
                           rf"{re.escape(shown)} at line 5 \(t=0\.03 s\); expected a push "
                           r"force within \+-10000 N"):
            load_recording(path)


def test_time_far_beyond_any_clock_is_refused(tmp_path):
    t = np.arange(60) * 0.01
    t[-1] = 1e300  # the median period is fine; the last stamp is not
    path = write_text(tmp_path / "forward_slow_1.csv", HEADER + "\n" + rows_with(t))
    with pytest.raises(RecordingError, match=r"column 't' is 1e\+300 at line 61; expected a time "
                       r"within \+-1e\+10 s"):
        load_recording(path)


@pytest.mark.parametrize("extra", ["", ",state\n"], ids=["numeric", "with text column"])
def test_a_utf8_byte_order_mark_is_read(tmp_path, extra):
    header = HEADER + (",state" if extra else "")
    body = "".join(line + (",normal" if extra else "") + "\n"
                   for line in good_rows().splitlines())
    plain = write_text(tmp_path / "forward_slow_1.csv", header + "\n" + body)
    excel = tmp_path / "bom" / "forward_slow_1.csv"
    excel.parent.mkdir()
    excel.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())  # Excel's "CSV UTF-8"
    a, b = load_recording(plain), load_recording(excel)
    for name in ("t", "left_fz", "right_fz", "v", "omega"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    assert set(b.extras) == set(a.extras)


def test_too_short_for_the_filter_window(tmp_path):
    path = write_text(tmp_path / "forward_slow_1.csv", HEADER + "\n" + good_rows(8))
    with pytest.raises(RecordingError, match=r"forward_slow_1\.csv: 8 samples is too short for "
                       r"the filter window of 51 samples"):
        load_recording(path, min_samples=51)


def test_unknown_movement_label(tmp_path):
    path = write_text(tmp_path / "walk_slow_1.csv", HEADER + "\n" + good_rows())
    with pytest.raises(RecordingError, match=r"walk_slow_1\.csv: unknown movement label: no "
                       r"manifest\.yaml entry"):
        load_recording(path)


def test_unknown_speed_in_the_name_is_an_unknown_label(tmp_path):
    path = write_text(tmp_path / "forward_brisk_1.csv", HEADER + "\n" + good_rows())
    with pytest.raises(RecordingError, match="unknown movement label"):
        load_recording(path)


def test_recording_object_checks_its_own_samples():
    t = np.array([0.0, 0.01, 0.01])
    with pytest.raises(RecordingError, match=r"x\.csv: time repeats at sample 2"):
        Recording("x.csv", "forward", "slow", t=t, left_fz=t, right_fz=t, v=t, omega=t)
    with pytest.raises(RecordingError, match="unknown movement 'jog'"):
        Recording("x.csv", "jog", "slow", t=t, left_fz=t, right_fz=t, v=t, omega=t)


def test_skip_bad_collects_problems_and_continues(tmp_path):
    write_text(tmp_path / "forward_slow_1.csv", HEADER + "\n" + good_rows())
    write_text(tmp_path / "forward_slow_2.csv", HEADER + "\n0,1,2,0,0\n0.01,1,2,nan,0\n")
    write_text(tmp_path / "forward_slow_3.csv", "t,v\n0,0\n")
    write_text(tmp_path / "mystery.csv", HEADER + "\n" + good_rows())
    with pytest.raises(RecordingError, match="forward_slow_2.csv"):
        load_recordings([tmp_path])
    calls = []
    loaded = load_recordings([tmp_path, tmp_path / "absent.csv"], skip_bad=True,
                             progress=lambda i, n, p: calls.append((i, n, p.name)))
    assert [r.path.name for r in loaded.recordings] == ["forward_slow_1.csv"]
    reasons = {p.name: why for p, why in loaded.skipped}
    assert set(reasons) == {"forward_slow_2.csv", "forward_slow_3.csv", "mystery.csv",
                            "absent.csv"}
    assert "non-finite" in reasons["forward_slow_2.csv"]
    assert "missing column(s) left_fz, right_fz, omega" in reasons["forward_slow_3.csv"]
    assert "unknown movement label" in reasons["mystery.csv"]
    assert reasons["absent.csv"] == "no such file or folder"
    assert calls[-1][:2] == (5, 5) and [c[0] for c in calls] == [1, 2, 3, 4, 5]


def test_folders_expand_to_csv_bags_and_ros2_folders(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "ros2bag").mkdir()
    write_text(tmp_path / "ros2bag" / "metadata.yaml", "x: 1\n")
    write_text(tmp_path / "ros2bag" / "ros2bag_0.mcap", "")
    write_text(tmp_path / "b.csv", "")
    write_text(tmp_path / "a.bag", "")
    write_text(tmp_path / "sub" / "c.csv", "")
    write_text(tmp_path / "manifest.yaml", "[]\n")
    write_text(tmp_path / "notes.txt", "")
    found = [(p.relative_to(tmp_path).as_posix(), e) for p, e in expand_paths([tmp_path])]
    assert found == [("a.bag", None), ("b.csv", None), ("ros2bag", None), ("sub/c.csv", None)]
    # A storage file stands for its bag folder; duplicates collapse.
    again = expand_paths([tmp_path / "ros2bag" / "ros2bag_0.mcap", tmp_path / "ros2bag"])
    assert [p.name for p, _ in again] == ["ros2bag"]


@pytest.mark.parametrize("name, message", [
    ("absent.csv", "no such file or folder"),
    ("notes.txt", "unsupported recording format '.txt'"),
    ("empty_dir", "no recordings in this folder"),
    # A bare storage file is read (no metadata.yaml needed); an empty one is not a bag.
    ("forward_slow_1.mcap", "(not a readable ROS bag|reading ROS bags needs)"),
])
def test_unusable_paths(tmp_path, name, message):
    target = tmp_path / name
    if name == "empty_dir":
        target.mkdir()
    elif name != "absent.csv":
        write_text(target, "")
    with pytest.raises(RecordingError, match=rf"{name}: {message}"):
        load_recordings([target])


# ---------------------------------------------------------------------------------------------
# ROS bags

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from walker.io import ros_types  # noqa: E402

EPOCH_NS = 1_700_000_000 * 10**9
WRENCH, ODOM, JOINTS = ros_types.WRENCH_STAMPED, ros_types.ODOMETRY, ros_types.JOINT_STATE


class Msgs:
    """Message builders for one ROS version (ROS 1 headers have a seq field)."""

    def __init__(self, kind: str) -> None:
        self.ros1 = kind == "ros1"
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        self.T = self.ts.types

    def header(self, ns: int, frame: str):
        stamp = self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        extra = {"seq": 0} if self.ros1 else {}
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    def vec(self, x=0.0, y=0.0, z=0.0):
        return self.T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def wrench(self, ns: int, fz: float):
        w = self.T["geometry_msgs/msg/Wrench"](force=self.vec(1.0, 2.0, fz), torque=self.vec())
        return self.T[WRENCH](header=self.header(ns, "ft"), wrench=w)

    def odom(self, ns: int, v: float, w: float):
        T = self.T
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        twist = T[ros_types.TWIST](linear=self.vec(v), angular=self.vec(z=w))
        return T[ODOM](
            header=self.header(ns, "odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                             covariance=np.zeros(36)))

    def joints(self, ns: int, names: list[str], vel: list[float]):
        n = len(names)
        return self.T[JOINTS](
            header=self.header(ns, "base"), name=names, position=np.zeros(n),
            velocity=np.asarray(vel, dtype=np.float64), effort=np.zeros(n))


def write_bag(path: Path, kind: str, messages: list[tuple[str, str, int, object]],
              msgs: Msgs) -> Path:
    """Write (topic, type, log time ns, message) tuples as a ROS 1 bag or a ROS 2 bag folder."""
    if kind == "ros1":
        writer = Writer1(path)
        serialize = msgs.ts.serialize_ros1
    else:
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
        serialize = msgs.ts.serialize_cdr
    with writer:
        conns = {}
        for topic, msgtype, _, _ in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=msgs.ts)
        for topic, msgtype, ns, msg in sorted(messages, key=lambda m: m[2]):
            writer.write(conns[topic], ns, serialize(msg, msgtype))
    return path


def bag_name(kind: str, stem: str) -> str:
    return f"{stem}.bag" if kind == "ros1" else stem


def demo_streams(rec: Recording, msgs: Msgs, topics: BagTopics | None = None):
    """Split a 400 Hz recording into 200 Hz wrenches and 100 Hz odometry offset by 2.5 ms.

    Odometry starts 10 ms before the first wrench and the wrenches stop 20 ms before the end,
    so the reader must restrict to the overlap and interpolate the wrenches.
    """
    topics = topics or BagTopics()
    ns = EPOCH_NS + np.rint(rec.t * 1e9).astype(np.int64)
    out = []
    k_w = np.arange(8, rec.n_samples - 8, 2)  # 200 Hz, from 20 ms
    for k in k_w:
        out.append((topics.left_wrench, WRENCH, int(ns[k]),
                    msgs.wrench(int(ns[k]), rec.left_fz[k])))
        out.append((topics.right_wrench, WRENCH, int(ns[k]),
                    msgs.wrench(int(ns[k]), rec.right_fz[k])))
    k_o = np.arange(5, rec.n_samples, 4)  # 100 Hz, from 12.5 ms
    for k in k_o:
        out.append((topics.odom, ODOM, int(ns[k]), msgs.odom(int(ns[k]), rec.v[k], rec.omega[k])))
    return out, ns, k_w, k_o


def expected_csv(rec: Recording, ns, k_w, k_o, path: Path) -> Path:
    """The same demonstration as a CSV on the odometry stamps inside the wrench interval."""
    keep = k_o[(ns[k_o] >= ns[k_w[0]]) & (ns[k_o] <= ns[k_w[-1]])]
    origin = int(ns[keep[0]])
    t = (ns[keep] - origin).astype(np.float64) * 1e-9
    tw = (ns[k_w] - origin).astype(np.float64) * 1e-9
    on_t = Recording(path, rec.movement, rec.speed, t=t,
                     left_fz=np.interp(t, tw, rec.left_fz[k_w]),
                     right_fz=np.interp(t, tw, rec.right_fz[k_w]),
                     v=rec.v[keep], omega=rec.omega[keep])
    return write_csv(on_t, path)


@pytest.fixture(scope="module")
def demos() -> list[Recording]:
    rng = np.random.default_rng(7)
    return [synthesize_recording(m, "medium", rng, rate_hz=400.0, duration_s=14.0)
            for m in ("forward", "back_forth", "turn360_left", "left_right")]


@pytest.mark.parametrize("kind", ["ros1", "mcap", "db3"])
def test_bags_give_the_same_fit_as_the_csv(tmp_path, demos, kind):
    msgs = Msgs(kind)
    (tmp_path / "bags").mkdir()
    (tmp_path / "csv").mkdir()
    for rec in demos:
        stem = rec.path.stem
        messages, ns, k_w, k_o = demo_streams(rec, msgs)
        write_bag(tmp_path / "bags" / bag_name(kind, stem), kind, messages, msgs)
        expected_csv(rec, ns, k_w, k_o, tmp_path / "csv" / f"{stem}.csv")
    from_bags = load_recordings([tmp_path / "bags"])
    from_csv = load_recordings([tmp_path / "csv"])
    assert len(from_bags.recordings) == len(demos)
    for b, c in zip(from_bags.recordings, from_csv.recordings, strict=True):
        assert (b.movement, b.speed) == (c.movement, c.speed)
        np.testing.assert_allclose(b.t, c.t, rtol=0, atol=1e-12)
        for name in ("left_fz", "right_fz", "v", "omega"):
            np.testing.assert_allclose(getattr(b, name), getattr(c, name), rtol=1e-12, atol=1e-12)
    fit_b, fit_c = identify(from_bags.recordings), identify(from_csv.recordings)
    for a, b in ((fit_b.linear, fit_c.linear), (fit_b.angular, fit_c.angular)):
        assert a.mass_or_inertia == pytest.approx(b.mass_or_inertia, rel=1e-6)
        assert a.damping == pytest.approx(b.damping, rel=1e-6)
    # The alignment is right, not just consistent: the fit still finds the true model.
    assert fit_b.linear.mass_or_inertia == pytest.approx(24.03, rel=0.03)
    assert fit_b.angular.damping == pytest.approx(9.34, rel=0.03)


def test_wrench_interpolation_onto_odometry_stamps(tmp_path):
    msgs = Msgs("ros1")
    ms = 1_000_000
    messages = [("/left_ft/wrench", WRENCH, EPOCH_NS + k * 10 * ms,
                 msgs.wrench(EPOCH_NS + k * 10 * ms, float(k))) for k in range(10)]
    messages += [("/right_ft/wrench", WRENCH, EPOCH_NS + k * 5 * ms,
                  msgs.wrench(EPOCH_NS + k * 5 * ms, 100.0 + k)) for k in range(20)]
    messages += [("/odom", ODOM, EPOCH_NS + (k * 20 - 3) * ms,
                  msgs.odom(EPOCH_NS + (k * 20 - 3) * ms, 0.1 * k, 0.0)) for k in range(6)]
    path = write_bag(tmp_path / "forward_fast_1.bag", "ros1", messages, msgs)
    rec = load_recording(path)
    # odom at 17, 37, 57, 77 ms lie inside both wrench spans (0..90 ms, 0..95 ms)
    np.testing.assert_allclose(rec.t, [0.0, 0.02, 0.04, 0.06], atol=1e-12)
    np.testing.assert_allclose(rec.left_fz, [1.7, 3.7, 5.7, 7.7], rtol=1e-12)
    np.testing.assert_allclose(rec.right_fz, [103.4, 107.4, 111.4, 115.4], rtol=1e-12)
    np.testing.assert_allclose(rec.v, [0.1, 0.2, 0.3, 0.4], rtol=1e-12)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_joint_state_wheels_give_v_and_omega(tmp_path, kind):
    msgs = Msgs(kind)
    r, track = 0.1, 0.5
    ms = 1_000_000
    v = np.linspace(0.0, 0.6, 30)
    w = np.linspace(0.3, -0.3, 30)
    messages = []
    for k in range(30):
        ns = EPOCH_NS + k * 10 * ms
        messages.append(("/left_ft/wrench", WRENCH, ns, msgs.wrench(ns, 1.0)))
        messages.append(("/right_ft/wrench", WRENCH, ns, msgs.wrench(ns, 2.0)))
        wl, wr = (v[k] - w[k] * track / 2) / r, (v[k] + w[k] * track / 2) / r
        messages.append(("/wheels", JOINTS, ns,
                         msgs.joints(ns, ["caster", "right_wheel_joint", "left_wheel_joint"],
                                     [9.0, wr, wl])))
    path = write_bag(tmp_path / bag_name(kind, "turn360_left_slow_1"), kind, messages, msgs)
    topics = BagTopics(joint_states="/wheels", wheel_radius_m=r, track_m=track)
    rec = load_recording(path, topics=topics)
    np.testing.assert_allclose(rec.v, v, atol=1e-12)
    np.testing.assert_allclose(rec.omega, w, atol=1e-12)
    with pytest.raises(RecordingError, match="no left wheel joint among caster, right_wheel_joint"):
        load_recording(path, topics=BagTopics(joint_states="/wheels", wheel_radius_m=r,
                                              track_m=track, left_wheel_joint="l_hub"))


def test_joint_states_need_the_wheel_geometry():
    with pytest.raises(ConfigError, match="topics.wheel_radius_m is required"):
        BagTopics(joint_states="/wheels", track_m=0.5)


def small_bag(tmp_path: Path, kind: str = "ros1", *, left: str = "/left_ft/wrench",
              fz=None, odom_stamps_ms=None, name: str = "forward_slow_1") -> Path:
    msgs = Msgs(kind)
    ms = 1_000_000
    fz = fz if fz is not None else [float(k) for k in range(60)]
    stamps = odom_stamps_ms if odom_stamps_ms is not None else [10 * k for k in range(60)]
    messages = []
    for k, value in enumerate(fz):
        ns = EPOCH_NS + k * 10 * ms
        messages.append((left, WRENCH, ns, msgs.wrench(ns, value)))
        messages.append(("/right_ft/wrench", WRENCH, ns, msgs.wrench(ns, 0.0)))
    for k, s in enumerate(stamps):
        ns = EPOCH_NS + s * ms
        messages.append(("/odom", ODOM, EPOCH_NS + 10 * k * ms, msgs.odom(ns, 0.0, 0.0)))
    return write_bag(tmp_path / bag_name(kind, name), kind, messages, msgs)


def test_topics_can_be_remapped(tmp_path):
    path = small_bag(tmp_path, left="/handles/left")
    rec = load_recording(path, topics=BagTopics(left_wrench="/handles/left"))
    assert rec.n_samples == 60


def test_missing_topic_lists_the_topics(tmp_path):
    path = small_bag(tmp_path, left="/handles/left")
    with pytest.raises(RecordingError, match=r"forward_slow_1\.bag: topic '/left_ft/wrench' not in "
                       r"the bag; its topics: /handles/left \(geometry_msgs/msg/WrenchStamped\), "
                       r"/odom \(nav_msgs/msg/Odometry\), /right_ft/wrench"):
        load_recording(path)


def test_wrong_message_type(tmp_path):
    path = small_bag(tmp_path)
    with pytest.raises(RecordingError, match=r"topic '/odom' is nav_msgs/msg/Odometry, expected "
                       r"geometry_msgs/msg/WrenchStamped"):
        load_recording(path, topics=BagTopics(left_wrench="/odom"))


def test_nan_in_a_wrench_names_topic_and_message(tmp_path):
    fz = [float(k) for k in range(60)]
    fz[7] = float("nan")
    path = small_bag(tmp_path, "mcap", fz=fz)
    with pytest.raises(RecordingError, match=r"forward_slow_1: topic '/left_ft/wrench': fz is nan "
                       r"in message 7 \(stamp 1700000000\.070000000 s\)"):
        load_recording(path)


def test_header_stamps_going_backwards(tmp_path):
    stamps = [10 * k for k in range(60)]
    stamps[30] = 250
    path = small_bag(tmp_path, odom_stamps_ms=stamps)
    with pytest.raises(RecordingError, match=r"topic '/odom': header stamp goes backwards at "
                       r"message 30: 1700000000\.290000000 s then 1700000000\.250000000 s"):
        load_recording(path)


def test_streams_that_do_not_overlap(tmp_path):
    path = small_bag(tmp_path, odom_stamps_ms=[1000 + 10 * k for k in range(60)])
    with pytest.raises(RecordingError, match="the topics do not overlap in time"):
        load_recording(path)


def test_bag_too_short_for_the_window(tmp_path):
    path = small_bag(tmp_path)
    with pytest.raises(RecordingError, match="60 samples is too short for the filter window of 61"):
        load_recording(path, min_samples=61)


def test_mcap_file_path_reads_its_bag_folder(tmp_path):
    folder = small_bag(tmp_path, "mcap")
    storage = next(folder.glob("*.mcap"))
    loaded = load_recordings([storage])
    assert [r.path for r in loaded.recordings] == [folder]


def test_not_a_bag(tmp_path):
    path = write_text(tmp_path / "forward_slow_1.bag", "this is not a bag")
    with pytest.raises(RecordingError, match=r"forward_slow_1\.bag: not a readable ROS bag"):
        load_recording(path)


def test_missing_rosbags_says_how_to_install(tmp_path, monkeypatch):
    path = small_bag(tmp_path)
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(RecordingError, match=r"forward_slow_1\.bag: reading ROS bags needs the "
                       r"'rosbags' package, .*install it with: pip install 'walker\[ros\]'"):
        load_recording(path)


# Bags with service events, bare storage files, implausible values (report items 4, 6, 7)

SERVICE_EVENT = "rcl_interfaces/srv/GetParameters_Event"
_SEPARATOR = "=" * 80 + "\n"
# As rosbag2 (Jazzy) records `--all-services`: the event type's full ros2msg definition, which
# names the service's Request/Response under .../srv/..., and a type hash.
SERVICE_EVENT_DEFINITION = (
    "service_msgs/ServiceEventInfo info\nGetParameters_Request[<=1] request\n"
    "GetParameters_Response[<=1] response\n"
    + _SEPARATOR + "MSG: service_msgs/ServiceEventInfo\nuint8 event_type\n"
    "builtin_interfaces/Time stamp\nchar[16] client_gid\nint64 sequence_number\n"
    + _SEPARATOR + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    + _SEPARATOR + "MSG: rcl_interfaces/GetParameters_Request\nstring[] names\n"
    + _SEPARATOR + "MSG: rcl_interfaces/GetParameters_Response\nParameterValue[] values\n"
    + _SEPARATOR + "MSG: rcl_interfaces/ParameterValue\nuint8 type\nbool bool_value\n")


def bag_with_service_events(path: Path, kind: str, n_services: int) -> Path:
    """small_bag's streams plus `n_services` service-event topics with a few events each."""
    msgs = Msgs(kind)
    ms = 1_000_000
    plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
    with Writer2(path, version=9, storage_plugin=plugin) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=msgs.ts)
                 for topic, msgtype in (("/left_ft/wrench", WRENCH), ("/right_ft/wrench", WRENCH),
                                        ("/odom", ODOM))}
        services = [writer.add_connection(f"/node{i}/get_parameters/_service_event",
                                          SERVICE_EVENT, msgdef=SERVICE_EVENT_DEFINITION,
                                          rihs01="RIHS01_" + "ab" * 32)
                    for i in range(n_services)]
        for k in range(60):
            ns = EPOCH_NS + k * 10 * ms
            for topic, msg, msgtype in (("/left_ft/wrench", msgs.wrench(ns, float(k)), WRENCH),
                                        ("/right_ft/wrench", msgs.wrench(ns, 0.0), WRENCH),
                                        ("/odom", msgs.odom(ns, 0.0, 0.0), ODOM)):
                writer.write(conns[topic], ns, msgs.ts.serialize_cdr(msg, msgtype))
            if k % 20 == 0:
                for conn in services:
                    writer.write(conn, ns, bytes(48))  # never decoded
    return path


@pytest.mark.parametrize("kind", ["mcap", "db3"])
def test_service_event_topics_do_not_stop_the_bag(tmp_path, kind):
    plain = load_recording(small_bag(tmp_path, kind))
    path = bag_with_service_events(tmp_path / "with_services" / "forward_slow_1", kind, 19)
    rec = load_recording(path)
    for name in ("t", "left_fz", "right_fz", "v", "omega"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(plain, name))
    # A missing topic lists the others on one line, the 19 service events as one count.
    with pytest.raises(RecordingError) as info:
        load_recording(path, topics=BagTopics(left_wrench="/handles/left"))
    message = str(info.value)
    assert "\n" not in message
    assert message.endswith("its topics: /left_ft/wrench (geometry_msgs/msg/WrenchStamped), "
                            "/odom (nav_msgs/msg/Odometry), /right_ft/wrench "
                            "(geometry_msgs/msg/WrenchStamped) and 19 service-event topic(s)")


@pytest.mark.parametrize("kind, suffix", [("mcap", ".mcap"), ("db3", ".db3")])
def test_bare_storage_files_without_metadata_are_read(tmp_path, kind, suffix):
    folder = small_bag(tmp_path, kind)
    expected = load_recording(folder)
    storage = next(folder.glob(f"*{suffix}"))
    # 1. the file itself, alone in a folder (its metadata.yaml was not copied)
    alone = tmp_path / "copied"
    alone.mkdir()
    bare = Path(shutil.copy(storage, alone / f"forward_slow_1{suffix}"))
    # 2. a bag folder whose metadata.yaml is lost, storage named as ros2 bag record names it
    lost = tmp_path / "lost" / "backward_fast_2"
    lost.mkdir(parents=True)
    shutil.copy(storage, lost / f"backward_fast_2_0{suffix}")
    loaded = load_recordings([bare, lost.parent]).recordings
    assert [(r.path.name, r.movement, r.speed) for r in loaded] == [
        (f"forward_slow_1{suffix}", "forward", "slow"),
        (f"backward_fast_2_0{suffix}", "backward", "fast")]
    for rec in loaded:
        for name in ("t", "left_fz", "right_fz", "v", "omega"):
            np.testing.assert_array_equal(getattr(rec, name), getattr(expected, name))
    assert [p for p, _ in expand_paths([alone])] == [bare]


def test_an_implausible_wrench_names_topic_and_message(tmp_path):
    fz = [float(k) for k in range(60)]
    fz[7] = 1e300
    path = small_bag(tmp_path, "mcap", fz=fz)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(RecordingError, match=r"forward_slow_1: topic '/left_ft/wrench': fz is "
                           r"1e\+300 in message 7 \(stamp 1700000000\.070000000 s\); expected a "
                           r"push force within \+-10000 N"):
            load_recording(path)
