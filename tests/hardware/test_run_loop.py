"""The real-time loop on the emulated robot: drivers, profile and safety rules together.

Each test runs `ControlLoop` with `HardwareIO` built from `emulated.yaml` against the protocol
emulators (SensONE x2 on ptys, SCIP server, RoboClaw or CiA 402 drives) in real time, injects
its fault through the emulator, and checks the commands sent and the emulated motors.
"""

from __future__ import annotations

import math
import struct
import threading

import pytest

pytest.importorskip("serial", reason="pyserial is not installed (walker[hardware])")

from loop_rig import (  # noqa: E402
    GRIP_N,
    PUSH_N,
    emulated_profile,
    run_loop,
    walk_script,
    wheel_qpps,
)

from walker.runtime.emulation import EmulatedRobot  # noqa: E402

pytestmark = pytest.mark.timeout(30)


@pytest.fixture
def emu():
    robot = EmulatedRobot(lifetime_s=30.0).start()
    yield robot
    robot.stop()


def test_wheels_follow_the_controller_when_pushed_with_grip_and_stop_without(emu):
    script = [
        (0.0, lambda: emu.set_hands(0.0, PUSH_N, PUSH_N)),  # a push nobody holds: a bump
        (0.4, lambda: emu.set_hands(0.0, 0.0, 0.0)),
        (0.6, lambda: emu.set_hands(GRIP_N, 0.0, 0.0)),
        (0.9, lambda: emu.set_hands(GRIP_N, PUSH_N, PUSH_N)),
        (1.7, lambda: emu.set_hands(0.0, 0.0, 0.0)),  # let go
    ]
    run = run_loop(emu, 4.5, script)
    assert run.result.stop_reason == "duration"
    assert all(c.speeds_qpps == (0, 0) for c in run.cycles if c.t_s < 0.9)
    pushed = [c for c in run.cycles if 1.0 <= c.t_s < 1.7]
    # After 0.7 s of a 2 x 15 N push the robot is well under way; a busy machine that lets F/T
    # frames go stale restarts the controller from rest, which costs some of it.
    assert min(c.status.command.u_mps for c in pushed[-10:]) > 0.2
    for c in pushed:  # the drive runs exactly what the controller commanded
        assert c.speeds_qpps == wheel_qpps(c.status.command.u_mps, c.status.command.omega_radps)
        assert c.status.command == c.status.controller_command or c.status.gate is None
    assert all(c.speeds_qpps[0] > 0 for c in pushed[-20:])
    # Hands off: the admittance coasts until the grip detector has seen rest, then zero.
    stopped = run.first(lambda c: c.speeds_qpps == (0, 0), 1.7)
    # The grip detector declares the hands off after n_deviations samples at rest: 0.8 s when
    # every cycle sees a new 100 Hz frame (timed exactly on a simulated clock in
    # test_run_loop_logic.py), longer in real time when a busy machine makes cycles late. The
    # robot never rolls back towards the user meanwhile (the grip bias holds no push, SPEC 2),
    # and once stopped it stays stopped.
    assert all(c.status.command.u_mps >= 0.0 for c in run.after(1.7))
    assert run.after(stopped)[0].status.gate in ("hands_off", "ft_stale")
    assert all(c.speeds_qpps == (0, 0) for c in run.after(stopped))
    # The stop is the hands-off rule's, or, if late frames tripped the stale rule first (which
    # restarts the controller from rest), that one's.
    safety = run.result.safety
    assert safety.hands_off_stops + safety.ft_stale_events >= 1
    assert run.result.shutdown == ("zero", "disable", "close")
    assert emu.drive.speeds == [0, 0] and emu.drive.timeout_s == pytest.approx(0.2)


