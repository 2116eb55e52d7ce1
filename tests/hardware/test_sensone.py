"""SensONE gen0 reader against its emulator on a pty (walker.hardware.sensone; SPEC 2, 11)."""

from __future__ import annotations

import os
import struct
import time
import tty

import pytest

pytest.importorskip("serial", reason="pyserial is not installed (walker[hardware])")

from walker.errors import HardwareError  # noqa: E402
from walker.hardware.emulators.sensone import SensONEEmulator, encode_frame  # noqa: E402
from walker.hardware.interfaces import ForceTorqueSensor, SupportsTare  # noqa: E402
from walker.hardware.sensone import (  # noqa: E402
    FRAME_LEN,
    STATUS_INVALID,
    Gen0Frame,
    Gen0StreamParser,
    SensONEReader,
    SensONESettings,
    crc16_x25,
    decode_gen0_payload,
    encode_gen0_frame,
)

pytestmark = pytest.mark.timeout(20)

WRENCH = (1.5, -2.25, 30.0, 0.125, -0.5, 0.75)


def _frame(ts: int, fz: float = 30.0) -> bytes:
    return encode_frame(0, (1.5, -2.25, fz, 0.125, -0.5, 0.75), ts, 24.5)


# ---- codec ---------------------------------------------------------------------------------
def test_crc_x25_check_value_and_layout():
    assert crc16_x25(b"123456789") == 0x906E
    raw = _frame(123456)
    assert len(raw) == FRAME_LEN == 37 and raw[0] == 0xAA
    # Fields at the documented offsets, little-endian; the CRC covers bytes 1..34.
    assert struct.unpack_from("<H", raw, 1)[0] == 0
    assert struct.unpack_from("<f", raw, 3 + 8)[0] == 30.0  # Fz
    assert struct.unpack_from("<I", raw, 27)[0] == 123456
    assert struct.unpack_from("<H", raw, 35)[0] == crc16_x25(raw[1:35])
    frame = decode_gen0_payload(raw[1:35])
    assert frame.force_n == (1.5, -2.25, 30.0) and frame.torque_nm == (0.125, -0.5, 0.75)
    assert frame.timestamp_us == 123456 and frame.temperature_c == 24.5
    assert encode_gen0_frame(frame) == raw  # our encoder matches the emulator's


def test_parser_any_chunking():
    stream = b"".join(_frame(10_000 * i) for i in range(20))
    for size in (1, 5, 36, 37, 38, 1000):
        parser = Gen0StreamParser()
        frames = []
        for i in range(0, len(stream), size):
            frames += parser.feed(stream[i : i + size])
        assert [f.timestamp_us for f in frames] == [10_000 * i for i in range(20)]
        assert parser.crc_errors == 0 and parser.bytes_discarded == 0


def test_parser_resyncs_after_garbage_and_bad_crc():
    bad = bytearray(_frame(20_000))
    bad[10] ^= 0xFF  # corrupt a force byte: the CRC no longer matches
    garbage = b"\x00\x01\xaa\xaa junk \xaa"  # not at a frame boundary: resync noise
    stream = _frame(10_000) + bytes(bad) + _frame(30_000) + garbage + _frame(40_000)
    parser = Gen0StreamParser()
    frames = parser.feed(stream)
    assert [f.timestamp_us for f in frames] == [10_000, 30_000, 40_000]
    assert parser.crc_errors == 1  # the corrupted frame, once; garbage is not a frame
    assert parser.bytes_discarded == FRAME_LEN + len(garbage)


def test_usable_flags():
    ok = Gen0Frame(0x1, (0.0,) * 3, (0.0,) * 3, 0, 0.0)  # "too slow" is only a warning
    assert ok.usable
    assert not Gen0Frame(STATUS_INVALID, (0.0,) * 3, (0.0,) * 3, 0, 0.0).usable


