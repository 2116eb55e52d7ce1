"""The safe real-time control loop: the controller at 100 Hz against a `RobotIO` (SPEC 1, 2, 9).

`ControlLoop.run` is the whole life of a run:

1. Start-up. `io.open()` (each device must answer), then wait until every stream has delivered
   (both handle sensors, the lidar, the odometry) within `SafetyConfig.startup_timeout_s`.
2. Tare. The caller's `confirm_tare` runs first (the CLI asks the user to take their hands off
   the handles); then `SafetyConfig.tare_s` of frames go to `Controller.tare` (SPEC 2, T-32:
   static bias and rest noise).
3. Arm. The device-side watchdog is set *before* the drives are enabled, so from the first
   powered instant a dead or stalled process stops the wheels by itself.
4. Cycles at `LoopConfig.rate_hz` on `time.monotonic()`: absolute deadlines `t0 + k T` (no
   drift). Their phase follows the F/T frames' arrival, `align_margin_s` (1 ms) after it, for
   the least latency; it is corrected once a second by at most 1 ms as the sensor clock
   drifts. The loop sleeps
   until `spin_s` before each deadline and spins for the rest: a typical cycle starts within
   microseconds of its deadline, where `time.sleep` alone overshoots by 50 µs or more. The
   tail depends on the OS scheduler and on other threads holding the interpreter (measured by
   `benchmarks/bench_run_loop.py`). A cycle that ends after the next deadline is an overrun;
   the missed deadlines are skipped, never run in a burst.
5. Shutdown, on every exit (duration reached, `stop` set by Ctrl-C/SIGTERM, a fault, a bug):
   zero command, then disable, then `io.close()`, then the run log is drained and closed.

Safety rules, checked every cycle in this order (each is counted in `SafetyCounters`):

- Drive fault or lost link (`io.fault()` every `fault_check_s`, or a `HardwareError` from any
  device call): stop, disable, end the run with `stop_reason = "fault"` (the CLI exits 3).
- A new F/T frame with a NaN/inf value, or with a force or torque beyond the sensor's range
  (`max_force_n`, `max_torque_nm`), is dropped and counted; the previous good frame stays.
- F/T frames older than `ft_stale_s` (30 ms: three sensor periods): zero command, the
  controller is not stepped on old inputs, and it restarts from rest (`Controller.reset`, the
  calibration kept) when frames come back, so no old velocity resumes.
- Hands off (SPEC 2, `WrenchInputs.hands_on`): zero command (the controller gives zero too).
  The grip detector declares the hands off once both channels have been at rest for its
  deviation window (`wrench.n_deviations` samples, 0.8 s by default); until then the
  admittance coasts down, the push being gone.
- No scan, or a scan older than `lidar_stale_s` (150 ms: six scans): no forward motion,
  `u <= 0`; turning and backing away stay possible.
- Limits: the controller's one `CommandLimiter` (speed limits, then acceleration limits on
  speeding up only) runs inside `Controller.step`; the gates above only stop (towards zero),
  which the limiter never slows down, so a safety rule takes effect in the same cycle. The
  command sent is handed back (`Controller.command_sent`), so the limiter ramps from it: a
  released stop does not jump back to the controller's speed.

The simulator runs this same loop: on a simulated clock (`walker.sim.clock_io.SimClockIO`,
`clock` and `sleep` its own) for `walker sim`, paced to the wall clock for `walker run`. A robot
IO that has `read_map_pose()` (a localiser; the simulator's true pose when a scenario fuses its
map) gives the controller its pose in the static map (SPEC 7).

Ctrl-C and SIGTERM are the caller's: it sets `stop` (a `threading.Event`); the loop finishes
the cycle and shuts down as above. The run log is written by a background thread (serialising
and file writes stay off the real-time thread), in call order.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import numpy as np

from walker.core.config import LimitsConfig
from walker.core.controller import Controller
from walker.core.messages import Command, Odometry, Wrench
from walker.core.record import ControllerRecord
from walker.errors import ConfigError, HardwareError, InputError
from walker.hardware.interfaces import SensorCounters
from walker.runtime.loop_config import LoopConfig, SafetyConfig
from walker.runtime.robot_io import RobotIO, SupportsGroundTruth

StopReason = Literal["duration", "stopped", "fault"]
Gate = Literal["ft_stale", "hands_off", "lidar_stale"]

_ZERO = Command(0.0, 0.0)
_REALIGN_EVERY = 100  # cycles between phase corrections (1 s at 100 Hz)
_REALIGN_STEP_S = 0.001  # largest phase correction at a time, s
_REALIGN_DEADBAND_S = 0.00025  # phase errors below this are left alone, s


@dataclass(frozen=True)
class TimingStats:
    """Percentiles of a timing series, milliseconds."""

    p50_ms: float
    p99_ms: float
    max_ms: float
    n: int

    @classmethod
    def of(cls, samples_s: list[float] | np.ndarray) -> TimingStats | None:
        a = np.asarray(samples_s, dtype=np.float64) * 1e3
        if a.size == 0:
            return None
        return cls(float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max()),
                   int(a.size))

    def to_json(self) -> dict[str, float | int]:
        return {"p50_ms": self.p50_ms, "p99_ms": self.p99_ms, "max_ms": self.max_ms, "n": self.n}


@dataclass
class SafetyCounters:
    """What the safety rules did during a run.

    Attributes:
        ft_dropped_nan: F/T frames dropped for a NaN or infinite value.
        ft_dropped_over_range: F/T frames dropped for a value beyond the sensor range.
        ft_stale_events: times the F/T frames went stale (zero command).
        ft_stale_cycles: cycles spent with stale F/T frames.
        lidar_stale_events: times the scan went stale (no forward motion).
        lidar_stale_cycles: cycles spent with a stale (or no) scan.
        hands_off_stops: times the hands came off while the robot was commanded to move.
        safety_stops: zero commands forced by a rule: F/T stale events, hands-off stops, faults.
        input_errors: cycles the controller refused its inputs (zero command).
        log_errors: run log writes that failed (the run goes on).
        shield_interventions: times the motion shield (SPEC 12) began to limit the command.
        shield_cycles: cycles in which it limited the command.
        blind_cycles: cycles with the lidar blind (SPEC 12.2).
        state_switches: changes of the controller's state between cycles.
    """

    ft_dropped_nan: int = 0
    ft_dropped_over_range: int = 0
    ft_stale_events: int = 0
    ft_stale_cycles: int = 0
    lidar_stale_events: int = 0
    lidar_stale_cycles: int = 0
    hands_off_stops: int = 0
    safety_stops: int = 0
    input_errors: int = 0
    log_errors: int = 0
    shield_interventions: int = 0
    shield_cycles: int = 0
    blind_cycles: int = 0
    state_switches: int = 0


@dataclass(frozen=True)
class CycleStatus:
    """The newest cycle, for live displays and tests (read it, do not keep a reference chain).

    Attributes:
        cycle: cycle number since arming.
        t_s: time since arming, s.
        state, mode: the controller's state and how its command was made ("-" when it was
            not stepped).
        u_d, omega_d: admittance velocities, m/s and rad/s.
        force_n, torque_nm: F_h and tau_h after the deadband.
        hands_on: the controller's hands-on decision.
        damping_ns_per_m: linear damping for the next step.
        controller_command: the controller's command.
        command: the command sent, after the safety rules and the limits.
        gate: the safety rule that changed the command, or None.
        ft_age_s, lidar_age_s: age of the newest F/T frame (the older side) and scan, s.
        shield: what the motion shield did (SPEC 12.1 reasons; "-" when not stepped).
        blind: the lidar counted as blind (SPEC 12.2).
        clearance_m: the shield's footprint-to-obstacle distance at the last scan (inf: none
            within reach).
        record: the controller's full record of the cycle (None when it was not stepped).
    """

    cycle: int
    t_s: float
    state: str
    mode: str
    u_d: float
    omega_d: float
    force_n: float
    torque_nm: float
    hands_on: bool
    damping_ns_per_m: float
    controller_command: Command
    command: Command
    gate: Gate | None
    ft_age_s: float
    lidar_age_s: float
    shield: str = "-"
    blind: bool = False
    clearance_m: float = math.inf
    record: ControllerRecord | None = None


@dataclass(frozen=True)
class LoopResult:
    """Outcome and statistics of a run.

    Attributes:
        stop_reason: "duration", "stopped" (Ctrl-C, SIGTERM, the caller) or "fault".
        fault: the fault message when `stop_reason` is "fault".
        duration_s: time from arming to the last cycle, s.
        cycles: control cycles run.
        rate_hz: the configured rate, Hz.
        period: cycle start-to-start times.
        jitter: cycle start minus its deadline (>= 0).
        work: time spent in each cycle.
        latency: newest F/T frame's arrival to its command being sent (cycles with a new frame).
        overruns: cycles that ended after the next deadline.
        safety: what the safety rules did.
        states_visited: controller states in order, consecutive repeats removed.
        time_in_state_s: seconds per controller state.
        max_u_cmd_mps, min_u_cmd_mps, max_abs_omega_cmd_radps: extremes of the commands sent.
        min_lidar_clearance_m: the smallest footprint-to-obstacle distance the shield measured
            in the scans (inf: nothing within its reach; JSON gives the reach instead, with
            `min_lidar_clearance_beyond_reach: true`).
        shutdown: the shutdown steps done, in order ("zero", "disable", "close", "log"); a step
            that failed is listed as "<step> failed: <why>".
        device_counters: the IO's sensor health counters at the end.
        log_counts: messages per run log topic, if there was a log.
    """

    stop_reason: StopReason
    fault: str | None
    duration_s: float
    cycles: int
    rate_hz: float
    period: TimingStats | None
    jitter: TimingStats | None
    work: TimingStats | None
    latency: TimingStats | None
    overruns: int
    safety: SafetyCounters
    states_visited: tuple[str, ...]
    time_in_state_s: dict[str, float]
    max_u_cmd_mps: float
    min_u_cmd_mps: float
    max_abs_omega_cmd_radps: float
    shutdown: tuple[str, ...]
    min_lidar_clearance_m: float = math.inf
    clearance_reach_m: float = 0.0
    device_counters: dict[str, SensorCounters] = field(default_factory=dict)
    log_counts: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON-ready dict (times in the units of each key's suffix)."""
        def stats(s: TimingStats | None) -> dict[str, float | int] | None:
            return s.to_json() if s is not None else None
        return {
            "stop_reason": self.stop_reason,
            "fault": self.fault,
            "duration_s": self.duration_s,
            "cycles": self.cycles,
            "rate_hz": self.rate_hz,
            "period": stats(self.period),
            "jitter": stats(self.jitter),
            "work": stats(self.work),
            "latency": stats(self.latency),
            "overruns": self.overruns,
            "safety": asdict(self.safety),
            "states_visited": list(self.states_visited),
            "time_in_state_s": dict(self.time_in_state_s),
            "max_u_cmd_mps": self.max_u_cmd_mps,
            "min_u_cmd_mps": self.min_u_cmd_mps,
            "max_abs_omega_cmd_radps": self.max_abs_omega_cmd_radps,
            "state_switches_per_min": (self.safety.state_switches / (self.duration_s / 60.0)
                                       if self.duration_s > 0 else 0.0),
            "blind_time_s": self.safety.blind_cycles / self.rate_hz,
            "shield_time_s": self.safety.shield_cycles / self.rate_hz,
            "min_lidar_clearance_m": (self.min_lidar_clearance_m
                                      if math.isfinite(self.min_lidar_clearance_m)
                                      else self.clearance_reach_m),
            "min_lidar_clearance_beyond_reach": not math.isfinite(self.min_lidar_clearance_m),
            "shutdown": list(self.shutdown),
            "device_counters": {k: asdict(v) for k, v in self.device_counters.items()},
            "log_counts": dict(self.log_counts),
        }


