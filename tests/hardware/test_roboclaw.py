"""RoboClaw packet serial against its pty emulator (walker.hardware.roboclaw; SPEC 11, 11.1).

The emulator frames packets as the RoboClaw user manual describes (reads are two bytes, the
next byte starts the next packet), with its own CRC: a driver that put a CRC on its reads
would leave stray bytes on the line, which these tests see.
"""

from __future__ import annotations

import math
import os
import time
import tty

import pytest

pytest.importorskip("serial", reason="pyserial is not installed (walker[hardware])")

from walker.errors import HardwareError  # noqa: E402
from walker.hardware.emulators.roboclaw import RoboClawEmulator, crc16_xmodem  # noqa: E402
from walker.hardware.interfaces import WheelDrive  # noqa: E402
from walker.hardware.roboclaw import (  # noqa: E402
    RoboClawDrive,
    RoboClawSettings,
    crc16_ccitt,
    describe_status,
    describe_warnings,
    encode_packet,
    encode_read,
)

pytestmark = pytest.mark.timeout(20)

CPR = 2000


def test_crc_and_packet_by_hand():
    assert crc16_ccitt(b"123456789") == 0x31C3 == crc16_xmodem(b"123456789")
    packet = encode_packet(0x80, 37, bytes.fromhex("000003e8fffffc18"))  # +1000, -1000 qpps
    assert packet[:10] == bytes.fromhex("8025000003e8fffffc18")
    assert packet[10:] == crc16_ccitt(packet[:10]).to_bytes(2, "big")
    assert describe_status(0) is None
    assert describe_status(0x0041 | 0x00010000) == "emergency stop, M1 driver fault"
    assert describe_warnings(0x0041 | 0x00010000) == "M1 over-current"
    # Reads are address and command only (manual: "Send: [Address, 90]").
    assert encode_read(0x80, 90) == bytes.fromhex("805a")
    assert encode_read(0x80, 78) == bytes.fromhex("804e")


@pytest.fixture
def emulator():
    emu = RoboClawEmulator(start_counts=(2**32 - 500, 0), max_lifetime_s=15).start()
    yield emu
    emu.stop()


@pytest.fixture
def drive(emulator):
    d = RoboClawDrive(emulator.port, RoboClawSettings(counts_per_rev=CPR, left_channel="M2",
                                                      right_direction=-1))
    d.open()
    yield d
    d.close()