# ---- driver against the emulator -------------------------------------------------------
@pytest.fixture
def emulator():
    emu = SensONEEmulator(force_n=WRENCH[:3], torque_nm=WRENCH[3:], max_lifetime_s=15).start()
    yield emu
    emu.stop()


def _wait_until(predicate, timeout_s=2.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        time.sleep(0.005)


def test_happy_path_values_and_configuration(emulator):
    with SensONEReader(emulator.port, name="left handle") as reader:
        assert isinstance(reader, ForceTorqueSensor) and isinstance(reader, SupportsTare)
        assert emulator.commands == ["C", "c,0,1,0,4", "f,512,0,0,1", "R"]
        first = reader.wait_for_frame()
        wrench = reader.read_latest()
        assert wrench is not None
        assert wrench.force_n == pytest.approx(WRENCH[:3])
        assert wrench.torque_nm == pytest.approx(WRENCH[3:])
        assert 0 <= time.monotonic() - wrench.stamp_s < 1.0
        later = reader.wait_for_frame(first.sequence + 5)
        assert later.frame.timestamp_us - first.frame.timestamp_us >= 5 * 10_000
        emulator.set_wrench((0.0, 0.0, -12.0))
        seq = reader.wait_for_frame().sequence
        _wait_until(lambda: reader.wait_for_frame(seq).frame.force_n[2] == -12.0)
        c = reader.counters()
        assert c.frames_ok >= 6 and c.bad_frames == 0 and c.dropped_frames == 0


def test_bad_crc_counted_and_stream_recovers(emulator):
    with SensONEReader(emulator.port) as reader:
        reader.wait_for_frame()
        emulator.inject_bad_crc(1)
        _wait_until(lambda: reader.counters().bad_frames == 1)
        seq = reader.wait_for_frame().sequence
        reader.wait_for_frame(seq + 3)  # frames keep coming after the bad one
        c = reader.counters()
        assert c.bad_frames == 1 and c.dropped_frames == 1  # lost to corruption: a gap too


def test_garbage_resync(emulator):
    with SensONEReader(emulator.port) as reader:
        seq = reader.wait_for_frame().sequence
        emulator.inject_garbage(b"\x13\x37 noise \xaa\xaa on the line \xaa\x00")
        _wait_until(lambda: reader.counters().bytes_discarded > 0)
        after = reader.wait_for_frame(reader.wait_for_frame(seq).sequence + 2)
        assert after.frame.force_n == pytest.approx(WRENCH[:3])
        assert reader.counters().bad_frames == 0


def test_dropped_frames_from_timestamp_gaps(emulator):
    with SensONEReader(emulator.port) as reader:
        reader.wait_for_frame()
        emulator.drop_frames(4)
        _wait_until(lambda: reader.counters().dropped_frames == 4)


def test_stall_leaves_a_stale_stamp_then_recovers(emulator):
    with SensONEReader(emulator.port) as reader:
        reader.wait_for_frame()
        emulator.stall(0.3)
        time.sleep(0.15)
        stale = reader.read_latest()
        assert stale is not None and time.monotonic() - stale.stamp_s > 0.1
        with pytest.raises(HardwareError, match="no frame"):
            reader.wait_for_frame(reader.latest_frame().sequence, timeout_s=0.05)
        fresh = reader.wait_for_frame(reader.latest_frame().sequence, timeout_s=1.0)
        assert fresh.stamp_s > stale.stamp_s
        # The sensor clock ran on during the stall: the missing frames are counted.
        assert reader.counters().dropped_frames >= 10


def test_invalid_status_frames_are_not_used(emulator):
    with SensONEReader(emulator.port) as reader:
        reader.wait_for_frame()
        emulator.set_status(STATUS_INVALID)
        _wait_until(lambda: reader.counters().bad_frames >= 3)
        frame = reader.latest_frame()
        assert not frame.frame.usable
        assert reader.read_latest().stamp_s < frame.stamp_s  # still the last good one


def test_tare(emulator):
    with SensONEReader(emulator.port) as reader:
        reader.tare(n_frames=5)
        seq = reader.wait_for_frame().sequence
        reader.wait_for_frame(seq)
        assert reader.read_latest().force_n == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
        emulator.set_wrench((WRENCH[0], WRENCH[1], WRENCH[2] + 10.0), WRENCH[3:])
        _wait_until(lambda: abs(reader.read_latest().force_n[2] - 10.0) < 1e-4)
        reader.clear_tare()


def test_sensor_timestamp_wrap_is_not_a_gap():
    with SensONEEmulator(start_timestamp_us=2**32 - 25_000, max_lifetime_s=10) as emu:
        with SensONEReader(emu.port) as reader:
            first = reader.wait_for_frame()
            later = reader.wait_for_frame(first.sequence + 6)
            assert later.frame.timestamp_us < first.frame.timestamp_us  # it wrapped
            assert reader.counters().dropped_frames == 0


def test_unacknowledged_configuration_raises():
    master, slave = os.openpty()  # a port where nobody answers
    try:
        tty.setraw(slave)
        port = os.ttyname(slave)
        settings = SensONESettings(boot_timeout_s=0.3, command_retry_s=0.1)
        with pytest.raises(HardwareError, match=rf"on {port} did not acknowledge 'C' within "
                                                r"0.3 s \(sent \d+ times; no App Init seen\)"):
            SensONEReader(port, settings).open()
        os.set_blocking(master, False)
        assert os.read(master, 4096).count(b"C\n") >= 2  # resent while it might be booting
    finally:
        os.close(master)
        os.close(slave)


# ---- SPEC 11.1, resolution 3: the sensor boots after the port opens ------------------------------
def test_slow_boot_is_waited_for():
    # The sensor ignores everything until it prints App Init: a single 'C' sent right after
    # opening the port is lost, and the driver must send it again.
    with SensONEEmulator(force_n=WRENCH[:3], boot_delay_s=0.3, max_lifetime_s=10) as emu:
        with SensONEReader(emu.port, name="left handle") as reader:
            assert emu.ignored_bytes >= 2  # the 'C' sent while it booted
            assert emu.commands == ["C", "c,0,1,0,4", "f,512,0,0,1", "R"]
            assert reader.wait_for_frame().frame.force_n == pytest.approx(WRENCH[:3])


def test_reboot_when_the_port_opens():
    with SensONEEmulator(boot_delay_s=0.15, max_lifetime_s=10) as emu:
        with SensONEReader(emu.port) as reader:
            reader.wait_for_frame()
        emu.reboot()  # as the sensor does when its port is opened again
        with SensONEReader(emu.port) as reader:
            reader.wait_for_frame()
        assert emu.commands.count("C") == 2 and emu.commands[-1] == "R"


def test_read_as_is_without_configuration(emulator):
    with SensONEReader(emulator.port, SensONESettings(configure=False)) as reader:
        reader.wait_for_frame(3)
        assert emulator.commands == []
        assert reader.read_latest().force_n == pytest.approx(WRENCH[:3])
        emulator.drop_frames(2)  # period learned from the stream
        _wait_until(lambda: reader.counters().dropped_frames == 2)


def test_missing_port():
    with pytest.raises(HardwareError, match="cannot open serial port"):
        SensONEReader("/dev/does-not-exist-walker").open()


def test_lost_port_raises_on_read():
    emu = SensONEEmulator(max_lifetime_s=10).start()
    reader = SensONEReader(emu.port)
    try:
        reader.open()
        reader.wait_for_frame()
        emu.stop()  # the pty disappears, as when the USB cable is pulled

        def link_lost() -> bool:
            try:
                reader.read_latest()
            except HardwareError:
                return True
            return False

        _wait_until(link_lost)
        with pytest.raises(HardwareError, match="serial link .* lost"):
            reader.read_latest()
    finally:
        reader.close()
