"""The control loop's rules on a scripted robot with a simulated clock (walker.runtime.loop).

A `FakeRobot` produces F/T frames at 100 Hz and scans at 40 Hz on a fake clock that only the
loop's own `sleep` advances, so every safety rule is checked at an exact time, independent of
the machine's load. The same rules against the protocol emulators, in real time, are in
test_run_loop.py.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from walker.core.config import LimitsConfig
from walker.core.controller import Controller
from walker.core.limits import CommandLimiter
from walker.core.messages import Command, LaserScan, Odometry, Wrench
from walker.errors import ConfigError, HardwareError
from walker.hardware.interfaces import SensorCounters
from walker.runtime.loop import ControlLoop
from walker.runtime.loop_config import LoopConfig, SafetyConfig

pytestmark = pytest.mark.timeout(30)

GRIP_N = 8.0
PUSH_N = 15.0


class FakeClock:
    """Monotonic seconds that advance only by sleeping (plus 1 µs per reading, so that a
    busy-wait ends)."""

    def __init__(self, t0: float = 100.0) -> None:
        self.t = t0

    def __call__(self) -> float:
        self.t += 1e-6
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(0.0, dt)


def room_scan(stamp: float) -> LaserScan:
    n = 1081
    angles = -math.radians(135) + math.radians(0.25) * np.arange(n)
    with np.errstate(divide="ignore"):
        ahead = np.where(np.cos(angles) > 1e-9, 12.0 / np.cos(angles), np.inf)
        side = np.where(np.abs(np.sin(angles)) > 1e-9, 4.0 / np.abs(np.sin(angles)), np.inf)
    return LaserScan(stamp, -math.radians(135), math.radians(0.25), 0.06, 20.0,
                     np.minimum(ahead, side))


def walk(t: float) -> tuple[float, float]:
    """Grip at 0.3 s, push from 0.6 s: the grip bias (SPEC 2) is captured before the push."""
    return (GRIP_N if t > 0.3 else 0.0), (PUSH_N if t > 0.6 else 0.0)


class FakeRobot:
    """A `RobotIO` whose sensors follow a script of the fake clock's time since arming.

    `hands(t)` returns (grip N, push N) for both handles; `ft_stall`, `lidar_stall`,
    `bad_frames` are (start, end) windows in time since arming; `fail_at` makes `fault()`
    report from that time on; `calls` lists the lifecycle calls in order.
    """

    def __init__(self, clock: FakeClock, hands=None) -> None:
        self.clock = clock
        self.hands = hands or walk
        self.ft_stall: tuple[float, float] | None = None
        self.lidar_stall: tuple[float, float] | None = None
        self.bad_frames: tuple[float, float, tuple[float, float, float]] | None = None
        self.fail_at: float | None = None
        self.send_fails_at: float | None = None
        self.calls: list[str] = []
        self.commands: list[tuple[float, Command]] = []
        self.armed_at: float | None = None
        self.enabled = False
        self.no_lidar = False
        self.phase_s = lambda t: 0.0  # offset of the sensor's frame times, by time since arming

    def _t(self) -> float:
        return self.clock.t - (self.armed_at if self.armed_at is not None else self.clock.t)

    @staticmethod
    def _in(window, t) -> bool:
        return window is not None and window[0] <= t < window[1]

    def open(self) -> None:
        self.calls.append("open")

    def close(self) -> None:
        self.calls.append("close")

    def read_wrenches(self):
        now = self.clock.t
        t = self._t()
        if self._in(self.ft_stall, t):
            t = self.ft_stall[0]  # the last frame is the one before the stall
            now = self.armed_at + t
        offset = self.phase_s(t)
        stamp = math.floor((now - offset) * 100.0) / 100.0 + offset  # frames at 100 Hz
        grip, push = self.hands(t) if self.armed_at is not None else (0.0, 0.0)
        force = (0.0, grip, push)
        if self.bad_frames is not None and self._in(self.bad_frames[:2], t):
            force = self.bad_frames[2]
        return Wrench(stamp, force), Wrench(stamp, force)

    def read_scan(self):
        if self.no_lidar:
            return None
        now, t = self.clock.t, self._t()
        if self._in(self.lidar_stall, t):
            now = self.armed_at + self.lidar_stall[0]
        return room_scan(math.floor(now * 40.0) / 40.0)

    def read_odometry(self):
        return Odometry(self.clock.t)

    def send_command(self, command: Command) -> None:
        if self.send_fails_at is not None and self._t() >= self.send_fails_at:
            raise HardwareError("drive link lost")
        if not self.enabled:
            raise HardwareError("command before enable")
        self.commands.append((self._t(), command))

    def enable(self) -> None:
        self.calls.append("enable")
        self.enabled = True
        self.armed_at = self.clock.t

    def disable(self) -> None:
        self.calls.append("disable")
        self.enabled = False

    def fault(self):
        if self.fail_at is not None and self.armed_at is not None and self._t() >= self.fail_at:
            return "drive fault (emulated)"
        return None

    def set_watchdog(self, timeout_s: float) -> None:
        self.calls.append(f"watchdog {timeout_s:g}")

    def counters(self):
        return {"left_ft": SensorCounters(frames_ok=1)}


class Recorder:
    """A run log stand-in that keeps the calls, to check what the loop logs and when."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple]] = []
        self.closed = False

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return lambda *args: self.calls.append((name, args))

    def close(self) -> None:
        self.closed = True

    def counts(self):
        return {}