def test_speeds_and_encoders(drive, emulator):
    assert isinstance(drive, WheelDrive)
    with pytest.raises(HardwareError, match="before enable"):
        drive.command_wheels(1.0, 1.0)
    drive.enable()
    start = drive.read_encoders()
    assert start.right_rad == pytest.approx(500 * 2 * math.pi / CPR)  # M1, mirrored, -500
    drive.command_wheels(math.pi, math.pi / 2)  # left 0.5 rev/s on M2, right 0.25 rev/s on M1
    assert emulator.speeds == [-CPR // 4, CPR // 2]
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.3:
        drive.command_wheels(math.pi, math.pi / 2)
        time.sleep(0.01)
    drive.command_wheels(0.0, 0.0)
    end = drive.read_encoders()
    d_left, d_right = end.left_rad - start.left_rad, end.right_rad - start.right_rad
    assert d_left == pytest.approx(2 * d_right, rel=0.05)  # M1's register wrapped on the way
    assert math.pi * 0.25 < d_left < math.pi * (end.stamp_s - start.stamp_s) * 1.05
    assert emulator.packets.count(37) >= 10 and 78 in emulator.packets
    drive.disable()
    assert emulator.speeds == [0, 0]


def test_single_channel_speed(drive, emulator):
    drive.enable()
    drive.set_speed("M1", 123)
    drive.set_speed("M2", -77)
    assert emulator.speeds == [123, -77]


def test_status_to_fault(drive, emulator):
    assert drive.fault() is None
    emulator.set_status(0x00100000)  # a warning only
    assert drive.fault() is None
    emulator.set_status(0x1000 | 0x0002)
    assert "temperature error, M1 current error" in drive.fault()
    assert drive.read_status() == 0x1002


def test_corrupted_and_lost_answers_are_retried(drive, emulator):
    emulator.corrupt_answers(1)
    emulator.drop_answers(1)
    reading = drive.read_encoders()
    assert reading.right_rad == pytest.approx(500 * 2 * math.pi / CPR)
    assert drive.crc_errors == 1 and drive.timeouts == 1
    emulator.drop_answers(10)
    with pytest.raises(HardwareError, match="no answer to command 78 after 3 tries"):
        drive.read_encoders()
    emulator.drop_answers(0)


def test_watchdog_stops_motors_when_commands_stop(drive, emulator):
    # 0.3 s leaves room for a loaded machine stretching the 10 ms feeding sleeps.
    drive.set_watchdog(0.3)
    assert emulator.timeout_s == pytest.approx(0.3)
    drive.enable()
    for _ in range(20):  # keep it fed for 200 ms: no trip
        drive.command_wheels(2.0, 2.0)
        time.sleep(0.01)
    assert emulator.speeds != [0, 0] and emulator.watchdog_trips == 0
    deadline = time.monotonic() + 2.0
    while emulator.speeds != [0, 0] and time.monotonic() < deadline:
        time.sleep(0.01)
    assert emulator.speeds == [0, 0] and emulator.watchdog_trips == 1
    drive.set_watchdog(0.0)
    assert emulator.timeout_s == 0.0


def test_silent_port():
    master, slave = os.openpty()
    try:
        tty.setraw(slave)
        d = RoboClawDrive(os.ttyname(slave), RoboClawSettings(counts_per_rev=CPR,
                                                                reply_timeout_s=0.02))
        with pytest.raises(HardwareError, match="no answer to command 90"):
            d.open()
    finally:
        os.close(master)
        os.close(slave)


# ---- SPEC 11.1, resolution 1: reads carry no CRC ------------------------------------------------
def test_reads_go_out_as_address_and_command_only(drive, emulator):
    drive.enable()
    for _ in range(5):
        drive.read_status()
        drive.read_encoders()
        drive.command_wheels(1.0, 1.0)
    reads = [p for p in emulator.received if p[1] in (78, 90)]
    assert set(reads) == {bytes.fromhex("804e"), bytes.fromhex("805a")}
    assert emulator.stray_bytes == 0  # nothing left over on the line after a read
    assert drive.timeouts == 0 and drive.crc_errors == 0


def test_no_stray_byte_swallows_the_next_packet_on_a_shared_line():
    # With a CRC after a read of status at address 0x82, its first byte (0x86) would start a
    # packet for the unit at 0x86 (command 69 carries 4 data bytes): that unit would take the
    # next real packet as its data, and the unit at 0x82 would never see the speed command.
    with RoboClawEmulator(address=0x82, neighbours=(0x86,), max_lifetime_s=10) as emu:
        drive = RoboClawDrive(emu.port, RoboClawSettings(counts_per_rev=CPR, address=0x82))
        with drive:
            drive.enable()
            for i in range(10):
                drive.read_status()
                drive.command_wheels(0.1 * i, 0.1 * i)
            assert drive.timeouts == 0  # every speed packet answered at the first try
            assert emu.packets.count(37) == 11  # enable's zero + the ten commands
            neighbour = emu.units[0x86]
            assert neighbour.packets == [] and neighbour.bad_packets == 0
            assert emu.stray_bytes == 0


def test_vendor_library_frames_match_the_driver(emulator):
    """Basicmicro's own library, where installed, sends the same bytes as the driver."""
    basicmicro = pytest.importorskip("basicmicro", reason="basicmicro is not installed")
    vendor = basicmicro.Basicmicro(emulator.port, 38400, timeout=0.05, retries=2)
    assert vendor.Open()
    try:
        emulator.set_status(0x00080000)
        assert vendor.ReadError(0x80) == (1, 0x00080000)
        assert vendor.GetEncoders(0x80) == (1, 2**32 - 500, 0)
        assert vendor.SpeedM1M2(0x80, 300, -200)
        assert emulator.speeds == [300, -200]
    finally:
        vendor.close()
    status_read, encoders_read, speed_write = emulator.received
    assert speed_write == encode_packet(0x80, 37, bytes.fromhex("0000012cffffff38"))
    seen = len(emulator.received)
    drive = RoboClawDrive(emulator.port, RoboClawSettings(counts_per_rev=CPR))
    with drive:
        drive.read_encoders()
    assert emulator.received[seen:seen + 2] == [status_read, encoders_read]  # open, then 78
    assert emulator.stray_bytes == 0


# ---- SPEC 11.1, resolution 2: status bits and old firmware --------------------------------------
@pytest.mark.parametrize("bit, text", [(0x4000, "main battery voltage low"),
                                       (0x8000, "main battery voltage high (latched)")])
def test_main_battery_errors_are_faults(drive, emulator, bit, text):
    assert drive.fault() is None
    emulator.set_status(bit)
    message = drive.fault()
    assert message is not None and text in message
    assert "RoboClaw at" in message and "address 0x80" in message


def test_warnings_are_reported_but_do_not_stop(drive, emulator):
    emulator.set_status(0x00080000 | 0x40000000)
    assert drive.fault() is None
    assert drive.warnings().endswith("warning: main battery voltage low, M1 over-regeneration")


def test_firmware_with_a_16_bit_status_is_named_at_open():
    with RoboClawEmulator(status_bytes=2, max_lifetime_s=10) as emu:
        drive = RoboClawDrive(emu.port, RoboClawSettings(counts_per_rev=CPR))
        t0 = time.monotonic()
        with pytest.raises(HardwareError, match=r"answers command 90 \(read status\) with a "
                                                r"2-byte status instead of 4 bytes.*firmware"):
            drive.open()
        assert time.monotonic() - t0 < 2.0  # said at the first answer, not after the retries
        assert emu.packets.count(90) == 1
