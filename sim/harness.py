"""The physics-in-the-loop harness: a scenario through the robot's own control loop (SPEC 10-11).

`walker sim` runs the loop `walker run` runs on the robot (`walker.runtime.loop.ControlLoop`:
start-up, tare, gates, the controller with its one limiter, the run log), over the scenario's
simulated robot (`walker.sim.env.SimEnv`) on the simulated clock (`walker.sim.clock_io`). The
controller is the core's, unchanged, and sees only simulated sensor readings (handle F/T,
encoder odometry, lidar), never ground truth; the user reads the true state (a person sees the
world) and pushes the handles, so the push passes through the F/T sensors into the body.
Randomness comes from one seed: same seed, same run, bit for bit.

The run starts with the loop's hands-off tare, which ends before the user may take hold
(`TARE_S`). Each control cycle appends to the trace (`TRACE_FIELDS`, the command as sent after
the gates); the ground-truth clearance is sampled at `CLEARANCE_HZ` into its own series, and
the safety metrics (`walker.sim.metrics`) are computed from both.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, get_args

import numpy as np
from numpy.typing import NDArray

from walker.control.loading import DEFAULT as DEFAULT_CONTROLLER
from walker.control.loading import make_controller
from walker.control.protocol import LoopController
from walker.core.config import WalkerConfig
from walker.core.messages import Command, LaserScan, Odometry, Wrench
from walker.core.record import STATES, ControllerRecord
from walker.core.selection import branch_of
from walker.core.shield import ShieldReason
from walker.errors import WalkerError
from walker.runtime.loop import ControlLoop, CycleStatus, LoopResult, SafetyCounters
from walker.runtime.loop_config import LoopConfig, SafetyConfig
from walker.sim.clock_io import SimClockIO
from walker.sim.engine import EngineConfig
from walker.sim.env import (
    CLEARANCE_HZ,
    TARE_S,
    SimEnv,
    occupied_points,
)
from walker.sim.metrics import (
    PeopleMetrics,
    SafetyMetrics,
    people_metrics,
    safety_metrics,
    sample_periods,
)
from walker.sim.rollator import GroundTruth
from walker.sim.rollator_params import RollatorParams, controller_config
from walker.sim.scenario import Scenario
from walker.sim.user import HandForces
from walker.world.maps import OccupancyMap
from walker.world.plan_cycle import resolve_map

CONTROL_HZ = 100.0
SNAPSHOT_S = 1.0
IDLE_SETTLE_S = 0.5
"""Braking time granted on entering idle, on top of the damping ramp (SPEC 13)."""
DECISION_STRAIGHT_BAND_RAD = 0.3
"""|phi| of the decided cluster below which the decision is called `straight`."""

TRACE_FIELDS = (
    "t", "x", "y", "yaw", "v_true", "omega_true", "v_odom", "omega_odom", "push_left",
    "push_right", "force", "torque", "user_force", "user_torque", "u_d", "omega_d", "u_cmd",
    "omega_cmd", "state", "damping", "n_near", "n_far", "hands_on", "decided",
    "raw_left_fz", "raw_right_fz", "planned", "blind", "shield", "shield_reason",
)
"""`planned`, `blind` and `shield` are 0/1 (a scan was processed; the lidar counted as blind;
the shield intervened), `shield_reason` an index in SHIELD_REASONS (-1 when a record carries
no shield result)."""
SHIELD_REASONS: tuple[str, ...] = get_args(ShieldReason)
_REASON_INDEX = {name: i for i, name in enumerate(SHIELD_REASONS)}


@dataclass(frozen=True)
class Outcome:
    """What a run achieved, with the CONTRACTS.md `walker sim --json` keys."""

    success: bool
    failures: tuple[str, ...]
    safety: SafetyMetrics
    states_visited: tuple[str, ...]
    time_in_state_s: dict[str, float]
    decision: dict[str, Any] | None
    exit: str | None
    distance_m: float
    net_yaw_rad: float
    fault: str | None
    people: PeopleMetrics = field(default_factory=PeopleMetrics)
    user_effort_ns: float = 0.0
    """The user's effort: the integral of |F| (their push on the handles) over the run, N·s."""
    task_success: bool = True
    """The criteria on the outcome held, those on the i-Walk states left out (`evaluate`)."""

    @property
    def collisions(self) -> int:
        return self.safety.collisions

    @property
    def min_clearance_m(self) -> float:
        """Ground-truth minimum clearance; inf when no wall came within the search radius."""
        return self.safety.min_clearance_m


