"""SCIP 2.0 client against the TCP emulator (walker.hardware.hokuyo; SPEC 11)."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from walker.errors import HardwareError
from walker.hardware.emulators.scip import ScipEmulator, data_block, step_angles, synthetic_room
from walker.hardware.hokuyo import (
    HokuyoLidar,
    HokuyoSettings,
    ScipChecksumError,
    ScipGeometry,
    ScipSplitter,
    TimestampUnwrapper,
    decode_ranges,
    decode_scip,
    encode_scip,
    missing_scans,
    parse_message,
    ranges_to_metres,
    scip_checksum,
    scip_status_message,
)
from walker.hardware.interfaces import Lidar

pytestmark = pytest.mark.timeout(20)

# Checksums computed by hand: e.g. "DMIN:20" sums to 452, 452 & 0x3F = 4, + 0x30 = '4'.
PP_ANSWER = (b"PP\n00P\nMODL:UST-20LX;E\nDMIN:20;4\nDMAX:60000;J\nARES:1440;^\n"
             b"AMIN:0;?\nAMAX:1080;Z\nAFRT:540;0\nSCAN:2400;U\n")


# ---- codec ---------------------------------------------------------------------------------
def test_checksum_and_encodings_by_hand():
    assert chr(scip_checksum(b"00")) == "P"  # (0x30 + 0x30) & 0x3F + 0x30
    assert chr(scip_checksum(b"99")) == "b"
    assert chr(scip_checksum(b"DMIN:20")) == "4"  # the ';' is not summed
    # 3-character value 1234 mm: 1234 = 0b010011_010010 -> '0', 0x30+19, 0x30+18
    assert encode_scip(1234, 3) == b"0CB"
    assert decode_scip(b"0CB") == 1234
    assert decode_scip(b"1Dh") == (1 << 12) | (20 << 6) | 56
    assert decode_scip(encode_scip(2**24 - 1, 4)) == 2**24 - 1
    block = b"".join(encode_scip(v, 3) for v in (0, 1, 20, 65535, 262143))
    assert decode_ranges(block).tolist() == [0, 1, 20, 65535, 262143]


def test_pp_geometry():
    msg = parse_message(PP_ANSWER.rstrip(b"\n"))
    g = ScipGeometry.from_pp(msg)
    assert (g.model, g.dmin_mm, g.dmax_mm, g.ares, g.amin, g.amax, g.afrt, g.scan_rpm) == (
        "UST-20LX", 20, 60000, 1440, 0, 1080, 540, 2400)
    assert g.scan_period_s == pytest.approx(0.025)


def test_checksum_error_detected():
    values = b"".join(encode_scip(1000 + i, 3) for i in range(40))
    good = b"MD0000003901000\n99b\n0000" + bytes([scip_checksum(b"0000")]) + b"\n" + \
        data_block(values)
    msg = parse_message(good.rstrip(b"\n"))
    assert decode_ranges(b"".join(msg.lines[1:])).tolist() == list(range(1000, 1040))
    bad = bytearray(good)
    bad[good.index(b"\n", 25) - 3] ^= 0x01  # flip a bit inside the first data line
    with pytest.raises(ScipChecksumError):
        parse_message(bytes(bad).rstrip(b"\n"))


def test_splitter_one_byte_and_coalesced():
    stream = PP_ANSWER + b"\n" + b"QT\n00P\n\n" + PP_ANSWER + b"\n"
    one = ScipSplitter()
    got = []
    for b in stream:
        got += one.feed(bytes([b]))
    assert len(got) == 3 and got[1] == b"QT\n00P"
    assert ScipSplitter().feed(stream) == got


def test_timestamp_unwrap():
    u = TimestampUnwrapper(24)
    seq = [(2**24 - 50 + 25 * i) % 2**24 for i in range(6)]
    assert [u.update(v) for v in seq] == [2**24 - 50 + 25 * i for i in range(6)]


def test_ranges_to_metres_codes():
    raw = np.array([0, 1, 2, 19, 20, 1500, 25000])
    out = ranges_to_metres(raw, dmin_mm=20, range_max_m=20.0)
    assert math.isinf(out[0]) and math.isinf(out[1])  # no return
    assert math.isnan(out[2]) and math.isnan(out[3])  # error codes
    assert out[4] == 0.02 and out[5] == 1.5
    assert math.isinf(out[6])  # beyond the rated range


def test_status_messages():
    assert "smaller than the starting step" in scip_status_message("MD0000108001000", "05")
    assert "hardware trouble" in scip_status_message("MD", "55")
    assert "undefined command" in scip_status_message("XX", "0E")


# ---- client against the emulator ----------------------------------------------------------
def _settings(emu: ScipEmulator, **kw) -> HokuyoSettings:
    base = dict(host=emu.host, port=emu.port, stall_timeout_s=0.15, backoff_initial_s=0.02,
                backoff_max_s=0.2, open_timeout_s=2.0, connect_timeout_s=0.5)
    base.update(kw)
    return HokuyoSettings(**base)


@pytest.fixture
def emulator():
    emu = ScipEmulator(max_lifetime_s=15).start()
    yield emu
    emu.stop()


def test_happy_path_geometry_and_ranges(emulator):
    with HokuyoLidar(_settings(emulator)) as lidar:
        assert isinstance(lidar, Lidar)
        assert emulator.commands[:6] == ["QT", "PP", "TM0", "TM1", "TM2", "MD0000108001000"]
        scan = lidar.wait_for_scan(lidar.sequence)
        assert scan.n_beams == 1081
        assert scan.angle_min == pytest.approx(-math.radians(135))
        assert scan.angle_increment == pytest.approx(math.radians(0.25))
        assert (scan.range_min, scan.range_max) == (0.06, 20.0)
        expected = np.round(synthetic_room() * 1000) / 1000
        assert np.allclose(scan.ranges, expected)
        assert np.allclose(scan.angles, step_angles())
        assert scan.ranges[540] == pytest.approx(4.0)  # straight ahead: the x_max wall
        assert 0 <= time.monotonic() - scan.stamp_s < 0.2
        before = lidar.sequence
        second = lidar.wait_for_scan(before + 3)
        assert second.stamp_s > scan.stamp_s
    assert emulator.commands[-1] == "QT"  # stopped on close (the client waits for the answer)


def test_no_return_and_error_codes_from_the_source():
    def source(t):
        r = synthetic_room()
        r[100] = math.inf
        r[200] = math.nan
        return r

    with ScipEmulator(source, max_lifetime_s=10) as emu, HokuyoLidar(_settings(emu)) as lidar:
        scan = lidar.wait_for_scan()
        assert math.isinf(scan.ranges[100]) and math.isnan(scan.ranges[200])
        assert np.isfinite(scan.ranges[300])


def test_one_byte_chunks(emulator):
    with HokuyoLidar(_settings(emulator, stall_timeout_s=1.0)) as lidar:
        emulator.one_byte_writes = True
        seq = lidar.sequence
        scan = lidar.wait_for_scan(seq + 2, timeout_s=5)
        emulator.one_byte_writes = False
        assert scan.n_beams == 1081 and lidar.counters().bad_frames == 0


def test_coalesced_scans(emulator):
    # A long stall timeout: a loaded machine must not turn this into a reconnect test.
    with HokuyoLidar(_settings(emulator, stall_timeout_s=1.0)) as lidar:
        lidar.wait_for_scan(lidar.sequence)
        sent, seq = emulator.scans_sent, lidar.sequence
        emulator.coalesce_next(2)
        lidar.wait_for_scan(seq + 6, timeout_s=2)
        c = lidar.counters()
        # Two scans in one segment lose nothing; only slots a loaded machine made the
        # emulator skip may show up as drops.
        assert c.bad_frames == 0 and c.dropped_frames <= emulator.scans_skipped
        assert lidar.sequence - seq >= emulator.scans_sent - sent - 1


def test_bad_checksum_dropped_and_counted(emulator):
    # SPEC 11.1, resolution 6: a scan rejected for its checksum arrived, so it is a bad frame,
    # not also a dropped one. The emulator stamps scans on a fixed grid and counts the slots it
    # had to skip when the machine is loaded: the only gaps a client may count as drops.
    with HokuyoLidar(_settings(emulator, stall_timeout_s=1.0)) as lidar:
        lidar.wait_for_scan()
        seq = lidar.sequence
        emulator.corrupt_next(2)
        lidar.wait_for_scan(seq + 4, timeout_s=2)
        c = lidar.counters()
        assert c.bad_frames == 2 and c.reconnects == 0
        assert c.dropped_frames <= emulator.scans_skipped


def test_missing_scans_from_stamp_gaps():
    assert missing_scans(25.0, 25.0) == 0
    assert missing_scans(50.0, 25.0) == 1  # one scan never arrived
    assert missing_scans(50.0, 25.0, rejected=1) == 0  # it arrived, with a bad checksum
    assert missing_scans(100.0, 25.0, rejected=1) == 2


def test_stall_detected_then_reconnect_with_backoff(emulator):
    with HokuyoLidar(_settings(emulator)) as lidar:
        lidar.wait_for_scan()
        emulator.stall(0.35)
        # A scan already on the wire when the stall begins may still arrive: look for the gap
        # between consecutive scans rather than after the first one.
        prev, seq, gap = lidar.latest_scan().stamp_s, lidar.sequence, 0.0
        for _ in range(5):
            scan = lidar.wait_for_scan(seq, timeout_s=3)
            seq = lidar.sequence
            gap, prev = max(gap, scan.stamp_s - prev), scan.stamp_s
            if gap > 0.3:
                break
        assert gap > 0.3
        assert "stalled" in (lidar.last_error or "")
        c = lidar.counters()
        assert c.reconnects >= 1 and emulator.connections >= 2
        # During the stall the retries found no scans, so the delays grew.
        delays = list(lidar.backoff_history)
        assert delays[0] == pytest.approx(0.02)
        pairs = zip(delays, delays[1:], strict=False)
        assert all(b == pytest.approx(min(2 * a, 0.2)) for a, b in pairs)


def test_disconnect_reconnects(emulator):
    with HokuyoLidar(_settings(emulator)) as lidar:
        lidar.wait_for_scan()
        emulator.disconnect()
        seq = lidar.sequence
        lidar.wait_for_scan(seq + 3, timeout_s=3)
        assert lidar.counters().reconnects == 1
        assert "closed" in (lidar.last_error or "")
        assert emulator.commands.count("PP") == 2 and emulator.commands.count("TM1") == 2


def test_backoff_doubles_while_refused(emulator):
    emulator.reject_connections(4)
    with HokuyoLidar(_settings(emulator, backoff_max_s=1.0)) as lidar:
        assert emulator.connections == 5
        assert list(lidar.backoff_history) == pytest.approx([0.02, 0.04, 0.08, 0.16])
        gaps = np.diff(emulator.connection_times)
        assert np.all(gaps[1:] > gaps[:-1])  # the emulator saw the waits grow as well


def test_timestamp_wrap_keeps_stamps_monotonic():
    with ScipEmulator(start_timestamp_ms=2**24 - 80, max_lifetime_s=10) as emu, \
            HokuyoLidar(_settings(emu)) as lidar:
        stamps = []
        seq = lidar.sequence
        for _ in range(8):  # 200 ms of scans: the 24-bit clock wraps after ~80 ms
            scan = lidar.wait_for_scan(seq)
            seq = lidar.sequence
            stamps.append(scan.stamp_s)
        steps = np.diff(stamps)
        # Monotonic across the wrap (an unwrapped 24-bit clock would jump back 16777 s). A busy
        # machine may make the emulator skip slots of its 25 ms grid, or this loop miss scans
        # (it sees only the newest): steps of several periods, but none backwards or huge.
        assert np.all(steps > 0.0) and np.all(steps < 1.0)
        assert 0.1 < stamps[-1] - stamps[0] < 5.0  # at least 7 periods of 25 ms
        assert lidar.counters().bad_frames == 0


def test_hardware_error_status_is_reported(emulator):
    with HokuyoLidar(_settings(emulator)) as lidar:
        lidar.wait_for_scan()
        emulator.fail_with_status("55")
        deadline = time.monotonic() + 2
        while "status 55" not in (lidar.last_error or "") and time.monotonic() < deadline:
            time.sleep(0.01)
        emulator.fail_with_status(None)
        assert "hardware trouble" in lidar.last_error
        lidar.wait_for_scan(lidar.sequence, timeout_s=3)  # and it recovers


def test_nobody_listening():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: connection refused
    lidar = HokuyoLidar(HokuyoSettings(host="127.0.0.1", port=port, open_timeout_s=0.3,
                                       backoff_initial_s=0.05))
    with pytest.raises(HardwareError, match="no scan within"):
        lidar.open()
