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

A cycle is five parts, each its own module: `CycleScheduler` (deadlines, phase, overruns),
`SensorIntake` (frames, scans, odometry and their staleness), `SafetyRules` (the gates),
`RunStatistics` (timing, states, `LoopResult`) and `LogFanOut` (what the run log gets). This
module runs the life of a run around them.

Ctrl-C and SIGTERM are the caller's: it sets `stop` (a `threading.Event`); the loop finishes
the cycle and shuts down as above. The run log is written by a background thread (serialising
and file writes stay off the real-time thread), in call order.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from walker.control.protocol import LoopController
from walker.core.config import LimitsConfig, config_to_dict
from walker.core.messages import Command, Wrench
from walker.core.record import ControllerRecord
from walker.errors import ConfigError, HardwareError
from walker.hardware.interfaces import SensorCounters
from walker.runtime.cycle import control_cycle
from walker.runtime.intake import CycleInputs, SensorIntake, frame_problem
from walker.runtime.log_fanout import LogFanOut, LogThread
from walker.runtime.loop_config import LoopConfig, SafetyConfig
from walker.runtime.robot_io import RobotIO
from walker.runtime.run_stats import (
    LoopResult,
    RunStatistics,
    SafetyCounters,
    StopReason,
    TimingStats,
)
from walker.runtime.safety_rules import ZERO, Gate, SafetyRules
from walker.runtime.scheduler import CycleScheduler

__all__ = ["ControlLoop", "CycleStatus", "Gate", "LoopResult", "SafetyCounters", "StopReason",
           "TimingStats"]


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

    @classmethod
    def of(cls, k: int, t_s: float, rec: ControllerRecord | None, raw: Command,
           cmd: Command, gate: Gate | None, inputs: CycleInputs) -> CycleStatus:
        shield = rec.shield if rec is not None else None
        return cls(
            cycle=k, t_s=t_s,
            state=rec.state if rec else "-", mode=rec.mode if rec else "-",
            u_d=rec.u_d if rec else 0.0, omega_d=rec.omega_d if rec else 0.0,
            force_n=rec.inputs.force_n if rec else 0.0,
            torque_nm=rec.inputs.torque_nm if rec else 0.0,
            hands_on=rec.inputs.hands_on if rec else False,
            damping_ns_per_m=rec.damping_ns_per_m if rec else math.nan,
            controller_command=raw, command=cmd, gate=gate,
            ft_age_s=inputs.ft_age_s, lidar_age_s=inputs.lidar_age_s,
            shield=shield.reason if shield else "-",
            blind=rec.blind if rec else False,
            clearance_m=shield.clearance_m if shield else math.inf,
            record=rec)