def test_stalled_ft_stream_stops_the_wheels_while_it_is_stalled(emu):
    # The exact reaction time (the 30 ms threshold, within a cycle) is checked on a simulated
    # clock in test_run_loop_logic.py. Here, in real time on a machine of unknown load, the
    # wheels must stop while the 0.3 s stall lasts, through the real drivers.
    script = [*walk_script(emu), (1.0, lambda: emu.left_ft.stall(0.3))]
    run = run_loop(emu, 1.6, script)
    stall = run.fired[1.0]
    before = [c for c in run.cycles if 0.8 <= c.t_s < stall]
    assert min(c.speeds_qpps[0] for c in before) > 0
    stopped = run.first(lambda c: c.speeds_qpps == (0, 0), stall)
    assert stopped < stall + 0.3
    assert run.after(stopped)[0].status.gate == "ft_stale"
    assert run.result.safety.ft_stale_events >= 1 and run.result.safety.safety_stops >= 1
    assert max(c.speeds_qpps[0] for c in run.after(stall + 0.4)) > 0  # frames back: moving


def test_stalled_lidar_forbids_forward_motion(emu):
    script = [*walk_script(emu), (1.0, lambda: emu.lidar.stall(0.45))]
    run = run_loop(emu, 1.6, script)
    stall = run.fired[1.0]
    # Under way before the stall. A busy machine can delay F/T frames past 30 ms for a cycle or
    # two (the ft_stale gate then zeroes those cycles), so most cycles, not all, are moving.
    before = [c.status.command.u_mps > 0.2 for c in run.cycles if 0.8 <= c.t_s < stall]
    assert before and sum(before) >= 0.8 * len(before)
    blocked = run.first(lambda c: c.status.command.u_mps <= 0.0, stall)
    # The exact threshold (150 ms plus a scan period) is checked on a simulated clock in
    # test_run_loop_logic.py; in real time the block must come while the 0.45 s stall lasts.
    # The first scan after it may reach the loop up to a scheduling delay before
    # `stall + 0.45`, so the window checked ends 0.1 s early.
    window = [c for c in run.after(blocked) if c.t_s < stall + 0.45 - 0.1]
    assert window and all(c.status.command.u_mps <= 0.0 for c in window)
    assert all(c.status.gate == "lidar_stale" for c in window)
    assert all(c.speeds_qpps[0] + c.speeds_qpps[1] <= 0 for c in window)
    assert run.result.safety.lidar_stale_events >= 1


@pytest.mark.parametrize("fault", ["silent"])  # a status fault: test_run_loop_cli.py
def test_drive_fault_or_lost_link_stops_disables_and_reports(emu, fault):
    def inject():
        if fault == "status":
            emu.drive.set_status(0x0040)  # M1 driver fault
        else:
            emu.drive.drop_answers(10**9)  # the controller no longer answers
    run = run_loop(emu, 3.0, [*walk_script(emu), (0.9, inject)])
    result = run.result
    assert result.stop_reason == "fault"
    assert ("M1 driver fault" if fault == "status" else "no answer") in result.fault
    assert result.duration_s < 0.9 + 0.2
    if fault == "status":
        assert result.shutdown == ("zero", "disable", "close")
    else:
        assert result.shutdown[0].startswith("zero failed") and result.shutdown[2] == "close"
    # Stopped: by the zero command, or (link lost) at the latest by the device watchdog.
    deadline = threading.Event()
    for _ in range(40):
        if emu.drive.speeds == [0, 0]:
            break
        deadline.wait(0.01)
    assert emu.drive.speeds == [0, 0]


def test_nan_and_over_range_frames_are_dropped_and_counted(emu):
    script = [
        *walk_script(emu),
        (0.8, lambda: emu.left_ft.set_wrench((math.nan, GRIP_N, PUSH_N))),
        (1.0, lambda: emu.left_ft.set_wrench((0.0, GRIP_N, 900.0))),
        (1.2, lambda: emu.left_ft.set_wrench((0.0, GRIP_N, PUSH_N))),
        (1.3, lambda: emu.left_ft.set_status(0x2)),  # the sensor's own over-range flag
        (1.4, lambda: emu.left_ft.set_status(0)),
    ]
    run = run_loop(emu, 1.7, script)
    s = run.result.safety
    # 20 NaN frames and 20 over-range frames are sent; the loop looks at the newest frame of
    # each cycle, so a busy machine that runs fewer cycles counts fewer (exact counts: the
    # simulated-clock tests in test_run_loop_logic.py).
    assert s.ft_dropped_nan >= 5 and s.ft_dropped_over_range >= 5
    assert s.ft_stale_events >= 2 and s.input_errors == 0
    assert run.result.stop_reason == "duration"
    assert run.result.device_counters["left_ft"].bad_frames >= 5  # rejected by the driver
    bad = [c for c in run.cycles if run.fired[0.8] + 0.045 <= c.t_s < run.fired[1.2]]
    assert bad and all(c.speeds_qpps == (0, 0) for c in bad)