def run(robot: FakeRobot, clock: FakeClock, duration: float = 2.0, **kwargs):
    loop = ControlLoop(robot, Controller(), clock=clock, sleep=clock.sleep,
                       safety=kwargs.pop("safety", SafetyConfig(tare_s=0.2)),
                       loop=kwargs.pop("loop", LoopConfig(switch_interval_s=None)), **kwargs)
    return loop, loop.run(duration)


def first_time(commands, predicate, after: float) -> float:
    return next(t for t, c in commands if t >= after and predicate(c))


@pytest.fixture
def clock():
    return FakeClock()


def test_pushing_with_grip_moves_and_the_shutdown_order(clock):
    robot = FakeRobot(clock)
    rec = Recorder()
    _, result = run(robot, clock, 2.0, log=rec)
    assert result.stop_reason == "duration" and result.fault is None
    assert result.cycles == 200 and result.overruns == 0
    assert result.jitter.max_ms < 0.1  # the fake clock only moves when the loop sleeps
    assert result.period.p50_ms == pytest.approx(10.0, abs=0.01)
    assert max(c.u_mps for _, c in robot.commands) > 0.3
    # Watchdog before enable; zero, then disable, then close; the log drained and closed.
    assert robot.calls == ["open", "watchdog 0.2", "enable", "disable", "close"]
    assert robot.commands[-1][1] == Command(0.0, 0.0)
    assert result.shutdown == ("zero", "disable", "close", "log")
    assert rec.closed
    names = [name for name, _ in rec.calls]
    assert names.count("record") == 200
    assert names.count("command") == 201  # each cycle's, then the shutdown's zero
    assert names.count("wrenches") == 200 and names.count("scan") >= 79


def test_no_grip_no_motion(clock):
    robot = FakeRobot(clock, hands=lambda t: (0.0, PUSH_N))
    _, result = run(robot, clock, 1.0)
    assert all(c == Command(0.0, 0.0) for _, c in robot.commands)
    assert result.max_u_cmd_mps == 0.0