class _Fault(Exception):
    """A device fault detected inside a cycle; ends the run."""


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
        controller: LoopController,
        *,
        safety: SafetyConfig | None = None,
        limits: LimitsConfig | None = None,
        loop: LoopConfig | None = None,
        log: Any | None = None,
        on_armed: Callable[[], None] | None = None,
        on_cycle: Callable[[CycleStatus], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        describe: dict[str, Any] | None = None,
    ) -> None:
        self.io = io
        self.describe = dict(describe or {})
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

    def setup_json(self) -> dict[str, Any]:
        """What the run log's `/walker/setup` holds (SPEC 17.1): the controller's configuration,
        the safety rules and the loop's settings, and what the caller describes (the
        `--controller`, the scenario and seed, the map), so the run can be replayed."""
        return {"format": 1, **self.describe,
                "config": config_to_dict(self.controller.config),
                "safety": dataclasses.asdict(self.safety),
                "loop": dataclasses.asdict(self.loop_config)}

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
                if frame_problem(w, s.max_force_n, s.max_torque_nm) is None:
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
        writer = LogThread(self._log) if self._log is not None else None
        shutdown: list[str] = []
        old_switch = sys.getswitchinterval()
        result: LoopResult | None = None
        try:
            self.io.open()
            if writer is not None and hasattr(self._log, "setup"):
                writer.put("setup", self._clock(), self.setup_json())
            self._wait_for_streams(stop)
            if confirm_tare is not None and not stop.is_set():
                confirm_tare()
            if not stop.is_set():
                left, right = self._collect_tare(stop)
                if not stop.is_set():
                    self.controller.tare(left, right)
                    if writer is not None and hasattr(self._log, "tare"):
                        writer.put("tare", self._clock(), left, right)
            if self.loop_config.switch_interval_s is not None:
                sys.setswitchinterval(self.loop_config.switch_interval_s)
            result = self._cycles(duration_s, stop, writer)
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

    def _shutdown(self, steps: list[str], writer: LogThread | None) -> None:
        io = self.io
        if self.armed:
            for name, action in (("zero", lambda: io.send_command(ZERO)),
                                 ("disable", io.disable)):
                try:
                    action()
                    steps.append(name)
                    if name == "zero" and writer is not None:
                        writer.put("command", self._clock(), ZERO)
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

    def _cycles(self, duration_s: float | None, stop: threading.Event,
                writer: LogThread | None) -> LoopResult:
        """Arm, then run cycles until the duration, `stop`, or a fault."""
        io, ctl, counters = self.io, self.controller, self.counters
        clock = self._clock
        cfg = self.loop_config
        read_map_pose = getattr(io, "read_map_pose", None)
        sched = CycleScheduler(clock, self._sleep, cfg.rate_hz, cfg.spin_s, cfg.align_margin_s)
        intake = SensorIntake(io, self.safety, counters)
        rules = SafetyRules(counters)
        stats = RunStatistics(counters)
        fanout = LogFanOut(writer, io) if writer is not None else None
        fault: str | None = None
        reason: StopReason = "stopped"
        next_fault_check = -math.inf

        if not stop.is_set():
            io.set_watchdog(self.safety.watchdog_s)  # before enabling: see the module docstring
            io.enable()
            self.armed = True
            if self._on_armed is not None:
                self._on_armed()
        # The first deadline follows the newest frame's arrival phase (CycleScheduler).
        t0 = sched.first_deadline([w.stamp_s for w in io.read_wrenches() if w is not None]
                                  if cfg.align_margin_s is not None else [])
        while self.armed and not stop.is_set():
            start, deadline, dt = sched.wait()
            if duration_s is not None and start - t0 >= duration_s:
                reason = "duration"
                break
            stats.cycle_started(start, deadline)
            try:
                if start >= next_fault_check:
                    next_fault_check = start + self.safety.fault_check_s
                    problem = io.fault()
                    if problem is not None:
                        raise _Fault(problem)
                out = control_cycle(ctl, intake, rules, counters, io.send_command, start, dt,
                                    read_map_pose)
                sent = clock()
                inputs, rec, raw, cmd, gate = (out.inputs, out.record, out.controller_command,
                                               out.command, out.gate)
                # Latency and phase from the newest frame, in cycles that brought one.
                newest = inputs.newest_ft_stamp
                paired = inputs.fresh and inputs.left is not None and inputs.right is not None
                if paired:
                    sched.frame_seen(start, newest)
                stats.command_sent(cmd, sent - newest if paired else None)
                if fanout is not None:
                    fanout.cycle(sched.k, start, dt, out)
                if rec is not None:
                    stats.controller_stepped(rec, dt)
                status = CycleStatus.of(sched.k, start - t0, rec, raw, cmd, gate, inputs)
                self.status = status
                if self._on_cycle is not None:
                    self._on_cycle(status)
            except (_Fault, HardwareError) as exc:
                fault = str(exc)
                reason = "fault"
                counters.safety_stops += 1
                break
            end = clock()
            stats.cycle_ended(end - start)
            sched.cycle_ended(end)
        if fault is None and stop.is_set():
            reason = "stopped"
        return stats.result(reason, fault, t0, cfg.rate_hz, sched.overruns,
                            ctl.shield.reach_m)