@dataclass(frozen=True)
class RunResult:
    """A finished run: the scenario, the trace, snapshots of the controller and the outcome.

    Attributes:
        trace: per control tick, arrays named by `TRACE_FIELDS` (state as an index in STATES).
        snapshots: controller records kept every SNAPSHOT_S and at state changes, with the
            true pose at that moment, for plots.
        clearance: the ground-truth clearance series, arrays named by `CLEARANCE_FIELDS`.
        people: with people in the scene (SPEC 15), their track (`t`, `xy` (m, n, 2),
            `walking` (m, n), at `walker.sim.people.TRACK_HZ`) and the person clearance
            series (`clearance_t`, `clearance_m`); empty without.
    """

    scenario: Scenario
    seed: int
    sim_time_s: float
    wall_time_s: float
    trace: dict[str, NDArray[np.float64]] = field(repr=False)
    snapshots: tuple[tuple[tuple[float, float, float], ControllerRecord], ...] = field(repr=False)
    outcome: Outcome
    occ_map: OccupancyMap = field(repr=False)
    clearance: dict[str, NDArray[np.float64]] = field(default_factory=dict, repr=False)
    gates: dict[str, int] = field(default_factory=dict)
    people: dict[str, NDArray[np.float64]] = field(default_factory=dict, repr=False)
    controller: str = DEFAULT_CONTROLLER
    cycle_s: NDArray[np.float64] = field(default_factory=lambda: np.empty(0), repr=False)
    """Wall time of each controller step, s (the simulated clock does not show it)."""
    collision_starts: tuple[tuple[float, float, float], ...] = field(default=(), repr=False)
    """(t, x, y) where each counted wall collision began: simulated time, s, and the robot's
    true map-frame pose, m (for plots; `outcome.collisions` counts them)."""

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def to_json(self) -> dict[str, Any]:
        """The CONTRACTS.md keys; strict JSON (no NaN, no infinity)."""
        o = self.outcome
        rtf = self.real_time_factor
        return {
            "scenario": self.scenario.name,
            "seed": self.seed,
            "success": o.success,
            "task_success": o.task_success,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            # A run too short for the clock to tick has no measurable rate.
            "real_time_factor": rtf if math.isfinite(rtf) else None,
            **o.safety.to_json(),
            **o.people.to_json(),
            "states_visited": list(o.states_visited),
            "time_in_state_s": o.time_in_state_s,
            "decision": o.decision,
            "exit": o.exit,
            "failures": list(o.failures),
            "distance_m": o.distance_m,
            "net_yaw_rad": o.net_yaw_rad,
            "fault": o.fault,
            "gates": dict(self.gates),
            "controller": self.controller,
            "user_effort_ns": o.user_effort_ns,
            "controller_cycle_ms": cycle_ms(self.cycle_s),
        }


def cycle_ms(cycle_s: NDArray[np.float64]) -> dict[str, float | None]:
    """Median and 99th percentile of the controller's step times, ms (None: no step)."""
    if cycle_s.size == 0:
        return {"median": None, "p99": None}
    return {"median": float(np.median(cycle_s) * 1e3),
            "p99": float(np.percentile(cycle_s, 99) * 1e3)}


@dataclass
class Tick:
    """What the live display and the logger get at every control tick."""

    t_s: float
    truth: GroundTruth
    record: ControllerRecord
    hands: HandForces
    left: Wrench
    right: Wrench
    odometry: Odometry
    scan: LaserScan | None
    new_scan: bool
    clearance_m: float = math.inf
    """The latest ground-truth clearance sample (inf: no wall within the search radius)."""
    command: Command | None = None
    """The command sent to the drives (after the loop's gates); None: the record's."""


