"""Run log /tf, /map and wall-clock stamps (walker.io.runlog; CONTRACTS.md "Run logs")."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml

from walker.core.messages import Command, Odometry, Pose2D, Wrench
from walker.world.maps import OccupancyMap

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.interfaces import QosDurability, QosHistory, QosReliability  # noqa: E402

from walker.io.runlog import RunLog  # noqa: E402
from walker.learn.recordings import load_recordings  # noqa: E402

WALL = 1_700_000_000.25  # s since 1970: the wall clock when the log opened
WALL_NS = 1_700_000_000_250_000_000
T0 = 5000.0  # s: the loop's own clock (monotonic, or simulated time)
N = 30


def small_map() -> OccupancyMap:
    occupied = np.zeros((3, 4), dtype=bool)
    unknown = np.zeros((3, 4), dtype=bool)
    occupied[0, 1] = occupied[2, 3] = True
    unknown[1, 0] = True
    return OccupancyMap(occupied, unknown, 0.05, Pose2D(-1.0, -2.0, 0.3))


def read(path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, t_ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
        out["__connections__"] = list(reader.connections)
    return out


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def write(path, **kwargs) -> None:
    with RunLog(path, wall_start_s=WALL, **kwargs) as log:
        for k in range(N):
            t = T0 + 0.01 * k
            log.wrenches(t, Wrench(t, (0.0, 4.0, 10.0), (0, 0, 0)),
                         Wrench(t, (0.0, 4.0, 11.0), (0, 0, 0)))
            log.odometry(Odometry(t, v_mps=0.2, omega_radps=0.1, x_m=0.002 * k, y_m=0.001 * k,
                                  yaw_rad=0.5 + 0.01 * k))
            log.ground_truth(t, Pose2D(3.0 + 0.002 * k, 4.0, 1.0 + 0.01 * k), 0.2, 0.1)
            log.command(t, Command(0.2, 0.1))


def test_stamps_are_wall_clock_from_the_open_plus_the_run_time(tmp_path):
    write(tmp_path / "run")
    data = read(tmp_path / "run")
    for topic in ("/left_ft/wrench", "/odom", "/ground_truth/odom"):
        stamps = [stamp_ns(m.header) for _, m in data[topic]]
        assert stamps == [WALL_NS + k * 10_000_000 for k in range(N)]
    assert [t for t, _ in data["/cmd_vel"]] == [WALL_NS + k * 10_000_000 for k in range(N)]
    # A header stamp is in 1970 + 53 years, not at 5000 s.
    first = data["/odom"][0][1].header.stamp
    assert (first.sec, first.nanosec) == (1_700_000_000, 250_000_000)


def test_wall_start_defaults_to_the_clock_at_open(tmp_path):
    before = time.time()
    log = RunLog(tmp_path / "run")
    after = time.time()
    assert before <= log.wall_start_s <= after
    log.command(T0, Command(0.0, 0.0))
    log.command(T0 + 2.5, Command(0.0, 0.0))
    log.close()
    t_ns = [t for t, _ in read(tmp_path / "run")["/cmd_vel"]]
    assert t_ns[1] - t_ns[0] == 2_500_000_000
    assert before - 1e-3 <= t_ns[0] * 1e-9 <= after + 1e-3
    assert log.stamp_origin_s == T0


def test_tf_carries_odom_to_base_link_and_map_to_odom(tmp_path):
    write(tmp_path / "run")
    data = read(tmp_path / "run")
    tf = [(t, m) for t, msg in data["/tf"] for m in msg.transforms]
    odom_base = [m for _, m in tf if (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")]
    map_odom = [m for _, m in tf if (m.header.frame_id, m.child_frame_id) == ("map", "odom")]
    assert len(odom_base) == N and len(map_odom) == N
    for k, (a, b) in enumerate(zip(odom_base, map_odom, strict=True)):
        assert stamp_ns(a.header) == stamp_ns(b.header) == WALL_NS + k * 10_000_000
        tr = a.transform.translation
        assert (tr.x, tr.y, tr.z) == pytest.approx((0.002 * k, 0.001 * k, 0.0))
        assert yaw(a.transform.rotation) == pytest.approx(0.5 + 0.01 * k)
        # map -> odom composed with odom -> base_link is the true pose in the map.
        th = yaw(b.transform.rotation)
        bx, by = b.transform.translation.x, b.transform.translation.y
        x = bx + math.cos(th) * tr.x - math.sin(th) * tr.y
        y = by + math.sin(th) * tr.x + math.cos(th) * tr.y
        assert (x, y) == pytest.approx((3.0 + 0.002 * k, 4.0))
        assert th + yaw(a.transform.rotation) == pytest.approx(1.0 + 0.01 * k)


def test_no_ground_truth_no_map_to_odom(tmp_path):
    with RunLog(tmp_path / "run", wall_start_s=WALL) as log:
        log.odometry(Odometry(T0, v_mps=0.0, omega_radps=0.0))
        log.ground_truth(T0, Pose2D(1.0, 1.0, 0.0), 0.0, 0.0)  # before any odometry: no tf
    frames = [(m.header.frame_id, m.child_frame_id)
              for _, msg in read(tmp_path / "run")["/tf"] for m in msg.transforms]
    assert frames == [("odom", "base_link"), ("map", "odom")]
    with RunLog(tmp_path / "run2", wall_start_s=WALL) as log:
        log.ground_truth(T0, Pose2D(1.0, 1.0, 0.0), 0.0, 0.0)
        log.odometry(Odometry(T0, v_mps=0.0, omega_radps=0.0))
    frames = [(m.header.frame_id, m.child_frame_id)
              for _, msg in read(tmp_path / "run2")["/tf"] for m in msg.transforms]
    assert frames == [("odom", "base_link")]


def check_map(data, stamp: int) -> None:
    ((t_ns, grid),) = data["/map"]
    assert t_ns == stamp and stamp_ns(grid.header) == stamp
    assert grid.header.frame_id == "map"
    info = grid.info
    assert (info.width, info.height) == (4, 3)
    assert info.resolution == pytest.approx(0.05)
    assert (info.origin.position.x, info.origin.position.y) == (-1.0, -2.0)
    assert yaw(info.origin.orientation) == pytest.approx(0.3)
    assert info.map_load_time.sec * 1_000_000_000 + info.map_load_time.nanosec == stamp
    # Row-major from the lower-left cell (row 0 is the lowest y): free 0, occupied 100,
    # unknown -1 (nav_msgs/OccupancyGrid).
    assert grid.data.tolist() == [0, 100, 0, 0,
                                  -1, 0, 0, 0,
                                  0, 0, 0, 100]
    (conn,) = [c for c in data["__connections__"] if c.topic == "/map"]
    (qos,) = conn.ext.offered_qos_profiles
    assert qos.durability == QosDurability.TRANSIENT_LOCAL
    assert qos.reliability == QosReliability.RELIABLE
    assert (qos.history, qos.depth) == (QosHistory.KEEP_LAST, 1)


def test_map_given_at_open_is_latched_at_the_start(tmp_path):
    write(tmp_path / "run", occupancy_map=small_map())
    data = read(tmp_path / "run")
    check_map(data, WALL_NS)
    meta = yaml.safe_load((tmp_path / "run" / "metadata.yaml").read_text())
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"]
              for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]}
    (profile,) = topics["/map"]["offered_qos_profiles"]
    assert profile["durability"] == "transient_local" and profile["reliability"] == "reliable"
    assert topics["/map"]["type"] == "nav_msgs/msg/OccupancyGrid"
    assert topics["/tf"]["type"] == "tf2_msgs/msg/TFMessage"
    assert topics["/odom"]["offered_qos_profiles"] == []


def test_map_method_writes_it_at_its_stamp(tmp_path):
    with RunLog(tmp_path / "run", wall_start_s=WALL) as log:
        log.command(T0, Command(0.0, 0.0))
        log.map(small_map(), stamp_s=T0 + 0.5)
        log.command(T0 + 1.0, Command(0.0, 0.0))
    check_map(read(tmp_path / "run"), WALL_NS + 500_000_000)


def test_identify_reads_a_log_on_the_wall_clock(tmp_path):
    bag = tmp_path / "forward_slow_1"
    write(bag, occupancy_map=small_map())
    (rec,) = load_recordings([bag]).recordings
    assert rec.n_samples == N
    np.testing.assert_allclose(rec.t, 0.01 * np.arange(N), atol=1e-9)
    np.testing.assert_allclose(rec.v, 0.2)