class _LogThread:
    """Writes run log calls in a background thread, in the order they were made."""

    def __init__(self, log: Any) -> None:
        self._log = log
        self._queue: queue.SimpleQueue[tuple[str, tuple[Any, ...]] | None] = queue.SimpleQueue()
        self.errors = 0
        self.first_error: str | None = None
        self._thread = threading.Thread(target=self._run, name="walker-runlog", daemon=True)
        self._thread.start()

    def put(self, method: str, *args: Any) -> None:
        self._queue.put((method, args))

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            method, args = item
            try:
                getattr(self._log, method)(*args)
            except Exception as exc:  # noqa: BLE001 - a full disk must not stop the robot loop
                self.errors += 1
                if self.first_error is None:
                    self.first_error = f"{type(exc).__name__}: {exc}"

    def close(self, timeout_s: float = 30.0) -> None:
        """Write what is queued, then close the log."""
        self._queue.put(None)
        self._thread.join(timeout=timeout_s)
        self._log.close()


class _Fault(Exception):
    """A device fault detected inside a cycle; ends the run."""


def _frame_problem(w: Wrench, max_force: float, max_torque: float) -> str | None:
    values = (*w.force_n, *w.torque_nm)
    if not all(math.isfinite(v) for v in values):
        return "nan"
    if any(abs(v) > max_force for v in w.force_n) or any(abs(v) > max_torque
                                                          for v in w.torque_nm):
        return "over_range"
    return None