class SimRun:
    """One scenario run: the control loop of `walker run` on the simulated clock.

    Args:
        scenario: what to run.
        config: controller configuration (SPEC defaults if None).
        seed: seeds the sensors' noise, the user's disturbances and grip offsets.
        gui: open the PyBullet window and draw paths and clusters in it.
        engine: physics settings (240 Hz by default).
        rollator: the robot's physical parameters (the i-Walk-like defaults if None).
        controller: `--controller`: a built-in name or `package.module:Class` (SPEC 16).
    """

    def __init__(
        self,
        scenario: Scenario,
        config: WalkerConfig | None = None,
        seed: int = 0,
        gui: bool = False,
        engine: EngineConfig | None = None,
        rollator: RollatorParams | None = None,
        controller: str = DEFAULT_CONTROLLER,
    ) -> None:
        self.scenario = scenario
        self.controller = controller
        self.rollator = rollator
        self.config = config or WalkerConfig()
        self.seed = seed
        self.gui = gui
        self.engine_config = dataclasses.replace(engine or EngineConfig(), gui=gui)
        self.env = SimEnv(scenario, rollator=rollator, engine=self.engine_config)
        self.occ_map = self.env.occ_map

    def run(self, on_tick: Callable[[Tick], None] | None = None, *,
            log: Any | None = None, stop: threading.Event | None = None) -> RunResult:
        """Run to the scenario's duration; `on_tick` is called at every control cycle.

        `log`: a `walker.io.runlog.RunLog` the loop writes, as `walker run --log` does.
        `stop`: set it (Ctrl-C) to end the run early; the result covers the time run.
        """
        sc = self.scenario
        wall_start = time.perf_counter()
        io, controller, loop, book = build_sim_loop(self.env, self.config, self.seed, log=log,
                                                    controller=self.controller)
        if stop is not None:
            book.stop = stop  # the scenario's end sets it too
        book.on_tick = on_tick
        book.gui = self.gui
        fault: str | None = None
        result: LoopResult | None = None
        try:
            result = loop.run(stop=book.stop)
            if result.stop_reason == "fault":
                fault = result.fault
        except WalkerError as exc:
            fault = f"{type(exc).__name__}: {exc}"
        finally:
            book.t_end = self.env.time_s if self.env.engine is not None else book.t_end
            self.env.close()
        wall = time.perf_counter() - wall_start
        trace = {k: np.asarray(v, dtype=np.float64) for k, v in book.trace.items()}
        book.gates = _gates(result.safety) if result is not None else {}
        outcome = evaluate(sc, trace, book, fault,
                           judge_states=self.controller == DEFAULT_CONTROLLER)
        return RunResult(sc, self.seed, float(book.t_end), wall, trace, tuple(book.snapshots),
                         outcome, self.occ_map, book.clearance_arrays(), gates=book.gates,
                         people=book.people_arrays(), controller=self.controller,
                         cycle_s=np.asarray(controller.cycle_s, dtype=np.float64),
                         collision_starts=tuple(self.env.collision_starts))


SIM_SAFETY = SafetyConfig(tare_s=TARE_S - 0.05)
"""The loop's safety rules on the simulator: the defaults, with a tare that ends before the
scenario's user may take hold (`TARE_S`)."""
SIM_LOOP = LoopConfig(rate_hz=CONTROL_HZ, spin_s=0.0, switch_interval_s=None,
                      align_margin_s=None)
"""On the simulated clock there is nothing to spin for or align to: a cycle runs at the first
physics step at or after its deadline."""


