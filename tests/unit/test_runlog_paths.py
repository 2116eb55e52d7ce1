"""The planner's paths in the run log (`/walker/paths`, SPEC 17.2): line strips of the cluster
paths in base_link, the selected one drawn over them, a DELETEALL before each plan."""

from __future__ import annotations

import math

import pytest

from walker.core.messages import Pose2D

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.interfaces import QosDurability  # noqa: E402

from walker.io.runlog import TOPIC_PATHS, TOPICS, VIEW_TOPICS, RunLog  # noqa: E402

# A fork: a 1.2 m pillar 2.2 m ahead of the lidar; the far level sees a way past it on each
# side (two clusters), the near level one way ahead (map frame = robot frame at the start).
FORK = [(2.6, -0.6, 4.5, 0.6)]
LINE_STRIP, DELETEALL = 4, 3


def planned_records(driver, make_box_map):
    d = driver(make_box_map(FORK), Pose2D(0.0, 0.0, 0.0))
    d.grip()
    records = [r for r in d.push(20.0, seconds=1.0) if r.planned]
    assert records and any(len(level.clusters) > 1 for r in records for level in r.levels)
    return records


def read_paths(bag):
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == TOPIC_PATHS]
        assert [c.msgtype for c in connections] == [VIEW_TOPICS[TOPIC_PATHS]]
        return [(t, reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages(connections=connections)]


def test_paths_are_line_strips_in_base_link_ending_on_their_level_circle(
        tmp_path, driver, make_box_map):
    records = planned_records(driver, make_box_map)
    with RunLog(tmp_path / "run", wall_start_s=1_700_000_000.0) as log:
        for rec in records:
            log.paths(rec)
        assert log.counts() == {TOPIC_PATHS: len(records)}
    assert TOPIC_PATHS not in TOPICS  # the loop writes it, not `record`: see LogFanOut
    messages = read_paths(tmp_path / "run")
    assert len(messages) == len(records)
    for (t_ns, array), rec in zip(messages, records, strict=True):
        first, *strips = array.markers
        assert first.action == DELETEALL  # the previous plan's paths go
        assert t_ns == first.header.stamp.sec * 10**9 + first.header.stamp.nanosec
        by_ns: dict[str, list] = {}
        for m in strips:
            assert m.type == LINE_STRIP and m.header.frame_id == "base_link"
            assert len(m.points) == 12 and m.scale.x > 0
            by_ns.setdefault(m.ns, []).append(m)
        for li, level in enumerate(rec.levels):
            drawn = by_ns.pop(f"level{li}", [])
            assert [m.id for m in drawn] == list(range(len(level.clusters)))
            for m, cluster in zip(drawn, level.clusters, strict=True):
                # Every arc-line path runs from the robot to the point of its level's circle
                # at the cluster angle (SPEC 5).
                start, end = m.points[0], m.points[-1]
                assert (start.x, start.y) == (0.0, 0.0)
                assert end.x == pytest.approx(level.radius_m * math.cos(cluster.phi_rad), abs=1e-9)
                assert end.y == pytest.approx(level.radius_m * math.sin(cluster.phi_rad), abs=1e-9)
        selected = by_ns.pop("selected", [])
        if rec.selected is None:
            assert selected == []
        else:
            (sel,) = selected
            phi, radius = rec.selected.phi_rad, rec.selected.level_radius_m
            assert (sel.points[-1].x, sel.points[-1].y) == pytest.approx(
                (radius * math.cos(phi), radius * math.sin(phi)), abs=1e-9)
            assert sel.scale.x > max(m.scale.x for m in strips if m.ns != "selected")
        assert set(by_ns) <= {"tight"}


def test_a_plan_without_clusters_clears_the_view(tmp_path, driver, make_box_map):
    # A wall 0.4 m ahead of the lidar: idle, no cluster in either level.
    d = driver(make_box_map([(0.8, -5.0, 1.0, 5.0)]), Pose2D(0.0, 0.0, 0.0))
    d.grip()
    rec = [r for r in d.push(20.0, seconds=0.5) if r.planned][-1]
    assert not rec.clusters and rec.selected is None
    with RunLog(tmp_path / "run") as log:
        log.paths(rec)
    ((_, array),) = read_paths(tmp_path / "run")
    assert [m.action for m in array.markers if m.ns != "tight"] == [DELETEALL]


def test_the_laser_mount_is_a_latched_static_transform(tmp_path):
    with RunLog(tmp_path / "run", laser_mount=Pose2D(0.4, 0.05, math.pi / 2)) as log:
        assert log.counts() == {"/tf_static": 1}
    with AnyReader([tmp_path / "run"]) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/tf_static"]
        (qos,) = conn.ext.offered_qos_profiles
        assert qos.durability == QosDurability.TRANSIENT_LOCAL
        ((_, _, raw),) = list(reader.messages(connections=[conn]))
        (tf,) = reader.deserialize(raw, conn.msgtype).transforms
    assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "laser")
    assert (tf.transform.translation.x, tf.transform.translation.y) == (0.4, 0.05)
    q = tf.transform.rotation
    assert (q.x, q.y) == (0.0, 0.0) and 2 * math.atan2(q.z, q.w) == pytest.approx(math.pi / 2)