def test_stale_ft_frames_zero_the_command_within_two_cycles_of_30ms(clock):
    robot = FakeRobot(clock)
    robot.ft_stall = (1.5, 1.7)
    _, result = run(robot, clock, 2.2)
    moving = [c.u_mps for t, c in robot.commands if 1.4 <= t < 1.5]
    assert min(moving) > 0.3
    stopped = first_time(robot.commands, lambda c: c == Command(0.0, 0.0), 1.5)
    assert 1.5 + 0.030 < stopped <= 1.5 + 0.030 + 0.011
    assert all(c == Command(0.0, 0.0) for t, c in robot.commands if stopped <= t < 1.7)
    assert result.safety.ft_stale_events == 1 and result.safety.safety_stops == 1
    assert result.safety.ft_stale_cycles == pytest.approx(17, abs=1)
    # Frames back: the controller restarted from rest, the limiter ramps up again.
    after = [c.u_mps for t, c in robot.commands if t >= 1.71]
    assert after[0] < 0.05 and max(after) > after[0]
    ramp = np.diff([u for u in after[:20]])
    assert np.all(ramp <= 1.5 * 0.0101 + 1e-9)


def test_stale_lidar_forbids_forward_motion_but_not_turning(clock):
    robot = FakeRobot(clock)
    robot.lidar_stall = (1.0, 1.6)
    _, result = run(robot, clock, 1.8)
    stopped = first_time(robot.commands, lambda c: c.u_mps <= 0.0, 1.0)
    assert 1.0 + 0.150 < stopped <= 1.0 + 0.150 + 0.011 + 0.025
    assert all(c.u_mps <= 0.0 for t, c in robot.commands if stopped <= t < 1.6)
    assert result.safety.lidar_stale_events == 1
    assert max(c.u_mps for t, c in robot.commands if t > 1.7) > 0.0  # scans back


def test_no_scan_at_all_means_no_forward_motion(clock):
    robot = FakeRobot(clock)
    robot.no_lidar = True
    loop = ControlLoop(robot, Controller(), clock=clock, sleep=clock.sleep,
                       safety=SafetyConfig(tare_s=0.2, startup_timeout_s=0.1),
                       loop=LoopConfig(switch_interval_s=None))
    with pytest.raises(HardwareError, match="no data from lidar within 0.1 s"):
        loop.run(1.0)
    assert robot.calls == ["open", "close"]  # never enabled


@pytest.mark.parametrize("bad, counter", [((math.nan, GRIP_N, PUSH_N), "ft_dropped_nan"),
                                          ((0.0, GRIP_N, 900.0), "ft_dropped_over_range")])
def test_nan_and_over_range_frames_are_dropped_and_counted(clock, bad, counter):
    robot = FakeRobot(clock)
    robot.bad_frames = (1.0, 1.2, bad)
    _, result = run(robot, clock, 1.6)
    assert getattr(result.safety, counter) == pytest.approx(2 * 20, abs=2)  # both handles
    assert result.safety.ft_stale_events == 1  # 200 ms without a good frame
    assert result.stop_reason == "duration" and result.safety.input_errors == 0
    assert all(c == Command(0.0, 0.0) for t, c in robot.commands if 1.045 <= t < 1.2)


def test_a_drive_fault_stops_disables_and_reports(clock):
    robot = FakeRobot(clock)
    robot.fail_at = 1.0
    _, result = run(robot, clock, 3.0)
    assert result.stop_reason == "fault" and result.fault == "drive fault (emulated)"
    assert result.duration_s == pytest.approx(1.0, abs=0.06)  # fault_check_s = 50 ms
    assert robot.calls[-2:] == ["disable", "close"]
    assert robot.commands[-1][1] == Command(0.0, 0.0)
    assert result.shutdown == ("zero", "disable", "close")


def test_a_lost_link_stops_and_reports(clock):
    robot = FakeRobot(clock)
    robot.send_fails_at = 0.8
    _, result = run(robot, clock, 3.0)
    assert result.stop_reason == "fault" and "drive link lost" in result.fault
    assert robot.calls[-2:] == ["disable", "close"]
    assert result.shutdown[0].startswith("zero failed: drive link lost")


