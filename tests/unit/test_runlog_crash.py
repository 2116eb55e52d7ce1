"""A run log whose writer was killed (SIGKILL, SIGTERM) is still a bag, up to its last flush.

The writer is a real process (`python -c`), killed by the test after it said which messages it
flushed. The folder is then read as it was left: by rosbags (`Reader`, `AnyReader`), by the
official MCAP reader (`mcap.reader.make_reader`, decoding with `mcap_ros2`) and by `walker
identify`'s reader. Damage that a kill in the middle of a flush can leave is repaired by
`recover_run_log` (`walker log recover`).
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rosbags")
pytest.importorskip("mcap")
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402

from walker.core.messages import Command, Odometry, Wrench  # noqa: E402
from walker.errors import WalkerError  # noqa: E402
from walker.io.log_recover import recover_run_log  # noqa: E402
from walker.io.runlog import RunLog  # noqa: E402
from walker.learn.recordings import load_recordings  # noqa: E402

T0 = 1000.0  # s, a monotonic-clock-like origin
N_FLUSHED = 43  # steps written and flushed before the kill
N_PENDING = 7  # steps written after the last flush, lost with the process

WRITER = """
import sys, time
from walker.core.messages import Command, Odometry, Wrench
from walker.io.runlog import RunLog

def step(log, k):
    t = 1000.0 + 0.01 * k
    log.wrenches(t, Wrench(t, (0.0, 4.0, 10.0 + k), (0.0, 0.0, 0.0)),
                 Wrench(t, (0.0, 4.0, 11.0 + k), (0.0, 0.0, 0.0)))
    log.odometry(Odometry(t, v_mps=0.01 * k, omega_radps=0.0, x_m=0.001 * k, y_m=0.0,
                          yaw_rad=0.0))
    log.command(t, Command(0.01 * k, 0.0))

log = RunLog(sys.argv[1], flush_interval_s=None)  # flushed only where this script says
n_flushed, n_pending = int(sys.argv[2]), int(sys.argv[3])
for k in range(n_flushed):
    step(log, k)
    if k % 10 == 9:
        log.flush()
log.flush()
for k in range(n_flushed, n_flushed + n_pending):
    step(log, k)
print("flushed", flush=True)
time.sleep(600)
"""


def step_values(n: int) -> list[float]:
    return [0.01 * k for k in range(n)]


def killed_log(tmp_path: Path, sig: int) -> Path:
    """A run log whose writer got `sig` after flushing N_FLUSHED steps (and writing more)."""
    bag = tmp_path / "forward_slow_1"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(bag), str(N_FLUSHED),
                             str(N_PENDING)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "flushed"
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == -sig
    finally:
        proc.kill()
        proc.wait()
    return bag


def mcap_messages(path: Path, topic: str) -> list:
    """(log time, decoded message) of `topic` read with the official MCAP reader."""
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_killed_writer_leaves_a_bag_readable_up_to_its_last_flush(tmp_path, sig):
    bag = killed_log(tmp_path, sig)
    assert sorted(p.name for p in bag.iterdir()) == ["forward_slow_1.mcap", "metadata.yaml"]

    # rosbags' own reader, through metadata.yaml: every flushed message, nothing after.
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/cmd_vel"] == N_FLUSHED and counts["/left_ft/wrench"] == N_FLUSHED
        assert sum(1 for _ in reader.messages()) == sum(counts.values())
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/cmd_vel"]
        got = [reader.deserialize(raw, c.msgtype).linear.x
               for c, _, raw in reader.messages(connections=conns)]
        assert reader.message_count == sum(counts.values())
    assert got == pytest.approx(step_values(N_FLUSHED))

    # The official MCAP reader, through the file's own index (CRCs checked), and decoded with
    # the message definitions stored in the file.
    cmd = mcap_messages(bag / "forward_slow_1.mcap", "/cmd_vel")
    assert [d.linear.x for _, d in cmd] == pytest.approx(step_values(N_FLUSHED))
    wrench = mcap_messages(bag / "forward_slow_1.mcap", "/left_ft/wrench")
    assert [d.wrench.force.z for _, d in wrench] == pytest.approx(
        [10.0 + k for k in range(N_FLUSHED)])

    # `walker identify` reads it as a demonstration, on the run's own time base.
    (rec,) = load_recordings([bag]).recordings
    assert rec.n_samples == N_FLUSHED
    assert rec.t[-1] == pytest.approx(0.01 * (N_FLUSHED - 1), abs=1e-9)
    assert rec.left_fz[-1] == pytest.approx(10.0 + N_FLUSHED - 1)

    # Nothing to repair.
    result = recover_run_log(bag)
    assert result.action == "complete" and result.message_count == sum(counts.values())


def test_every_flush_leaves_a_complete_bag_while_the_writer_runs(tmp_path):
    bag = tmp_path / "run"
    log = RunLog(bag, flush_interval_s=None)
    for n in (1, 5, 12):
        while log.counts().get("/cmd_vel", 0) < n:
            k = log.counts().get("/cmd_vel", 0)
            log.command(T0 + 0.01 * k, Command(0.01 * k, 0.0))
        log.flush()
        cmd = mcap_messages(bag / "run.mcap", "/cmd_vel")
        assert [d.linear.x for _, d in cmd] == pytest.approx(step_values(n))
        with AnyReader([bag]) as reader:
            assert reader.message_count == n
    log.close()


def data_end(mcap: Path) -> int:
    """Where the data section of a complete run log file ends: after its last chunk and that
    chunk's message indexes (where the next flush starts writing)."""
    with mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.chunk_indexes
    return max(c.chunk_start_offset + c.chunk_length + c.message_index_length
               for c in summary.chunk_indexes)