def build_sim_loop(env: SimEnv, config: WalkerConfig, seed: int, *, log: Any | None = None,
                   on_cycle: Callable[[CycleStatus], None] | None = None,
                   on_armed: Callable[[], None] | None = None,
                   controller: str = DEFAULT_CONTROLLER,
                   ) -> tuple[SimClockIO, TimedController, ControlLoop, _Book]:
    """The control loop over a scenario's environment on the simulated clock.

    `walker sim` and `walker run --clock sim` both run what this returns, so the same scenario,
    configuration, controller and seed send the same commands, bit for bit.
    """
    sc = env.scenario
    config = controller_config(env.rollator_params or RollatorParams(), config)
    io = SimClockIO(env, seed, fuse_map=sc.fuse_map)
    static = occupied_points(env.occ_map) if sc.fuse_map else None
    spec = controller
    controller = TimedController(make_controller(spec, config, static))
    book = _Book(sc, env, io, controller, on_cycle)
    book.log = log
    describe = {"controller": spec, "clock": "sim", "scenario": sc.name, "seed": seed,
                "map": str(resolve_map(sc.map).resolve()), "fuse_map": sc.fuse_map}
    loop = ControlLoop(io, controller, safety=SIM_SAFETY, loop=SIM_LOOP, log=log,
                       on_armed=on_armed, on_cycle=book.cycle, clock=io.clock, sleep=io.sleep,
                       describe=describe)
    return io, controller, loop, book


class TimedController:
    """The loop's controller, with the wall time of each step kept (`cycle_s`): the
    simulated clock says nothing of how long the controller itself takes."""

    def __init__(self, inner: LoopController) -> None:
        self.inner = inner
        self.cycle_s: list[float] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def step(self, *args: Any, **kwargs: Any) -> ControllerRecord:
        start = time.perf_counter()
        try:
            return self.inner.step(*args, **kwargs)
        finally:
            self.cycle_s.append(time.perf_counter() - start)


def _gates(counters: SafetyCounters) -> dict[str, int]:
    """The loop's gate counters, for the run's JSON (`gates`)."""
    return {"ft_stale": counters.ft_stale_events,
            "lidar_stale": counters.lidar_stale_events,
            "lidar_stale_cycles": counters.lidar_stale_cycles,
            "hands_off": counters.hands_off_stops,
            "safety_stops": counters.safety_stops}