def test_hands_off_stops_and_is_counted(clock):
    robot = FakeRobot(clock, hands=lambda t: (GRIP_N if 0.3 < t < 1.2 else 0.0,
                                              PUSH_N if 0.6 < t < 1.2 else 0.0))
    _, result = run(robot, clock, 2.5)
    assert max(c.u_mps for t, c in robot.commands if t < 1.2) > 0.3
    # Letting go: the admittance coasts down until the grip detector has seen its rest
    # window (SPEC 2: n_deviations = 80 samples), then the stop is immediate.
    stopped = first_time(robot.commands, lambda c: c == Command(0.0, 0.0), 1.2)
    coasting = [c.u_mps for t, c in robot.commands if 1.2 <= t < stopped]
    assert 0.7 < stopped - 1.2 < 1.1 and min(coasting) > 0.1
    assert all(c == Command(0.0, 0.0) for t, c in robot.commands if t >= stopped)
    assert result.safety.hands_off_stops == 1


def test_stop_event_ends_the_run_cleanly(clock):
    robot = FakeRobot(clock)
    stop = threading.Event()
    loop = ControlLoop(robot, Controller(), clock=clock, sleep=clock.sleep,
                       safety=SafetyConfig(tare_s=0.2), loop=LoopConfig(switch_interval_s=None),
                       on_cycle=lambda s: stop.set() if s.t_s >= 0.5 else None)
    result = loop.run(None, stop=stop)
    assert result.stop_reason == "stopped" and result.cycles == 51
    assert robot.calls[-2:] == ["disable", "close"]


def test_overruns_are_counted_and_missed_deadlines_skipped(clock):
    robot = FakeRobot(clock)

    calls = []

    def slow(status):
        calls.append(status.cycle)
        if len(calls) in (10, 11):
            clock.sleep(0.025)  # 2.5 periods of work
    _, result = run(robot, clock, 1.0, on_cycle=slow)
    assert result.overruns == 2
    assert result.cycles == 100 - 2 - 2  # two deadlines skipped after each overrun
    assert result.period.max_ms == pytest.approx(30.0, abs=0.1)


def test_cycles_follow_the_phase_of_the_ft_frames(clock):
    robot = FakeRobot(clock)
    robot.phase_s = lambda t: 0.0 if t < 1.0 else 0.0045  # the sensor's phase jumps 4.5 ms
    ages: list[tuple[float, float]] = []
    _, result = run(robot, clock, 8.0, on_cycle=lambda s: ages.append((s.t_s, s.ft_age_s)))
    before = [a for t, a in ages if 0.5 < t < 1.0]
    after = [a for t, a in ages if t > 7.0]
    assert all(a == pytest.approx(0.001, abs=1e-4) for a in before)  # aligned at arming
    assert any(a > 0.004 for t, a in ages if 1.0 < t < 2.0)  # the jump ...
    assert all(a == pytest.approx(0.001, abs=3e-4) for a in after)  # ... followed in 1 ms steps
    assert result.overruns == 0 and result.period.max_ms <= 11.0 + 1e-6


def test_command_limiter_speeds_up_gradually_and_stops_at_once():
    lim = CommandLimiter(LimitsConfig(u_max_mps=1.0, omega_max_radps=1.0, accel_max_mps2=1.0,
                                      alpha_max_radps2=2.0))
    assert lim.limit(Command(5.0, -5.0), 0.1) == Command(pytest.approx(0.1), pytest.approx(-0.2))
    for _ in range(20):
        cmd = lim.limit(Command(5.0, -5.0), 0.1)
    assert cmd == Command(1.0, -1.0)  # speed limits
    assert lim.limit(Command(0.2, 0.0), 0.01) == Command(0.2, 0.0)  # slowing: immediate
    assert lim.limit(Command(-0.5, 0.0), 0.01) == Command(pytest.approx(-0.01), 0.0)


def test_loop_config_is_validated():
    with pytest.raises(ConfigError, match="loop.rate_hz"):
        LoopConfig(rate_hz=0)
    with pytest.raises(ConfigError, match="loop.spin_s"):
        LoopConfig(spin_s=0.02)
    with pytest.raises(ConfigError, match="safety.ft_stale_s"):
        SafetyConfig(ft_stale_s=-1)