# ---- CiA 402 drives on python-can's virtual bus ------------------------------------------------

def _cia402(channel: str):
    def patch(data: dict) -> None:
        data["drive"] = {"backend": "cia402", "cia402": {
            "interface": "virtual", "channel": channel, "bitrate": None,
            "left_node_id": 1, "right_node_id": 2, "counts_per_rev": 4096,
            "left_direction": 1, "right_direction": 1}}
    return patch


@pytest.fixture
def cia402_bus(can_channel):
    import can

    from walker.hardware.emulators.cia402 import CiA402DriveEmulator

    drives = [CiA402DriveEmulator(can_channel, n, max_lifetime_s=20).start() for n in (1, 2)]
    spy = can.Bus(interface="virtual", channel=can_channel, receive_own_messages=False)
    frames: list[tuple[int, bytes]] = []
    stop = threading.Event()

    def listen():
        while not stop.is_set():
            msg = spy.recv(0.05)
            if msg is not None:
                frames.append((msg.arbitration_id, bytes(msg.data)))
    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    yield can_channel, drives, frames
    stop.set()
    thread.join(1.0)
    spy.shutdown()
    for d in drives:
        d.stop()


def test_cia402_watchdog_before_enable_and_zero_before_disable(emu, cia402_bus):
    channel, drives, frames = cia402_bus
    stop = threading.Event()
    profile = emulated_profile(emu, _cia402(channel))
    run = run_loop(emu, None, [*walk_script(emu), (1.2, stop.set)], profile=profile, stop=stop)
    assert run.result.stop_reason == "stopped"
    assert max(c.status.command.u_mps for c in run.cycles) > 0.2
    # On the bus, node 1: the consumer heartbeat (0x1016) is written before the controlword
    # that enables operation (0x000F), the last RPDO while enabled carries speed 0, and the
    # drive is then stopped by quick stop (SPEC 11.1, resolution 5), never left to coast.
    sdo = [(i, d) for i, (cid, d) in enumerate(frames) if cid == 0x601 and d[0] & 0xE0 == 0x20]
    watchdog = next(i for i, d in sdo if struct.unpack_from("<HB", d, 1) == (0x1016, 1))
    enable = next(i for i, d in sdo if struct.unpack_from("<HB", d, 1) == (0x6040, 0)
                  and struct.unpack_from("<H", d, 4)[0] == 0x000F)
    assert watchdog < enable
    rpdo = [struct.unpack("<Hi", d) for cid, d in frames if cid == 0x201]
    last_enabled = max(i for i, (cw, _) in enumerate(rpdo) if cw == 0x000F)
    assert rpdo[last_enabled][1] == 0 and max(v for _, v in rpdo) > 0
    assert all(cw == 0x0002 and v == 0 for cw, v in rpdo[last_enabled + 1:])
    assert all(d.state == "switch on disabled" and d.coast_events == [] for d in drives)
    assert run.result.shutdown == ("zero", "disable", "close")


def test_cia402_drive_fault_stops_the_run(emu, cia402_bus):
    channel, drives, _ = cia402_bus
    profile = emulated_profile(emu, _cia402(channel))
    run = run_loop(emu, 3.0, [*walk_script(emu), (0.9, lambda: drives[1].inject_fault())],
                   profile=profile)
    assert run.result.stop_reason == "fault"
    assert "right drive (node 2)" in run.result.fault and "fault" in run.result.fault
    assert drives[0].velocity == 0 and drives[1].velocity == 0