class _Book:
    """Per-cycle bookkeeping of a run: the trace, snapshots, decision and exit (on_cycle)."""

    def __init__(self, scenario: Scenario, env: SimEnv, io: SimClockIO,
                 controller: LoopController,
                 on_cycle: Callable[[CycleStatus], None] | None) -> None:
        self.scenario = scenario
        self.env = env
        self.io = io
        self.controller = controller
        self.on_cycle = on_cycle
        self.on_tick: Callable[[Tick], None] | None = None
        self.gui = False
        self.stop = threading.Event()
        self.trace: dict[str, list[float]] = {k: [] for k in TRACE_FIELDS}
        self.snapshots: list[tuple[tuple[float, float, float], ControllerRecord]] = []
        self.decision: dict[str, Any] | None = None
        self.exit: str | None = None
        self.t_end = 0.0
        self.gates: dict[str, int] = {}
        self.clearance_search_m = env.clearance_search_m
        self._last_snapshot = -math.inf
        self._last_state: str | None = None
        self._last_scan_stamp = math.nan
        self._draw: _GuiDrawer | None = None
        self.log: Any | None = None
        self._people_logged = 0  # track samples of the people already in the log
        self.goal_reached_s: dict[str, float] = {}  # when each goal region was first entered

    @property
    def collisions(self) -> int:
        return self.env.collisions

    def clearance_arrays(self) -> dict[str, NDArray[np.float64]]:
        return self.env.clearance_arrays()

    def people_arrays(self) -> dict[str, NDArray[np.float64]]:
        """The people's track and clearance series (`RunResult.people`), empty without."""
        people = self.env.people
        if people is None:
            return {}
        c = people.clearance_arrays()
        return {**people.track.arrays(), "clearance_t": c["t"], "clearance_m": c["clearance_m"]}

    def _log_people(self) -> None:
        """New samples of the people's track to the run log, as markers (SPEC 15)."""
        people, log = self.env.people, self.log
        if people is None or log is None or not hasattr(log, "people"):
            return
        track = people.track
        for i in range(self._people_logged, len(track.t)):
            log.people(track.t[i], track.xy[i], people.radius_m, people.height_m)
        self._people_logged = len(track.t)

    def cycle(self, status: CycleStatus) -> None:
        env = self.env
        t = env.time_s
        if t >= self.scenario.duration_s - 0.5 / CONTROL_HZ:
            self.stop.set()  # the next deadline is past the scenario's end
        if self.on_cycle is not None:
            self.on_cycle(status)
        self._log_people()
        record = status.record
        if record is None:
            return
        truth = env.truth
        pose = (truth.pose.x_m, truth.pose.y_m, truth.pose.yaw_rad)
        left, right = env.wrenches or (Wrench(0.0), Wrench(0.0))
        odom = env.odometry or Odometry(0.0)
        scan = env.scan
        new_scan = scan is not None and scan.stamp_s != self._last_scan_stamp
        if scan is not None:
            self._last_scan_stamp = scan.stamp_s
        self._bookkeep(t, truth, env.hands, record, status.command, odom, left, right)
        if record.state != self._last_state or t - self._last_snapshot >= SNAPSHOT_S:
            self.snapshots.append((pose, record))
            self._last_snapshot, self._last_state = t, record.state
        if self.gui and record.planned and env.engine is not None:
            if self._draw is None:
                self._draw = _GuiDrawer(env.engine.client_id)
            self._draw.draw(record, truth)
        if self.on_tick is not None:
            self.on_tick(Tick(t, truth, record, env.hands, left, right, odom, scan, new_scan,
                              env.last_clearance, status.command))

    def _bookkeep(self, t: float, truth: GroundTruth, hands: HandForces,
                  record: ControllerRecord, command: Command, odom: Odometry, left: Wrench,
                  right: Wrench) -> None:
        levels = record.levels
        shield = record.shield
        row = (
            t, truth.pose.x_m, truth.pose.y_m, truth.pose.yaw_rad, truth.v_mps,
            truth.omega_radps, odom.v_mps, odom.omega_radps, record.inputs.push_left_n,
            record.inputs.push_right_n, record.inputs.force_n, record.inputs.torque_nm,
            hands.force_n, hands.torque_nm, record.u_d, record.omega_d, command.u_mps,
            command.omega_radps, STATES.index(record.state), record.damping_ns_per_m,
            len(levels[0].clusters) if levels else 0,
            len(levels[-1].clusters) if len(levels) > 1 else 0,
            float(record.inputs.hands_on), float(record.decided),
            left.force_n[2], right.force_n[2], float(record.planned), float(record.blind),
            float(shield is not None and shield.intervened),
            _REASON_INDEX.get(shield.reason, -1) if shield is not None else -1,
        )
        for k, v in zip(TRACE_FIELDS, row, strict=True):
            self.trace[k].append(v)
        if self.decision is None and record.decided and record.selected is not None:
            self.decision = {
                "branch": branch_of(record.selected.phi_rad, DECISION_STRAIGHT_BAND_RAD),
                "time_s": record.decision_time_s,
                "at_s": t,
                "phi_rad": record.selected.phi_rad,
            }
        if self.exit is None:
            for name, region in self.scenario.goals.items():
                if region.contains(truth.pose.x_m, truth.pose.y_m):
                    self.exit = name
                    break
        if self.exit is not None and self.exit not in self.goal_reached_s:
            self.goal_reached_s[self.exit] = t


def _safety(sc: Scenario, trace: dict[str, NDArray[np.float64]], loop: _Book) -> SafetyMetrics:
    return safety_metrics(
        trace, loop.clearance_arrays(), collisions=loop.collisions,
        max_torque_nm=sc.user.max_torque_nm, shield_reasons=SHIELD_REASONS,
        control_period_s=1.0 / CONTROL_HZ, clearance_period_s=1.0 / CLEARANCE_HZ,
        clearance_search_m=loop.clearance_search_m,
    )


def _people(trace: dict[str, NDArray[np.float64]], loop: _Book) -> PeopleMetrics:
    people = loop.env.people
    return people_metrics(
        trace, None if people is None else people.clearance_arrays(),
        people=0 if people is None else len(people.walkers),
        person_collisions=0 if people is None else people.collisions,
        control_period_s=1.0 / CONTROL_HZ, clearance_search_m=loop.clearance_search_m,
        until_s=loop.goal_reached_s.get(loop.scenario.success.exit or ""),
    )


