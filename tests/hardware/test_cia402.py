"""CiA 402 drives against emulated drives on python-can's virtual bus (walker.hardware.cia402).

The emulated drive runs the state machine of CiA 402 / IEC 61800-7-201 written from the profile
(walker.hardware.emulators.cia402, no driver code), and canopen's `BaseNode402` serves as the
reference master it is checked against (SPEC 11.1, resolutions 4 and 5).
"""

from __future__ import annotations

import itertools
import logging
import math
import time
import uuid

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
# The driver's standstill (CiA402Settings.standstill_radps = 0.05 rad/s) in counts/s: the emulated
# drives count switching the power off as coasting only above it, the same physical line.
STANDSTILL = 0.05 * CPR / (2 * math.pi)


def test_statusword_decoding():
    assert cia402_state(0x0200) == "not ready to switch on"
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

    left = CiA402DriveEmulator(can_channel, 1, standstill_units=STANDSTILL,
                               max_lifetime_s=15).start()
    right = CiA402DriveEmulator(can_channel, 2, start_position=2**31 - 300,
                                standstill_units=STANDSTILL, max_lifetime_s=15).start()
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
    assert left.state == right.state == "switch on disabled"  # quick stop, then power off
    assert left.coast_events == [] and left.refused == []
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


# ---- SPEC 11.1, resolutions 4 and 5: every state, quick stop, faults -----------------------------
RAMP = 8 * CPR  # quick-stop deceleration, counts/s²: 1 rev/s stops in 0.125 s
_module_channels = itertools.count()


def test_statuswords_decode_as_the_reference_does():
    from canopen.profiles.p402 import State402

    from walker.hardware.emulators.cia402 import SW

    for state, statusword in SW.items():
        reference = [name for name, (mask, bits) in State402.SW_MASK.items()
                     if statusword & mask == bits]
        assert reference == [state.upper()] and cia402_state(statusword) == state


@pytest.fixture(scope="module")
def walked():
    """One bus for the whole tour of the states: an open, enabled drive pair."""
    pytest.importorskip("can", reason="python-can is not installed (walker[hardware])")
    pytest.importorskip("canopen", reason="canopen is not installed (walker[hardware])")
    from walker.hardware.emulators.cia402 import CiA402DriveEmulator

    channel = f"walker-walk-{uuid.uuid4().hex[:8]}-{next(_module_channels)}"
    left = CiA402DriveEmulator(channel, 1, standstill_units=STANDSTILL, max_lifetime_s=30).start()
    right = CiA402DriveEmulator(channel, 2, standstill_units=STANDSTILL, max_lifetime_s=30).start()
    drive = CiA402Drive(CiA402Wheel(1, CPR), CiA402Wheel(2, CPR),
                        CiA402Settings(interface="virtual", channel=channel, bitrate=None))
    drive.open()
    for emu in (left, right):
        emu.quick_stop_deceleration = RAMP  # the drives' own ramp (0x6085)
    yield drive, left, right
    drive.close()
    left.stop()
    right.stop()


def _running(drive, emu):
    drive.command_wheels(2 * math.pi, 2 * math.pi)  # 1 rev/s = CPR counts/s
    _wait_until(lambda: emu.velocity == CPR)


def _quick_stop_held(drive, emu):
    emu.quick_stop_option_code = 6  # hold zero speed in quick stop active
    _running(drive, emu)
    emu.quick_stop_input(True)
    _wait_until(lambda: emu.velocity == 0.0)
    emu.quick_stop_input(False)


def _quick_stop_ramping(drive, emu):
    emu.quick_stop_option_code = 2  # fall back to switch on disabled at standstill
    emu.quick_stop_deceleration = RAMP // 4  # 0.5 s: still ramping when enable() comes
    _running(drive, emu)
    emu.quick_stop_input(True)
    emu.quick_stop_input(False)
    assert emu.velocity > 0  # enable() comes during the ramp


