"""How the run log writes its bag: public APIs only, a complete file after every flush."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from walker.core.messages import Command, LaserScan

pytest.importorskip("rosbags")
pytest.importorskip("mcap")
import rosbags.rosbag2  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from walker.io.runlog import TOPICS, RunLog  # noqa: E402

T0 = 100.0


def test_the_run_log_does_not_drive_rosbags_writer(tmp_path, monkeypatch):
    """rosbags serialises the messages (its public typestore); the file is walker's own, so
    no flush reaches into the internals of rosbags' writer."""

    class NoWriter:
        def __init__(self, *args, **kwargs):
            raise AssertionError("the run log must not use rosbags.rosbag2.Writer")

    monkeypatch.setattr(rosbags.rosbag2, "Writer", NoWriter)
    monkeypatch.setattr(rosbags.rosbag2.writer, "Writer", NoWriter)
    with RunLog(tmp_path / "run", flush_interval_s=0.05) as log:
        for k in range(20):
            log.command(T0 + 0.01 * k, Command(0.01 * k, 0.0))
    with AnyReader([tmp_path / "run"]) as reader:
        assert reader.message_count == 20


def scan(stamp: float) -> LaserScan:
    ranges = np.linspace(0.5, 10.0, 1081)
    return LaserScan(stamp, -math.radians(135.0), math.radians(0.25), 0.06, 20.0, ranges)


def test_a_long_stretch_without_flush_is_written_in_bounded_chunks(tmp_path):
    """flush_interval_s=None: messages still go to the file once a chunk holds about 1 MiB,
    and the file on disk is complete each time."""
    bag = tmp_path / "run"
    log = RunLog(bag, flush_interval_s=None)
    for k in range(800):  # 800 scans of 1081 float32 ranges: about 3.5 MB
        log.scan(scan(T0 + 0.025 * k))
    size = log.mcap_path.stat().st_size
    assert size > 2_000_000
    with log.mcap_path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) >= 2
        assert all(c.uncompressed_size <= 1_200_000 for c in summary.chunk_indexes)
        n_on_disk = summary.statistics.message_count
        assert n_on_disk == sum(1 for _ in reader.iter_messages())
    assert 500 < n_on_disk < 800
    log.close()
    with AnyReader([bag]) as reader:
        assert reader.message_count == 800


def test_metadata_yaml_is_written_at_open_and_kept_current(tmp_path):
    bag = tmp_path / "run"
    log = RunLog(bag, flush_interval_s=0.1)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["run.mcap"] and meta["message_count"] == 0
    for k in range(25):  # flushes after 0.1 s and 0.2 s of run time
        log.command(T0 + 0.01 * k, Command(0.0, 0.0))
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 21
    (topic,) = meta["topics_with_message_count"]
    assert topic["topic_metadata"]["name"] == "/cmd_vel" and topic["message_count"] == 21
    assert topic["topic_metadata"]["type"] == TOPICS["/cmd_vel"]
    assert topic["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert meta["duration"]["nanoseconds"] == 200_000_000
    log.close()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 25
    assert meta["files"][0]["path"] == "run.mcap" and meta["files"][0]["message_count"] == 25
    assert int(meta["custom_data"]["walker.wall_start_ns"]) == pytest.approx(
        log.wall_start_s * 1e9, abs=1e3)
    assert int(meta["custom_data"]["walker.stamp_origin_ns"]) == round(T0 * 1e9)


def test_a_failed_flush_keeps_the_last_complete_bag_and_the_next_flush_recovers(tmp_path,
                                                                                 monkeypatch):
    """A write error in the middle of a flush (a full disk): that chunk's messages are lost,
    the topics it declared are not, and the next flush leaves a complete bag again."""
    import os

    from walker.core.messages import Odometry
    from walker.errors import WalkerError
    from walker.io.log_recover import recover_run_log

    bag = tmp_path / "run"
    log = RunLog(bag, flush_interval_s=None)
    log.command(T0, Command(0.1, 0.0))
    log.flush()
    real = os.pwrite
    calls = {"n": 0}

    def failing(fd, data, offset):
        calls["n"] += 1
        if calls["n"] == 2:  # after the end was unsealed, while the chunk goes in
            raise OSError(28, "No space left on device")
        return real(fd, data, offset)

    monkeypatch.setattr(os, "pwrite", failing)
    log.command(T0 + 0.01, Command(0.2, 0.0))
    log.odometry(Odometry(T0 + 0.01, v_mps=0.5, omega_radps=0.0))  # /odom and /tf: new topics
    with pytest.raises(WalkerError, match="No space left"):
        log.flush()
    monkeypatch.setattr(os, "pwrite", real)
    log.command(T0 + 0.02, Command(0.3, 0.0))
    log.odometry(Odometry(T0 + 0.02, v_mps=0.6, omega_radps=0.0))
    log.flush()
    with AnyReader([bag]) as reader:
        got = {}
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert [m.linear.x for m in got["/cmd_vel"]] == [0.1, 0.3]
    assert [m.twist.twist.linear.x for m in got["/odom"]] == [0.6]
    assert recover_run_log(bag).action == "complete"
    log.close()