def evaluate(sc: Scenario, trace: dict[str, NDArray[np.float64]], loop: _Book,
             fault: str | None, judge_states: bool = True) -> Outcome:
    """Compute the safety metrics and check the scenario's success criteria against the trace.

    The criteria on the i-Walk controller's own workings (states entered or not, the voted
    decision, the speed and turning in Idle) count only with `judge_states`; a plugged
    controller (SPEC 16) has no such states and is judged on the rest, which judge the outcome
    (collisions, clearance, exit, distance, heading, people, faults): `task_success`.
    """
    safety = _safety(sc, trace, loop)
    crowd = _people(trace, loop)
    t = trace["t"]
    states = trace["state"].astype(int)
    visited: list[str] = []
    for s in states:
        name = STATES[s]
        if not visited or visited[-1] != name:
            visited.append(name)
    dt = sample_periods(t, 1.0 / CONTROL_HZ)
    time_in = {name: float(dt[states == i].sum()) for i, name in enumerate(STATES)}
    time_in = {k: v for k, v in time_in.items() if v > 0}
    xy = np.stack([trace["x"], trace["y"]], axis=1)
    distance = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if t.size > 1 else 0.0
    yaw = np.unwrap(trace["yaw"])
    net_yaw = float(yaw[-1] - yaw[0]) if yaw.size else 0.0
    s = sc.success
    fails: list[str] = []
    if fault is not None and s.no_fault:
        fails.append(f"fault: {fault}")
    if s.no_collision and loop.collisions:
        fails.append(f"{loop.collisions} collision(s)")
    if s.min_clearance_m is not None and safety.min_clearance_m < s.min_clearance_m:
        fails.append(f"min clearance {safety.min_clearance_m:.3f} m < {s.min_clearance_m} m")
    if s.no_person_collision and crowd.person_collisions:
        fails.append(f"{crowd.person_collisions} person collision(s)")
    if (s.min_person_clearance_m is not None
            and crowd.min_person_clearance_m < s.min_person_clearance_m):
        fails.append(f"min person clearance {crowd.min_person_clearance_m:.3f} m < "
                     f"{s.min_person_clearance_m} m")
    if s.max_stuck_s is not None and crowd.max_stuck_s > s.max_stuck_s:
        fails.append(f"stuck for {crowd.max_stuck_s:.1f} s while pushing > {s.max_stuck_s} s")
    internal: list[str] = []  # criteria on the i-Walk controller's states (docstring)
    for name in s.states_include:
        if name not in visited:
            internal.append(f"never entered {name}")
    for name in s.states_exclude:
        if name in visited:
            internal.append(f"entered {name}")
    if s.decision is not None:
        got = loop.decision["branch"] if loop.decision else None
        if got != s.decision:
            internal.append(f"decided {got or 'nothing'}, expected {s.decision}")
    if s.exit is not None and loop.exit != s.exit:
        fails.append(f"left by {loop.exit or 'no exit'}, expected {s.exit}")
    if s.min_distance_m is not None and distance < s.min_distance_m:
        fails.append(f"travelled {distance:.2f} m < {s.min_distance_m} m")
    if s.min_yaw_change_rad is not None:
        need = s.min_yaw_change_rad
        if (need >= 0 and net_yaw < need) or (need < 0 and net_yaw > need):
            fails.append(f"turned {net_yaw:+.2f} rad, needed {need:+.2f} rad")
    if s.max_abs_net_yaw_rad is not None and abs(net_yaw) > s.max_abs_net_yaw_rad:
        fails.append(f"heading changed {net_yaw:+.2f} rad > {s.max_abs_net_yaw_rad} rad")
    if s.min_yaw_span_rad is not None:
        span = float(yaw.max() - yaw.min()) if yaw.size else 0.0
        if span < s.min_yaw_span_rad:
            fails.append(f"heading spanned {span:.2f} rad < {s.min_yaw_span_rad} rad")
    idle = states == STATES.index("idle")
    if s.max_speed_in_idle_mps is not None and idle.any():
        # Skip the start of idle: the damping ramps up (SPEC 13), then from walking speed the
        # base needs IDLE_SETTLE_S to brake within its deceleration and velocity-loop lag.
        n = int(round((IDLE_SETTLE_S + loop.controller.config.states.damping_ramp_s) * CONTROL_HZ))
        settled = idle & (np.convolve(idle, np.ones(n), "full")[: idle.size] >= n)
        vmax = float(np.abs(trace["v_true"][settled]).max()) if settled.any() else 0.0
        if vmax > s.max_speed_in_idle_mps:
            internal.append(f"moved at {vmax:.3f} m/s in idle > {s.max_speed_in_idle_mps}")
    if s.max_distance_during_faults_m is not None:
        moved = max(fault_window_distances(t, xy, sc.lidar_faults), default=0.0)
        if moved > s.max_distance_during_faults_m:
            fails.append(f"moved {moved:.3f} m during a lidar fault > "
                         f"{s.max_distance_during_faults_m} m")
    for gate in s.gates_fired:
        if not loop.gates.get(gate):
            fails.append(f"the {gate} gate never fired")
    if s.min_turn_in_idle_rad is not None:
        turned = float(np.abs(np.diff(yaw)[idle[1:]]).sum()) if idle.any() else 0.0
        if turned < s.min_turn_in_idle_rad:
            internal.append(f"turned {turned:.2f} rad in idle < {s.min_turn_in_idle_rad} rad")
    task_success = not fails
    if judge_states:
        fails += internal
    return Outcome(
        success=not fails,
        failures=tuple(fails),
        safety=safety,
        states_visited=tuple(visited),
        time_in_state_s=time_in,
        decision=loop.decision,
        exit=loop.exit,
        distance_m=distance,
        net_yaw_rad=net_yaw,
        fault=fault,
        people=crowd,
        user_effort_ns=float(np.sum(np.abs(trace["user_force"]) * dt)) if t.size else 0.0,
        task_success=task_success,
    )


