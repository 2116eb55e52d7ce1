"""Run log (walker.io.runlog): a ROS 2 MCAP bag that AnyReader and `walker identify` read back."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from walker.core.controller import Controller
from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.core.record import Cluster
from walker.errors import WalkerError

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402

from walker.io.runlog import TOPICS, RunLog, cluster_json, recover_run_log  # noqa: E402
from walker.learn.recordings import load_recordings  # noqa: E402

T0 = 1000.0  # s: a monotonic-clock-like origin
WALL_NS = 1_700_000_000_000_000_000  # the wall clock at open, ns since 1970: T0 maps to it
N_STEPS = 60
GRIP_N = 4.0


def _wrench(stamp: float, push: float, grip: float) -> Wrench:
    return Wrench(stamp, (0.1, grip, push), (0.01, 0.02, 0.03))


def _scan(stamp: float) -> LaserScan:
    n = 1081
    ranges = np.full(n, 5.0)
    ranges[10] = math.inf
    ranges[20] = math.nan
    return LaserScan(stamp, -math.radians(135.0), math.radians(0.25), 0.06, 20.0, ranges)


def write_run(directory: Path) -> dict:
    """A short run: 60 steps of 10 ms, scans every 4th step; returns what was written."""
    controller = Controller()
    rest = [_wrench(T0 - 1 + 0.01 * i, 0.0, 0.0) for i in range(50)]
    controller.tare(rest, rest)
    written: dict = {"records": [], "odom": [], "cmd": [], "push": []}
    with RunLog(directory, wall_start_s=WALL_NS / 1e9) as log:
        scan = None
        for k in range(N_STEPS):
            t = T0 + 0.01 * k
            grip = GRIP_N if k >= 5 else 0.0
            push = 10.0 + 0.1 * k if k >= 30 else 0.0
            left, right = _wrench(t, push, grip), _wrench(t, push + 1.0, grip)
            log.wrenches(t, left, right)
            written["push"].append(push)
            if k % 4 == 0:
                # Stamped 5 ms before the step, as a lidar scan measured before it arrived.
                scan = _scan(t - 0.005)
                log.scan(scan)
            odom = Odometry(t, v_mps=0.01 * k, omega_radps=-0.02, x_m=0.001 * k, y_m=0.0,
                            yaw_rad=0.5)
            log.odometry(odom)
            written["odom"].append(odom)
            rec = controller.step(left, right, scan, odom, 0.01)
            log.record(rec, extra={"gate": "none"})
            written["records"].append(rec)
            log.command(t, rec.command)
            written["cmd"].append(rec.command)
            log.ground_truth(t, Pose2D(1.0 + 0.001 * k, 2.0, 0.25), 0.3, 0.1)
        written["counts"] = log.counts()
    return written


def read_all(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([path]) as reader:
        types = {name: info.msgtype for name, info in reader.topics.items()}
        for conn, t_ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    out["__types__"] = [types]
    return out


def test_topics_types_counts_and_values(tmp_path):
    bag = tmp_path / "run"
    written = write_run(bag)
    assert (bag / "metadata.yaml").is_file() and (bag / "run.mcap").is_file()
    data = read_all(bag)
    types = data.pop("__types__")[0]
    assert types == {topic: t for topic, t in TOPICS.items() if topic != "/map"}  # no map given
    n_scans = (N_STEPS + 3) // 4
    counts = {topic: len(msgs) for topic, msgs in data.items()}
    assert counts == {
        "/left_ft/wrench": N_STEPS, "/right_ft/wrench": N_STEPS, "/odom": N_STEPS,
        "/scan": n_scans, "/cmd_vel": N_STEPS, "/ground_truth/odom": N_STEPS,
        "/walker/record": N_STEPS, "/walker/state": N_STEPS,
        "/tf": 2 * N_STEPS,  # odom -> base_link and map -> odom per step
    }
    assert written["counts"] == counts

    # Wrenches: header stamp from stamp_s on the wall clock of the run (the first stamp at
    # the wall-clock time of the open), bag time = header stamp, values and frames.
    t_ns, left = data["/left_ft/wrench"][31]
    assert t_ns == WALL_NS + 310_000_000
    assert left.header.stamp.sec == 1_700_000_000 and left.header.stamp.nanosec == 310_000_000
    assert left.header.frame_id == "left_ft"
    assert left.wrench.force.z == pytest.approx(written["push"][31])
    assert (left.wrench.force.x, left.wrench.force.y) == (0.1, GRIP_N)
    assert left.wrench.torque.z == 0.03
    _, right = data["/right_ft/wrench"][31]
    assert right.wrench.force.z == pytest.approx(written["push"][31] + 1.0)

    # Odometry: twist and pose from (x, y, yaw).
    _, odom = data["/odom"][20]
    assert odom.twist.twist.linear.x == pytest.approx(0.2)
    assert odom.twist.twist.angular.z == pytest.approx(-0.02)
    assert odom.pose.pose.position.x == pytest.approx(0.02)
    q = odom.pose.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(0.5)
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"

    _, gt = data["/ground_truth/odom"][0]
    assert gt.header.frame_id == "map"
    assert (gt.pose.pose.position.x, gt.pose.pose.position.y) == (1.0, 2.0)
    assert gt.twist.twist.linear.x == 0.3 and gt.twist.twist.angular.z == 0.1

    # Scans: float32 ranges with inf and NaN kept; header keeps the measurement time, the
    # bag time never goes backwards (the scan is written after newer wrenches).
    t_ns, scan = data["/scan"][1]
    assert scan.ranges.dtype == np.float32 and scan.ranges.size == 1081
    assert math.isinf(scan.ranges[10]) and math.isnan(scan.ranges[20])
    assert scan.ranges[0] == pytest.approx(5.0)
    assert scan.angle_max == pytest.approx(math.radians(135.0))
    header_ns = scan.header.stamp.sec * 10**9 + scan.header.stamp.nanosec
    assert header_ns == WALL_NS + 35_000_000
    assert t_ns == WALL_NS + 40_000_000

    # Commands and records agree with what the controller returned.
    for (_, twist), cmd in zip(data["/cmd_vel"], written["cmd"], strict=True):
        assert (twist.linear.x, twist.angular.z) == (cmd.u_mps, cmd.omega_radps)
    assert max(c.u_mps for c in written["cmd"]) > 0  # the push moved it
    for (_, msg), (_, state), rec in zip(data["/walker/record"], data["/walker/state"],
                                         written["records"], strict=True):
        obj = json.loads(msg.data)
        assert state.data == rec.state == obj["state"]
        assert obj["stamp"] == rec.stamp_s and obj["mode"] == rec.mode
        assert obj["u_d"] == rec.u_d and obj["omega_d"] == rec.omega_d
        assert obj["u_cmd"] == rec.command.u_mps and obj["omega_cmd"] == rec.command.omega_radps
        assert obj["F_h"] == rec.inputs.force_n and obj["tau_h"] == rec.inputs.torque_nm
        assert obj["hands_on"] is rec.inputs.hands_on
        assert obj["damping"] == rec.damping_ns_per_m
        assert (obj["alpha"], obj["beta"], obj["decided"]) == (rec.alpha, rec.beta, rec.decided)
        assert obj["selected"] == cluster_json(rec.selected)
        assert [len(lv["clusters"]) for lv in obj["levels"]] == \
            [len(lv.clusters) for lv in rec.levels]
        assert obj["gate"] == "none"
        # What the safety layer did is in the log too (SPEC 12-13).
        assert obj["blind"] is rec.blind and obj["raw_state"] == rec.raw_state
        assert obj["shield"]["reason"] == rec.shield.reason
        assert obj["u_req"] == rec.requested.u_mps
    last = json.loads(data["/walker/record"][-1][1].data)
    assert last["hands_on"] is True and len(last["levels"]) == 2
    assert all("votes" in c for lv in last["levels"] for c in lv["clusters"])
    assert " " not in data["/walker/record"][0][1].data  # compact


def test_cluster_json_carries_votes():
    c = Cluster(2.0, 0.3, 1.5, 0.29, 0.1, 0.4, 3, 20, track_id=7, votes=4.5)
    assert cluster_json(c) == {"level_radius_m": 2.0, "phi_rad": 0.3, "span_m": 1.5,
                               "kappa": 0.29, "kappa_min": 0.1, "kappa_max": 0.4,
                               "track_id": 7, "votes": 4.5}
    assert cluster_json(None) is None


def test_identify_reader_reads_a_run_log(tmp_path):
    bag = tmp_path / "forward_slow_1"
    written = write_run(bag)
    result = load_recordings([bag])
    (rec,) = result.recordings
    assert (rec.movement, rec.speed) == ("forward", "slow")
    assert rec.n_samples == N_STEPS
    np.testing.assert_allclose(rec.left_fz, written["push"])
    np.testing.assert_allclose(rec.right_fz, np.asarray(written["push"]) + 1.0)
    np.testing.assert_allclose(rec.v, [o.v_mps for o in written["odom"]])
    np.testing.assert_allclose(rec.omega, -0.02)
    np.testing.assert_allclose(rec.t, 0.01 * np.arange(N_STEPS), atol=1e-9)


def test_existing_folder_is_refused_unless_overwrite(tmp_path):
    bag = tmp_path / "run"
    write_run(bag)
    with pytest.raises(WalkerError, match=r"run: already exists"):
        RunLog(bag)
    with RunLog(bag, overwrite=True) as log:
        log.command(1.0, Command(0.5, 0.0))
    assert read_all(bag)["/cmd_vel"][0][1].linear.x == 0.5
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run.mcap"]


def test_overwrite_refuses_a_folder_that_is_not_a_bag(tmp_path):
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "thesis.txt").write_text("keep me")
    with pytest.raises(WalkerError, match="not a bag folder"):
        RunLog(folder, overwrite=True)
    assert (folder / "thesis.txt").read_text() == "keep me"


def test_exception_inside_the_block_still_leaves_a_readable_log(tmp_path):
    bag = tmp_path / "run"
    with pytest.raises(RuntimeError, match="boom"):
        with RunLog(bag) as log:
            log.command(1.0, Command(0.2, 0.1))
            log.command(1.01, Command(0.0, 0.0))
            raise RuntimeError("boom")
    assert (bag / "metadata.yaml").is_file()
    assert [m.linear.x for _, m in read_all(bag)["/cmd_vel"]] == [0.2, 0.0]


KILLED_WRITER = """
import os, signal, sys
from walker.core.messages import Command
from walker.io.runlog import RunLog
log = RunLog(sys.argv[1], flush_interval_s=0.1)
for k in range(30):  # 0.29 s of bag time: flushes after 0.1 s and 0.2 s
    log.command(1.0 + 0.01 * k, Command(0.01 * k, 0.0))
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_killed_writer_leaves_a_bag_of_what_it_flushed(tmp_path):
    # Was: no metadata.yaml and no footer until recover_run_log; now complete at every flush
    # (more in test_runlog_crash.py).
    bag = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(bag)], timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run.mcap"]
    got = [m.linear.x for _, m in read_all(bag)["/cmd_vel"]]
    # Everything up to the last flush (at 1.20 s: the message that triggered it included).
    assert got == pytest.approx([0.01 * k for k in range(21)])
    assert recover_run_log(bag).action == "complete"  # nothing to repair


def test_recover_refuses_what_is_not_a_run_log(tmp_path):
    with pytest.raises(WalkerError, match="no .mcap file"):
        recover_run_log(tmp_path)


def test_bad_stamp_and_write_after_close(tmp_path):
    log = RunLog(tmp_path / "run")
    with pytest.raises(WalkerError, match="finite seconds"):
        log.command(math.nan, Command(0.0, 0.0))
    log.close()
    log.close()  # twice is fine
    with pytest.raises(WalkerError, match="closed"):
        log.command(1.0, Command(0.0, 0.0))


@pytest.mark.parametrize("module, package", [("rosbags.typesys", "rosbags"),
                                             ("mcap.records", "mcap")])
def test_missing_rosbags_or_mcap_says_how_to_install(tmp_path, monkeypatch, module, package):
    # rosbags serialises the messages (rosbags.rosbag2 is no longer needed), mcap writes them.
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(WalkerError, match=rf"writing a run log needs the '{package}' package, "
                       r".*install it with: pip install 'walker\[ros\]'"):
        RunLog(tmp_path / "run")
    assert not (tmp_path / "run").exists()