class ControlLoop:
    """The controller at a fixed rate against a robot, with the safety rules of the module.

    Args:
        io: the robot (hardware or simulator).
        controller: the controller; it is tared during start-up.
        safety: thresholds of the safety rules.
        limits: the base's limits; they must be the controller's (`config.limits`), whose
            limiter is the one every command goes through.
        loop: timing.
        log: a `walker.io.runlog.RunLog` (or anything with its methods) to write; the loop closes
            it at shutdown.
        on_armed: called once, right after the drives are enabled.
        on_cycle: called after every cycle with its `CycleStatus`, on the loop's thread (keep
            it short: it counts as cycle work).
        clock, sleep: time source and sleep (s); the defaults are `time.monotonic` and
            `time.sleep`.

    Attributes:
        status: the newest `CycleStatus` (None before the first cycle), for a live display in
            another thread.
        armed: True while the drives are enabled.
    """

    def __init__(
        self,
        io: RobotIO,
        controller: Controller,
        *,
        safety: SafetyConfig | None = None,
        limits: LimitsConfig | None = None,
        loop: LoopConfig | None = None,
        log: Any | None = None,
        on_armed: Callable[[], None] | None = None,
        on_cycle: Callable[[CycleStatus], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.io = io
        self.controller = controller
        self.safety = safety or SafetyConfig()
        if limits is not None and limits != controller.config.limits:
            raise ConfigError("the loop's limits differ from the controller's config.limits; "
                              "configure the limits once, in the controller's configuration")
        self.loop_config = loop or LoopConfig()
        self._log = log
        self._on_armed = on_armed
        self._on_cycle = on_cycle
        self._clock = clock
        self._sleep = sleep
        self.status: CycleStatus | None = None
        self.armed = False
        self.counters = SafetyCounters()

    # ---- start-up ----------------------------------------------------------------------------
    def _wait_for_streams(self, stop: threading.Event) -> None:
        io, clock = self.io, self._clock
        deadline = clock() + self.safety.startup_timeout_s
        missing: list[str] = []
        while clock() < deadline and not stop.is_set():
            left, right = io.read_wrenches()
            missing = [name for name, value in (("left F/T sensor", left),
                                                ("right F/T sensor", right),
                                                ("lidar", io.read_scan()),
                                                ("wheel odometry", io.read_odometry()))
                       if value is None]
            if not missing:
                return
            self._sleep(0.01)
        if stop.is_set():
            return
        raise HardwareError(f"no data from {', '.join(missing)} within "
                            f"{self.safety.startup_timeout_s:.1f} s of start-up")

    def _collect_tare(self, stop: threading.Event) -> tuple[list[Wrench], list[Wrench]]:
        """Good frames of each handle over `tare_s` (each frame once)."""
        io, clock, s = self.io, self._clock, self.safety
        lefts: list[Wrench] = []
        rights: list[Wrench] = []
        last = [math.nan, math.nan]
        end = clock() + s.tare_s
        while clock() < end and not stop.is_set():
            for i, w in enumerate(io.read_wrenches()):
                if w is None or w.stamp_s == last[i]:
                    continue
                last[i] = w.stamp_s
                if _frame_problem(w, s.max_force_n, s.max_torque_nm) is None:
                    (lefts if i == 0 else rights).append(w)
            self._sleep(0.5 / self.loop_config.rate_hz)
        if not stop.is_set() and (len(lefts) < 2 or len(rights) < 2):
            raise HardwareError(f"tare: only {len(lefts)} left and {len(rights)} right usable "
                                f"F/T frames in {s.tare_s:.2f} s")
        return lefts, rights

    # ---- the run -----------------------------------------------------------------------------
    def run(self, duration_s: float | None = None, *, stop: threading.Event | None = None,
            confirm_tare: Callable[[], None] | None = None) -> LoopResult:
        """Start up, tare, arm, run cycles, shut down (module docstring).

        Args:
            duration_s: run this long after arming, s; None runs until `stop` or a fault.
            stop: set it (from a signal handler, another thread) to end the run cleanly.
            confirm_tare: called before the tare window (e.g. to ask for hands off); an
                exception from it aborts the start-up.

        Returns:
            The statistics; `stop_reason == "fault"` carries the fault message.

        Raises:
            HardwareError: a device does not answer at start-up or the tare gets no frames.
        """
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise ConfigError(f"duration must be a positive number of seconds, got {duration_s!r}")
        stop = stop or threading.Event()
        self.counters = SafetyCounters()
        writer = _LogThread(self._log) if self._log is not None else None
        shutdown: list[str] = []
        old_switch = sys.getswitchinterval()
        result: LoopResult | None = None
        try:
            self.io.open()
            self._wait_for_streams(stop)
            if confirm_tare is not None and not stop.is_set():
                confirm_tare()
            if not stop.is_set():
                left, right = self._collect_tare(stop)
                if not stop.is_set():
                    self.controller.tare(left, right)
            if self.loop_config.switch_interval_s is not None:
                sys.setswitchinterval(self.loop_config.switch_interval_s)
            result = self._cycles(duration_s, stop, writer, shutdown)
        finally:
            sys.setswitchinterval(old_switch)
            self._shutdown(shutdown, writer)
        if writer is not None:
            self.counters.log_errors = writer.errors
        return replace(result, shutdown=tuple(shutdown), device_counters=self._device_counters(),
                       log_counts=self._log_counts())

    def _device_counters(self) -> dict[str, SensorCounters]:
        try:
            return dict(self.io.counters())
        except Exception:  # noqa: BLE001 - counters are informative; a lost device has none
            return {}

    def _log_counts(self) -> dict[str, int]:
        counts = getattr(self._log, "counts", None)
        return dict(counts()) if callable(counts) else {}

    def _shutdown(self, steps: list[str], writer: _LogThread | None) -> None:
        io = self.io
        if self.armed:
            for name, action in (("zero", lambda: io.send_command(_ZERO)),
                                 ("disable", io.disable)):
                try:
                    action()
                    steps.append(name)
                    if name == "zero" and writer is not None:
                        writer.put("command", self._clock(), _ZERO)
                except Exception as exc:  # noqa: BLE001 - go on stopping whatever failed
                    steps.append(f"{name} failed: {exc}")
            self.armed = False
        try:
            io.close()
            steps.append("close")
        except Exception as exc:  # noqa: BLE001
            steps.append(f"close failed: {exc}")
        if writer is not None:
            try:
                writer.close()
                steps.append("log")
            except Exception as exc:  # noqa: BLE001
                steps.append(f"log failed: {exc}")

    def _first_deadline(self, period: float) -> float:
        """The first deadline: `align_margin_s` after the newest F/T frame's arrival phase.

        The sensors stream at about the loop rate, so a cycle that starts just after a frame
        arrives sends its command with the least latency. The phase is set here at arming and
        then followed (`_REALIGN_EVERY`), as the sensor's clock drifts against the host's.
        """
        now = self._clock()
        margin = self.loop_config.align_margin_s
        if margin is None:
            return now
        stamps = [w.stamp_s for w in self.io.read_wrenches() if w is not None]
        if not stamps:
            return now
        phase = max(stamps) + margin
        return phase + math.ceil((now - phase) / period) * period

    def _cycles(self, duration_s: float | None, stop: threading.Event,
                writer: _LogThread | None, shutdown: list[str]) -> LoopResult:
        io, ctl, s = self.io, self.controller, self.safety
        clock, sleep = self._clock, self._sleep
        period = 1.0 / self.loop_config.rate_hz
        spin = self.loop_config.spin_s
        counters = self.counters
        has_truth = isinstance(io, SupportsGroundTruth)
        read_map_pose = getattr(io, "read_map_pose", None)

        starts: list[float] = []
        jitters: list[float] = []
        works: list[float] = []
        latencies: list[float] = []
        overruns = 0
        states: list[str] = []
        time_in_state: dict[str, float] = {}
        max_u, min_u, max_w = 0.0, 0.0, 0.0
        last_state: str | None = None
        shielding = False
        min_clear = math.inf

        fault: str | None = None
        reason: StopReason = "stopped"
        good: list[Wrench | None] = [None, None]  # last good frame per handle
        seen = [math.nan, math.nan]  # stamp of the last frame looked at per handle
        logged_ft = -math.inf
        last_scan_stamp = math.nan
        last_odom_stamp = -math.inf
        last_truth_stamp = -math.inf
        ft_stale = lidar_stale = False
        moving = False
        next_fault_check = -math.inf

        if not stop.is_set():
            io.set_watchdog(s.watchdog_s)  # before enabling: see the module docstring
            io.enable()
            self.armed = True
            if self._on_armed is not None:
                self._on_armed()
        t0 = self._first_deadline(period)
        armed_at = t0
        margin = self.loop_config.align_margin_s
        phase_sin = phase_cos = 0.0  # circular mean of the frames' arrival phase
        phase_n = 0
        k = 0
        prev_start = t0 - period
        start = t0
        while self.armed and not stop.is_set():
            deadline = t0 + k * period
            wait = deadline - clock() - spin
            if wait > 0:
                sleep(wait)
            while clock() < deadline:
                pass
            start = clock()
            if duration_s is not None and start - armed_at >= duration_s:
                reason = "duration"
                break
            dt = start - prev_start
            prev_start = start
            starts.append(start)
            jitters.append(start - deadline)
            try:
                if start >= next_fault_check:
                    next_fault_check = start + s.fault_check_s
                    problem = io.fault()
                    if problem is not None:
                        raise _Fault(problem)

                # --- F/T frames: drop bad ones, keep the last good one per handle.
                fresh = False
                for i, w in enumerate(io.read_wrenches()):
                    if w is None or w.stamp_s == seen[i]:
                        continue
                    seen[i] = w.stamp_s
                    problem = _frame_problem(w, s.max_force_n, s.max_torque_nm)
                    if problem == "nan":
                        counters.ft_dropped_nan += 1
                    elif problem == "over_range":
                        counters.ft_dropped_over_range += 1
                    else:
                        good[i] = w
                        fresh = True
                left, right = good
                ft_age = (start - min(left.stamp_s, right.stamp_s)
                          if left is not None and right is not None else math.inf)
                now_ft_stale = ft_age > s.ft_stale_s
                if now_ft_stale and not ft_stale:
                    counters.ft_stale_events += 1
                    counters.safety_stops += 1
                    ctl.reset()  # no old velocity may resume when frames come back
                ft_stale = now_ft_stale
                if ft_stale:
                    counters.ft_stale_cycles += 1

                # --- Lidar and odometry.
                scan = io.read_scan()
                lidar_age = start - scan.stamp_s if scan is not None else math.inf
                now_lidar_stale = lidar_age > s.lidar_stale_s
                if now_lidar_stale and not lidar_stale:
                    counters.lidar_stale_events += 1
                lidar_stale = now_lidar_stale
                if lidar_stale:
                    counters.lidar_stale_cycles += 1
                odom = io.read_odometry()

                # --- Controller, then the rules, then the limits.
                rec: ControllerRecord | None = None
                gate: Gate | None = None
                if ft_stale or left is None or right is None:
                    gate = "ft_stale"
                    raw = _ZERO
                else:
                    base = odom if odom is not None else Odometry(start)
                    try:
                        rec = ctl.step(left, right, scan, replace(base, stamp_s=start), dt,
                                       map_pose=read_map_pose() if read_map_pose else None)
                        raw = rec.command
                    except InputError:
                        counters.input_errors += 1
                        raw = _ZERO
                    if rec is not None and not rec.inputs.hands_on:
                        gate = "hands_off"
                        if moving:
                            counters.hands_off_stops += 1
                            counters.safety_stops += 1
                        raw = _ZERO
                cmd = raw
                if gate is None and lidar_stale and cmd.u_mps > 0:
                    gate = "lidar_stale"
                    cmd = Command(0.0, cmd.omega_radps)
                if gate in ("ft_stale", "hands_off"):
                    cmd = _ZERO
                io.send_command(cmd)
                ctl.command_sent(cmd)
                sent = clock()
                moving = cmd.u_mps != 0.0 or cmd.omega_radps != 0.0
                if fresh:
                    newest = max(left.stamp_s, right.stamp_s)  # type: ignore[union-attr]
                    latencies.append(sent - newest)
                    if margin is not None:
                        angle = math.tau * ((start - newest) % period) / period
                        phase_sin += math.sin(angle)
                        phase_cos += math.cos(angle)
                        phase_n += 1

                # --- Log and statistics.
                if writer is not None:
                    newest = max(left.stamp_s if left else -math.inf,
                                 right.stamp_s if right else -math.inf)
                    if fresh and left is not None and right is not None and newest > logged_ft:
                        writer.put("wrenches", newest, left, right)
                        logged_ft = newest
                    if scan is not None and scan.stamp_s != last_scan_stamp:
                        writer.put("scan", scan)
                    if odom is not None and odom.stamp_s > last_odom_stamp:
                        writer.put("odometry", odom)
                        last_odom_stamp = odom.stamp_s
                    if has_truth:
                        truth = io.ground_truth()  # type: ignore[attr-defined]
                        if truth is not None and truth[0] > last_truth_stamp:
                            writer.put("ground_truth", *truth)
                            last_truth_stamp = truth[0]
                    if rec is not None:
                        writer.put("record", rec, {"gate": gate, "cycle": k})
                    writer.put("command", start, cmd)
                if scan is not None:
                    last_scan_stamp = scan.stamp_s
                if rec is not None:
                    if not states or states[-1] != rec.state:
                        states.append(rec.state)
                    time_in_state[rec.state] = time_in_state.get(rec.state, 0.0) + dt
                    if last_state is not None and rec.state != last_state:
                        counters.state_switches += 1
                    last_state = rec.state
                    sh = rec.shield
                    if sh is not None:
                        if sh.intervened:
                            counters.shield_cycles += 1
                            counters.shield_interventions += not shielding
                        shielding = sh.intervened
                        min_clear = min(min_clear, sh.clearance_m)
                    counters.blind_cycles += rec.blind
                max_u = max(max_u, cmd.u_mps)
                min_u = min(min_u, cmd.u_mps)
                max_w = max(max_w, abs(cmd.omega_radps))
                status = CycleStatus(
                    cycle=k, t_s=start - t0,
                    state=rec.state if rec else "-", mode=rec.mode if rec else "-",
                    u_d=rec.u_d if rec else 0.0, omega_d=rec.omega_d if rec else 0.0,
                    force_n=rec.inputs.force_n if rec else 0.0,
                    torque_nm=rec.inputs.torque_nm if rec else 0.0,
                    hands_on=rec.inputs.hands_on if rec else False,
                    damping_ns_per_m=rec.damping_ns_per_m if rec else math.nan,
                    controller_command=raw, command=cmd, gate=gate,
                    ft_age_s=ft_age, lidar_age_s=lidar_age,
                    shield=rec.shield.reason if rec and rec.shield else "-",
                    blind=rec.blind if rec else False,
                    clearance_m=rec.shield.clearance_m if rec and rec.shield else math.inf,
                    record=rec)
                self.status = status
                if self._on_cycle is not None:
                    self._on_cycle(status)
            except (_Fault, HardwareError) as exc:
                fault = str(exc)
                reason = "fault"
                counters.safety_stops += 1
                break
            end = clock()
            works.append(end - start)
            k += 1
            if margin is not None and k % _REALIGN_EVERY == 0 and phase_n >= _REALIGN_EVERY // 4:
                # Follow the frames' arrival phase: the age of the newest frame at the cycle
                # start should be `margin`. Small steps, so no cycle is much shorter or longer.
                age = (math.atan2(phase_sin, phase_cos) / math.tau * period) % period
                error = math.remainder(age - margin, period)
                if abs(error) > _REALIGN_DEADBAND_S:
                    t0 -= max(-_REALIGN_STEP_S, min(_REALIGN_STEP_S, error))
                phase_sin = phase_cos = 0.0
                phase_n = 0
            if end > t0 + k * period:
                overruns += 1
                k = math.floor((end - t0) / period) + 1
        if fault is None and stop.is_set():
            reason = "stopped"
        period_samples = np.diff(np.asarray(starts, dtype=np.float64))
        return LoopResult(
            stop_reason=reason, fault=fault,
            duration_s=(starts[-1] - armed_at) if starts else 0.0,
            cycles=len(starts), rate_hz=self.loop_config.rate_hz,
            period=TimingStats.of(period_samples), jitter=TimingStats.of(jitters),
            work=TimingStats.of(works), latency=TimingStats.of(latencies),
            overruns=overruns, safety=counters, states_visited=tuple(states),
            time_in_state_s=time_in_state, max_u_cmd_mps=max_u, min_u_cmd_mps=min_u,
            max_abs_omega_cmd_radps=max_w, shutdown=tuple(shutdown),
            min_lidar_clearance_m=min_clear, clearance_reach_m=ctl.shield.reach_m)
