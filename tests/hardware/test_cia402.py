"""CiA 402 drives against emulated drives on python-can's virtual bus (walker.hardware.cia402)."""

from __future__ import annotations

import math
import time

import pytest

from walker.errors import HardwareError
from walker.hardware.cia402 import (
    CiA402Drive,
    CiA402Settings,
    CiA402Wheel,
    cia402_state,
)
from walker.hardware.interfaces import WheelDrive

pytestmark = pytest.mark.timeout(20)

CPR = 4096  # counts per wheel revolution


def test_statusword_decoding():
    assert cia402_state(0x0250) == "switch on disabled"
    assert cia402_state(0x0231) == "ready to switch on"
    assert cia402_state(0x0233) == "switched on"
    assert cia402_state(0x0237) == "operation enabled"
    assert cia402_state(0x0217) == "quick stop active"
    assert cia402_state(0x0218) == "fault"
    assert cia402_state(0x000F) == "fault reaction active"


@pytest.fixture
def bus(can_channel):
    from walker.hardware.emulators.cia402 import CiA402DriveEmulator

    left = CiA402DriveEmulator(can_channel, 1, max_lifetime_s=15).start()
    right = CiA402DriveEmulator(can_channel, 2, start_position=2**31 - 300,
                                max_lifetime_s=15).start()
    drive = CiA402Drive(CiA402Wheel(1, CPR), CiA402Wheel(2, CPR, direction=-1),
                        CiA402Settings(interface="virtual", channel=can_channel, bitrate=None,
                                       heartbeat_period_s=0.05, heartbeat_timeout_s=0.2))
    yield drive, left, right
    drive.close()
    left.stop()
    right.stop()


def _wait_until(predicate, timeout_s=2.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        time.sleep(0.005)


def test_state_machine_and_velocity_to_position(bus):
    drive, left, right = bus
    drive.open()
    assert isinstance(drive, WheelDrive)
    assert drive.fault() is None
    assert left.mode == 3 and left.node.nmt.state == "OPERATIONAL"
    with pytest.raises(HardwareError, match="before enable"):
        drive.command_wheels(1.0, 1.0)
    drive.enable()
    assert left.state == right.state == "operation enabled"
    start = drive.read_encoders()
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.3:
        drive.command_wheels(2 * math.pi, -math.pi)  # 1 rev/s forward, 0.5 rev/s back
        time.sleep(0.01)
    # 0x60FF in counts/s, the right drive mirrored.
    assert left.target == CPR and right.target == CPR // 2
    drive.command_wheels(0.0, 0.0)
    _wait_until(lambda: drive.wheel_velocities() == (0.0, 0.0))
    end = drive.read_encoders()
    elapsed = end.stamp_s - start.stamp_s
    d_left, d_right = end.left_rad - start.left_rad, end.right_rad - start.right_rad
    assert d_left > 0 > d_right
    assert d_left == pytest.approx(-2 * d_right, rel=0.1)  # the right drive's register wrapped
    assert 2 * math.pi * 0.25 < d_left < 2 * math.pi * elapsed * 1.05
    drive.disable()
    assert left.state == "ready to switch on"
    with pytest.raises(HardwareError):
        drive.command_wheels(1.0, 1.0)


def test_fault_reported_and_reset_by_enable(bus):
    drive, left, right = bus
    drive.open()
    drive.enable()
    drive.command_wheels(1.0, 1.0)
    right.inject_fault(0x2310)
    _wait_until(lambda: drive.fault() is not None)
    message = drive.fault()
    assert "right drive (node 2)" in message and "0x2310" in message and "fault" in message
    with pytest.raises(HardwareError, match="drive fault"):
        drive.command_wheels(1.0, 1.0)
    drive.enable()  # fault reset and back to operation enabled
    assert right.state == "operation enabled" and drive.fault() is None


def test_heartbeat_loss_detected(bus):
    drive, left, right = bus
    drive.open()
    left.stop_heartbeat()
    _wait_until(lambda: drive.fault() is not None and "heartbeat" in drive.fault())
    assert "left drive (node 1): heartbeat lost" in drive.fault()


def test_watchdog_stops_the_drive_when_commands_stop(bus):
    drive, left, right = bus
    drive.open()
    drive.set_watchdog(0.1)
    assert left.node.sdo[0x1016][1].raw == (127 << 16) | 100
    drive.enable()
    for _ in range(20):  # 200 ms of commands: longer than the timeout, no trip
        drive.command_wheels(3.0, 3.0)
        time.sleep(0.01)
    assert left.state == "operation enabled" and left.velocity != 0
    _wait_until(lambda: left.state == "fault" and right.state == "fault")
    assert left.velocity == 0.0 and left.error_code == 0x8130
    _wait_until(lambda: drive.fault() is not None)
    drive.set_watchdog(0.0)
    drive.enable()
    assert drive.fault() is None


def test_unsupported_mode_refused(can_channel):
    from walker.hardware.emulators.cia402 import CiA402DriveEmulator

    left = CiA402DriveEmulator(can_channel, 1, supported_modes=(1,), max_lifetime_s=10).start()
    right = CiA402DriveEmulator(can_channel, 2, max_lifetime_s=10).start()
    drive = CiA402Drive(CiA402Wheel(1, CPR), CiA402Wheel(2, CPR),
                        CiA402Settings(interface="virtual", channel=can_channel, bitrate=None))
    try:
        with pytest.raises(HardwareError, match="profile velocity"):
            drive.open()
    finally:
        drive.close()
        left.stop()
        right.stop()


def test_missing_node(can_channel):
    from walker.hardware.emulators.cia402 import CiA402DriveEmulator

    left = CiA402DriveEmulator(can_channel, 1, max_lifetime_s=10).start()
    drive = CiA402Drive(CiA402Wheel(1, CPR), CiA402Wheel(5, CPR),
                        CiA402Settings(interface="virtual", channel=can_channel, bitrate=None))
    try:
        with pytest.raises(HardwareError, match="node 5"):
            drive.open()
    finally:
        drive.close()
        left.stop()