def _reacting(drive, emu):
    emu.quick_stop_deceleration = RAMP // 4  # 0.5 s of fault reaction
    _running(drive, emu)
    emu.inject_fault(0x2310)  # fault reaction 2: the quick-stop ramp, then fault
    assert emu.velocity > 0


STATE_SETUPS = {
    "operation enabled": lambda drive, emu: None,
    "switched on": lambda drive, emu: emu.apply_controlword(0x0007),  # transition 5
    "ready to switch on": lambda drive, emu: emu.apply_controlword(0x0006),  # 8
    "switch on disabled": lambda drive, emu: emu.apply_controlword(0x0000),  # 9
    "not ready to switch on": lambda drive, emu: emu.begin_self_test(0.3),
    "fault": lambda drive, emu: emu.inject_fault(0x2310),
    "fault reaction active": _reacting,
    "quick stop active": _quick_stop_held,
    "quick stop active, ramping": _quick_stop_ramping,
}


def _target_then_fault(emu):
    emu.mode, emu.target = 3, CPR  # profile velocity, 1 rev/s (as if set by SDO)
    _wait_until(lambda: emu.velocity == CPR)
    emu.inject_fault(0x2310)
    assert emu.state == "fault reaction active"  # ramping on 0x6085 for 0.125 s


@pytest.mark.parametrize("case", list(STATE_SETUPS))
def test_enable_from_every_state(walked, case):
    drive, left, right = walked
    drive.enable()
    left.quick_stop_option_code, left.quick_stop_deceleration = 2, RAMP
    refused, coasted = len(left.refused), len(left.coast_events)
    STATE_SETUPS[case](drive, left)
    state = case.split(",")[0]
    _wait_until(lambda: left.state == state)
    drive.enable()
    assert left.state == right.state == "operation enabled" and drive.fault() is None
    assert left.refused[refused:] == []  # only commands the profile allows in each state
    assert left.coast_events[coasted:] == []  # and never the power off while the wheel turns


def test_reference_master_walks_the_emulator_from_every_state(can_channel, caplog):
    """canopen's BaseNode402 (its own transition table) agrees with the emulated drive."""
    caplog.set_level(logging.ERROR, logger="canopen.profiles.p402")  # "fallback to SDO"
    from canopen import Network
    from canopen.profiles.p402 import BaseNode402

    from walker.hardware.emulators.cia402 import CiA402DriveEmulator, build_object_dictionary

    emu = CiA402DriveEmulator(can_channel, 3, standstill_units=STANDSTILL,
                              max_lifetime_s=15).start()
    emu.quick_stop_deceleration = RAMP
    network = Network()
    network.NOTIFIER_CYCLE = 0.05  # its receive thread's poll: bounds disconnect()
    network.connect(interface="virtual", channel=can_channel, receive_own_messages=False)
    try:
        node = BaseNode402(3, build_object_dictionary(3))
        network.add_node(node)
        node.setup_402_state_machine(read_pdos=False)  # controlword and statusword by SDO
        node.state = "OPERATION ENABLED"
        emu.quick_stop_option_code = 6  # hold in quick stop active: transitions 11, then 16
        node.state = "QUICK STOP ACTIVE"
        node.state = "OPERATION ENABLED"
        emu.quick_stop_option_code = 2  # fall back to switch on disabled by itself
        emu.quick_stop_input(True)
        emu.quick_stop_input(False)
        _wait_until(lambda: emu.state == "switch on disabled")
        assert [n for _, _, n in emu.state_history[-4:]] == [11, 16, 11, 12]
        for setup in (lambda: emu.apply_controlword(0x0007), lambda: emu.apply_controlword(6),
                      lambda: emu.inject_fault(0x2310), lambda: emu.begin_self_test(0.2),
                      lambda: _target_then_fault(emu)):
            node.state = "OPERATION ENABLED"
            setup()  # switched on, ready to switch on, fault, not ready, fault reaction active
            node.state = "OPERATION ENABLED"
            assert emu.state == "operation enabled"
        assert emu.refused == [] and emu.coast_events == []
    finally:
        network.disconnect()
        emu.stop()