def fault_window_distances(t: NDArray[np.float64], xy: NDArray[np.float64],
                           faults: tuple[Any, ...]) -> list[float]:
    """Ground-truth path length inside each lidar fault window [start_s, end_s)."""
    if t.size < 2:
        return [0.0 for _ in faults]
    step = np.hypot(*np.diff(xy, axis=0).T)
    out = []
    for f in faults:
        inside = (t >= f.start_s) & (t < f.end_s)
        out.append(float(step[inside[:-1] & inside[1:]].sum()))
    return out


class _GuiDrawer:
    """Draws the cluster paths of the latest plan in the PyBullet window (--gui)."""

    COLOURS = ((1.0, 0.5, 0.0), (0.1, 0.4, 1.0))

    def __init__(self, client_id: int) -> None:
        self._cid = client_id
        self._items: list[int] = []
        self._last = -math.inf

    def draw(self, record: ControllerRecord, truth: GroundTruth) -> None:
        import pybullet as p

        from walker.core.bundle import path_length, path_points

        if record.stamp_s - self._last < 0.25:
            return
        self._last = record.stamp_s
        for item in self._items:
            p.removeUserDebugItem(item, physicsClientId=self._cid)
        self._items = []
        pose = truth.pose
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        for li, level in enumerate(record.levels):
            for cl in level.clusters:
                pts = path_points(cl.phi_rad, cl.level_radius_m,
                                  np.linspace(0, path_length(cl.phi_rad, cl.level_radius_m), 12))
                world = [(pose.x_m + c * x - s * y, pose.y_m + s * x + c * y, 0.05)
                         for x, y in pts]
                width = 5 if record.selected is not None and cl.phi_rad == record.selected.phi_rad \
                    and cl.level_radius_m == record.selected.level_radius_m else 2
                for a, b in zip(world, world[1:], strict=False):
                    self._items.append(p.addUserDebugLine(
                        a, b, self.COLOURS[li % 2], lineWidth=width, physicsClientId=self._cid))