def damage(mcap: Path, how: str) -> None:
    """Leave the file as a kill in the middle of a flush could leave it."""
    data = bytearray(mcap.read_bytes())
    end = data_end(mcap)
    data[-8:] = bytes(8)  # a flush first unseals the end, so a half-written tail never reads
    if how == "chunk cut short":  # the new chunk written only in part: it runs past the end
        record = b"\x06" + (len(data) + 10_000).to_bytes(8, "little") + b"\x01" * 100
        data[end:end + len(record)] = record
    elif how == "chunk over stale bytes":  # a chunk header whose body is the old tail
        size = 200
        body = (size - 40).to_bytes(8, "little")
        record = (b"\x06" + size.to_bytes(8, "little") + bytes(16) + body  # times, size
                  + (0xDEADBEEF).to_bytes(4, "little") + bytes(4) + body)  # crc, "", records
        data[end:end + len(record)] = record
    elif how == "cut in the summary":  # cut before the end, no footer
        del data[-60:]
    mcap.write_bytes(bytes(data))


@pytest.mark.parametrize("how", ["end unsealed", "chunk cut short", "chunk over stale bytes",
                                 "cut in the summary"])
def test_recover_rebuilds_a_bag_damaged_in_the_middle_of_a_flush(tmp_path, how):
    bag = tmp_path / "forward_slow_1"
    n = 20
    log = RunLog(bag, flush_interval_s=None)
    for k in range(n):
        log.wrenches(T0 + 0.01 * k, Wrench(0.0, (0, 0, 10.0 + k), (0, 0, 0)),
                     Wrench(0.0, (0, 0, 11.0 + k), (0, 0, 0)))
        log.odometry(Odometry(T0 + 0.01 * k, v_mps=0.01 * k, omega_radps=0.0))
        log.command(T0 + 0.01 * k, Command(0.01 * k, 0.0))
        if k % 5 == 4:
            log.flush()
    damage(log.mcap_path, how)
    with pytest.raises(Exception, match="magic|footer"):  # no footer: unreadable as it is
        with AnyReader([bag]) as reader:
            list(reader.messages())
    result = recover_run_log(bag)
    assert result.action == "rebuilt" and result.topics["/cmd_vel"] == n
    assert result.topics["/left_ft/wrench"] == n and result.bytes_dropped > 0
    assert sorted(p.name for p in bag.iterdir()) == ["forward_slow_1.mcap", "metadata.yaml"]
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/cmd_vel"]
        got = [reader.deserialize(raw, c.msgtype).linear.x
               for c, _, raw in reader.messages(connections=conns)]
    assert got == pytest.approx(step_values(n))
    assert [d.linear.x for _, d in mcap_messages(bag / "forward_slow_1.mcap", "/cmd_vel")] == \
        pytest.approx(step_values(n))
    (rec,) = load_recordings([bag]).recordings
    assert rec.n_samples == n
    assert recover_run_log(bag).action == "complete"


def test_recover_keeps_the_complete_chunks_of_a_file_without_footer_or_metadata(tmp_path):
    """As a killed writer of an earlier walker left it: chunks, a chunk cut short, no summary,
    no footer and no metadata.yaml."""
    bag = tmp_path / "run"
    log = RunLog(bag, flush_interval_s=None)
    for k in range(30):
        log.command(T0 + 0.01 * k, Command(0.01 * k, 0.0))
        if k == 19:
            log.flush()
            end = data_end(log.mcap_path)
    log.close()
    data = log.mcap_path.read_bytes()
    log.mcap_path.write_bytes(data[:end] + b"\x06" + (5000).to_bytes(8, "little") + bytes(50))
    (bag / "metadata.yaml").unlink()
    result = recover_run_log(bag)
    assert result.action == "rebuilt" and result.topics == {"/cmd_vel": 20}
    with AnyReader([bag]) as reader:
        got = [reader.deserialize(raw, c.msgtype).linear.x for c, _, raw in reader.messages()]
    assert got == pytest.approx(step_values(20))


def test_recover_rewrites_a_stale_metadata_yaml(tmp_path):
    """A kill between the metadata.yaml of a flush and its MCAP tail: the file is complete,
    metadata.yaml promises more; recovery rewrites it from the file's index."""
    bag = tmp_path / "run"
    with RunLog(bag) as log:
        for k in range(10):
            log.command(T0 + 0.01 * k, Command(0.01 * k, 0.0))
    text = (bag / "metadata.yaml").read_text()
    assert "message_count: 10" in text
    (bag / "metadata.yaml").write_text(text.replace("message_count: 10", "message_count: 12"))
    result = recover_run_log(bag)
    assert result.action == "reindexed" and result.topics == {"/cmd_vel": 10}
    with Reader(bag) as reader:
        assert reader.message_count == 10
    (bag / "metadata.yaml").unlink()
    assert recover_run_log(bag).action == "reindexed"
    with Reader(bag) as reader:
        assert [c.msgcount for c in reader.connections] == [10]
        assert len(list(reader.messages())) == 10


@pytest.mark.parametrize("setup, needle", [
    ("empty folder", "no .mcap file"),
    ("not mcap", "not an MCAP file"),
    ("missing", "no such folder"),
])
def test_recover_refuses_what_is_not_a_run_log(tmp_path, setup, needle):
    folder = tmp_path / "thing"
    if setup != "missing":
        folder.mkdir()
    if setup == "not mcap":
        (folder / "thing.mcap").write_bytes(b"hello world, not an mcap" * 3)
    with pytest.raises(WalkerError, match=needle):
        recover_run_log(folder)
    if setup == "not mcap":
        assert (folder / "thing.mcap").read_bytes().startswith(b"hello")  # left alone