def test_option_codes_and_ramp_are_written_at_open(bus):
    drive, left, right = bus
    default = drive.settings
    assert (default.quick_stop_option_code, default.shutdown_option_code) == (2, 1)
    assert (left.quick_stop_option_code, left.shutdown_option_code) == (2, 0)  # as shipped
    drive = CiA402Drive(CiA402Wheel(1, CPR), CiA402Wheel(2, CPR), CiA402Settings(
        interface="virtual", channel=default.channel, bitrate=None, quick_stop_option_code=6,
        quick_stop_deceleration=RAMP))
    with drive:
        for emu in (left, right):
            assert (emu.quick_stop_option_code, emu.shutdown_option_code) == (6, 1)
            assert emu.quick_stop_deceleration == RAMP


@pytest.mark.parametrize("quick_stop_code, path", [
    (2, [11, 12]),  # the drive falls back to switch on disabled by itself after the ramp
    (6, [11, 12]),  # it holds zero speed; walker sends disable voltage at standstill
])
def test_disable_stops_on_the_ramp_before_power_off(bus, quick_stop_code, path):
    drive, left, right = bus
    drive.open()
    for emu in (left, right):  # as configured on the drives (the driver writes 0x605A too)
        emu.quick_stop_option_code = quick_stop_code
        emu.quick_stop_deceleration = RAMP // 2  # 1 rev/s stops in 0.25 s
    drive.enable()
    _running(drive, left)
    start = len(left.state_history)
    drive.disable()
    for emu in (left, right):
        assert emu.coast_events == []  # the power stayed on until the wheel stood still
        assert emu.refused == []
        assert emu.state == "switch on disabled" and emu.velocity == 0.0
    assert [(state, n) for _, state, n in left.state_history[start:]] == \
        [("quick stop active", path[0]), ("switch on disabled", path[1])]


def test_a_drive_that_does_not_stop_is_reported_not_freed(can_channel):
    from walker.hardware.emulators.cia402 import CiA402DriveEmulator

    emus = [CiA402DriveEmulator(can_channel, n, standstill_units=STANDSTILL,
                                max_lifetime_s=10).start() for n in (1, 2)]
    drive = CiA402Drive(CiA402Wheel(1, CPR), CiA402Wheel(2, CPR), CiA402Settings(
        interface="virtual", channel=can_channel, bitrate=None, stop_timeout_s=0.2))
    try:
        drive.open()
        emus[0].quick_stop_deceleration = CPR // 10  # 10 s to stop from 1 rev/s
        drive.enable()
        _running(drive, emus[0])
        with pytest.raises(HardwareError, match=r"left drive \(node 1\) still turns at [0-9.]+ "
                                                r"rad/s in 'quick stop active'.*expected "
                                                "standstill; its power stays on"):
            drive.disable()
        assert emus[0].state == "quick stop active" and emus[0].coast_events == []
        assert emus[1].state == "switch on disabled"  # the other wheel stopped regardless
    finally:
        drive.close()
        for emu in emus:
            emu.stop()


def test_quick_stop_input_stops_the_run(bus):
    drive, left, right = bus
    drive.open()
    drive.enable()
    _running(drive, left)
    left.quick_stop_option_code = 6  # hold in "quick stop active" once stopped
    left.quick_stop_input(True)  # the drive's own stop input
    _wait_until(lambda: drive.fault() is not None)
    assert drive.fault() == ("CiA 402 left drive (node 1): in 'quick stop active' (statusword "
                             "0x0217) while enabled, expected 'operation enabled'")
    with pytest.raises(HardwareError, match="quick stop active"):
        drive.command_wheels(1.0, 1.0)
    drive.disable()
    assert left.state == right.state == "switch on disabled" and left.coast_events == []


def test_option_codes_are_checked():
    with pytest.raises(Exception, match="quick_stop_option_code must be 1..8"):
        CiA402Settings(quick_stop_option_code=0)
    with pytest.raises(Exception, match="shutdown_option_code must be 0 or 1"):
        CiA402Settings(shutdown_option_code=2)
