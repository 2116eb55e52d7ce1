"""What a run of the control loop did: timing, safety counters, states (`LoopResult`).

`RunStatistics` collects them cycle by cycle on the loop's thread (appends and a few
comparisons, no allocation beyond the timing lists) and builds the `LoopResult` at the end.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np

from walker.core.messages import Command
from walker.core.record import ControllerRecord
from walker.hardware.interfaces import SensorCounters

StopReason = Literal["duration", "stopped", "fault"]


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


class RunStatistics:
    """Timing, states and command extremes of one run, fed by the loop each cycle."""

    def __init__(self, counters: SafetyCounters) -> None:
        self.counters = counters
        self.starts: list[float] = []
        self._jitters: list[float] = []
        self._works: list[float] = []
        self._latencies: list[float] = []
        self._states: list[str] = []
        self._time_in_state: dict[str, float] = {}
        self._last_state: str | None = None
        self._shielding = False
        self._min_clear = math.inf
        self._max_u = self._min_u = self._max_w = 0.0

    def cycle_started(self, start: float, deadline: float) -> None:
        self.starts.append(start)
        self._jitters.append(start - deadline)

    def command_sent(self, cmd: Command, latency_s: float | None) -> None:
        """The command sent; `latency_s` from the newest F/T frame when it was new."""
        if latency_s is not None:
            self._latencies.append(latency_s)
        self._max_u = max(self._max_u, cmd.u_mps)
        self._min_u = min(self._min_u, cmd.u_mps)
        self._max_w = max(self._max_w, abs(cmd.omega_radps))

    def controller_stepped(self, rec: ControllerRecord, dt: float) -> None:
        """State time and switches, shield interventions, clearance, blind cycles."""
        counters = self.counters
        if not self._states or self._states[-1] != rec.state:
            self._states.append(rec.state)
        self._time_in_state[rec.state] = self._time_in_state.get(rec.state, 0.0) + dt
        if self._last_state is not None and rec.state != self._last_state:
            counters.state_switches += 1
        self._last_state = rec.state
        sh = rec.shield
        if sh is not None:
            if sh.intervened:
                counters.shield_cycles += 1
                counters.shield_interventions += not self._shielding
            self._shielding = sh.intervened
            self._min_clear = min(self._min_clear, sh.clearance_m)
        counters.blind_cycles += rec.blind

    def cycle_ended(self, work_s: float) -> None:
        self._works.append(work_s)

    def result(self, reason: StopReason, fault: str | None, armed_at: float, rate_hz: float,
               overruns: int, clearance_reach_m: float) -> LoopResult:
        starts = self.starts
        period_samples = np.diff(np.asarray(starts, dtype=np.float64))
        return LoopResult(
            stop_reason=reason, fault=fault,
            duration_s=(starts[-1] - armed_at) if starts else 0.0,
            cycles=len(starts), rate_hz=rate_hz,
            period=TimingStats.of(period_samples), jitter=TimingStats.of(self._jitters),
            work=TimingStats.of(self._works), latency=TimingStats.of(self._latencies),
            overruns=overruns, safety=self.counters, states_visited=tuple(self._states),
            time_in_state_s=self._time_in_state, max_u_cmd_mps=self._max_u,
            min_u_cmd_mps=self._min_u, max_abs_omega_cmd_radps=self._max_w, shutdown=(),
            min_lidar_clearance_m=self._min_clear, clearance_reach_m=clearance_reach_m)
