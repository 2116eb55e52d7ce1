"""Replaying a recorded run through the controller (SPEC 17.1, `walker replay`).

The recorded sensor streams go through the same pieces as on the robot, in recorded order:
the tare (from the tare's own frames in a walker log), then per cycle the loop's intake, gates
and safety rules around the controller behind its safety layer (`walker.runtime.cycle`), and
the result is compared with what the log says was decided.

Cycles. In a walker log every stepped cycle has a record carrying its time, its `dt` and the
exact stamps of the messages it was stepped on (`in`); the replay steps at those, so a log
replayed with its own configuration sends its commands again bit for bit. A cycle in which the
controller was not stepped (stale F/T frames, refused inputs) has no record: the replay runs
it at its command's time on the latest messages stamped by then. A foreign bag has no records:
the replay runs 100 Hz cycles from the first time every stream has spoken plus the tare, which
takes the first `tare_s` of frames, and compares with its `/cmd_vel` if it has one.

Replaying with another configuration is open loop: the recorded sensors do not respond to the
new commands, so the comparison says what the controller would have decided on the same data,
not where the robot would have gone.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from walker.control.loading import DEFAULT, make_controller
from walker.core.config import WalkerConfig, build_dataclass, config_from_dict
from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.core.record import STATES, ControllerRecord
from walker.core.selection import branch_of
from walker.errors import InputError
from walker.io.log_reader import RecordedRun, wrench_from_row
from walker.runtime.cycle import control_cycle
from walker.runtime.intake import SensorIntake
from walker.runtime.loop_config import SafetyConfig
from walker.runtime.run_stats import SafetyCounters
from walker.runtime.safety_rules import SafetyRules
from walker.world.maps import OccupancyMap, load_map

RATE_HZ = 100.0
STRAIGHT_BAND_RAD = 0.3
"""|phi| of a decided cluster below which the decision is `straight` (as `walker sim`'s
`DECISION_STRAIGHT_BAND_RAD`)."""

M = TypeVar("M", Wrench, LaserScan, Odometry)


class ReplayIO:
    """The recorded streams as a robot: each cycle reads what the replay set for it."""

    def __init__(self) -> None:
        self.left: Wrench | None = None
        self.right: Wrench | None = None
        self.scan: LaserScan | None = None
        self.odom: Odometry | None = None

    def read_wrenches(self) -> tuple[Wrench | None, Wrench | None]:
        return self.left, self.right

    def read_scan(self) -> LaserScan | None:
        return self.scan

    def read_odometry(self) -> Odometry | None:
        return self.odom


class _Stream:
    """One recorded stream, looked up by time: the latest message stamped by then."""

    def __init__(self, messages: Sequence[M]) -> None:
        self.messages = list(messages)
        self.stamps = [m.stamp_s for m in self.messages]

    def latest(self, t_s: float) -> Any:
        i = bisect.bisect_right(self.stamps, t_s + 1e-9) - 1
        return self.messages[i] if i >= 0 else None


@dataclass(frozen=True)
class Cycle:
    """One replayed cycle beside what the log says."""

    k: int
    t_s: float
    dt_s: float
    logged_command: Command | None
    command: Command
    logged_state: str | None
    record: ControllerRecord | None
    logged_record: dict[str, Any] | None
    gate: str | None


@dataclass(frozen=True)
class Segment:
    """A stretch of cycles whose states differ (logged vs replayed)."""

    start_s: float
    end_s: float
    logged: str
    replayed: str


@dataclass(frozen=True)
class Decision:
    """A junction decision: when, and which way."""

    t_s: float
    branch: str
    phi_rad: float


@dataclass
class ReplayResult:
    """The replay of a run and its comparison with the log (`summary()` for the numbers)."""

    cycles: list[Cycle]
    controller: str
    exact_replay: bool
    """The log had what a bit-exact replay needs (a walker log of this version)."""
    counters: SafetyCounters = field(default_factory=SafetyCounters)

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        """Per cycle: t, logged and replayed u/omega (NaN: not logged), state indices (-1)."""
        def state(name: str | None) -> float:
            return float(STATES.index(name)) if name in STATES else -1.0

        c = self.cycles
        return {
            "t": np.array([x.t_s for x in c]),
            "u_logged": np.array([x.logged_command.u_mps if x.logged_command else math.nan
                                  for x in c]),
            "omega_logged": np.array([x.logged_command.omega_radps if x.logged_command
                                      else math.nan for x in c]),
            "u": np.array([x.command.u_mps for x in c]),
            "omega": np.array([x.command.omega_radps for x in c]),
            "state_logged": np.array([state(x.logged_state) for x in c]),
            "state": np.array([state(x.record.state) if x.record else -1.0 for x in c]),
        }

    def state_segments(self) -> list[Segment]:
        """Where the replayed state differs from the logged one, merged into stretches."""
        out: list[Segment] = []
        for x in self.cycles:
            if x.logged_state is None or x.record is None or x.record.state == x.logged_state:
                continue
            if (out and out[-1].logged == x.logged_state and out[-1].replayed == x.record.state
                    and x.t_s - out[-1].end_s <= 1.5 / RATE_HZ):
                out[-1] = dataclasses.replace(out[-1], end_s=x.t_s)
            else:
                out.append(Segment(x.t_s, x.t_s, x.logged_state, x.record.state))
        return out

    def decisions(self) -> tuple[list[Decision], list[Decision]]:
        """(logged, replayed) junction decisions: the first decided cycle of each episode."""
        def events(pairs: list[tuple[float, bool, float | None]]) -> list[Decision]:
            found, before = [], False
            for t, decided, phi in pairs:
                if decided and not before and phi is not None:
                    found.append(Decision(t, branch_of(phi, STRAIGHT_BAND_RAD), phi))
                before = decided
            return found

        logged = [(x.t_s, bool(x.logged_record.get("decided")),
                   (x.logged_record.get("selected") or {}).get("phi_rad"))
                  for x in self.cycles if x.logged_record is not None]
        replayed = [(x.t_s, x.record.decided,
                     x.record.selected.phi_rad if x.record.selected else None)
                    for x in self.cycles if x.record is not None]
        return events(logged), events(replayed)

    def summary(self) -> dict[str, Any]:
        """The comparison's numbers (CONTRACTS.md `walker replay --json`)."""
        a = self.arrays()
        have = ~np.isnan(a["u_logged"])
        du = np.abs(a["u"][have] - a["u_logged"][have])
        dw = np.abs(a["omega"][have] - a["omega_logged"][have])
        differ = (du != 0) | (dw != 0)
        states = (a["state_logged"] >= 0) & (a["state"] >= 0)
        logged_d, replayed_d = self.decisions()
        t = a["t"][have]

        def stat(x: NDArray[np.float64]) -> dict[str, float | None]:
            return {"max": float(x.max()) if x.size else None,
                    "rms": float(np.sqrt(np.mean(x * x))) if x.size else None}

        return {
            "controller": self.controller,
            "exact_replay": self.exact_replay,
            "cycles": len(self.cycles),
            "compared_cycles": int(have.sum()),
            "identical": bool(have.any() and not differ.any()
                              and not self.state_segments()
                              and _same_decisions(logged_d, replayed_d)),
            "commands_differ": int(differ.sum()),
            "first_difference_s": float(t[differ][0]) if differ.any() else None,
            "u_diff_mps": stat(du),
            "omega_diff_radps": stat(dw),
            "state_agreement": (float(np.mean(a["state"][states] == a["state_logged"][states]))
                                if states.any() else None),
            "state_differences": [dataclasses.asdict(s) for s in self.state_segments()],
            "decisions_logged": [dataclasses.asdict(d) for d in logged_d],
            "decisions_replayed": [dataclasses.asdict(d) for d in replayed_d],
            "gates": {"ft_stale": self.counters.ft_stale_events,
                      "lidar_stale": self.counters.lidar_stale_events,
                      "hands_off": self.counters.hands_off_stops,
                      "input_errors": self.counters.input_errors},
        }


def _scan_at(run: RecordedRun, stamp_s: float | None) -> LaserScan | None:
    if stamp_s is None:
        return None
    scan = run.scan_at(stamp_s)
    if scan is None:
        raise InputError(f"{run.path}: a record names a scan at {stamp_s!r} s that the log "
                         "does not hold (a log cut short, or edited?)")
    return scan


def _same_decisions(a: list[Decision], b: list[Decision]) -> bool:
    return [(d.t_s, d.branch) for d in a] == [(d.t_s, d.branch) for d in b]


def replay_setup(run: RecordedRun, config: WalkerConfig | None,
                 controller: str | None) -> tuple[WalkerConfig, str, SafetyConfig]:
    """The configuration, controller and safety rules to replay with: the log's own, unless
    given."""
    setup = run.setup or {}
    where = f"{run.path}: /walker/setup"
    if config is None:
        config = (config_from_dict(setup["config"], where=f"{where} config")
                  if "config" in setup else WalkerConfig())
    spec = controller or str(setup.get("controller", DEFAULT))
    safety = (build_dataclass(SafetyConfig, setup["safety"], f"{where} safety")
              if "safety" in setup else SafetyConfig())
    return config, spec, safety


def static_points(run: RecordedRun) -> NDArray[np.float64] | None:
    """The static map's occupied cells when the run fused its map (SPEC 7), else None: from
    the map file the setup names when it is there, else from the log's `/map`."""
    setup = run.setup or {}
    if not setup.get("fuse_map"):
        return None
    path = setup.get("map")
    if path:
        try:
            return load_map(path).occupied_points()
        except Exception:  # noqa: BLE001 - a log moved to another machine: use its /map
            pass
    if run.map is None:
        raise InputError(f"{run.path}: the run fused its map, but the log has no /map and "
                         f"{path or 'no map file'} cannot be read")
    m = run.map
    return OccupancyMap(m.occupied, m.unknown, m.resolution_m, m.origin).occupied_points()


def replay(run: RecordedRun, config: WalkerConfig | None = None, controller: str | None = None,
           on_cycle: Callable[[Cycle, Any], None] | None = None,
           tare_s: float | None = None) -> ReplayResult:
    """Replay `run` (module doc); `config`/`controller` None: the log's own.

    `tare_s`: for a bag without walker's tare, how long its first frames are hands-off (None:
    the safety rules' `tare_s`, 0.5 s).

    `on_cycle(cycle, outcome)` sees each cycle with the `CycleOutcome` (to write a new log).
    """
    config, spec, safety = replay_setup(run, config, controller)
    if tare_s is not None:
        if not (math.isfinite(tare_s) and tare_s > 0):
            raise InputError(f"--tare-s must be > 0 s, got {tare_s}")
        safety = dataclasses.replace(safety, tare_s=tare_s)
    ctl = make_controller(spec, config, static_points(run))
    io = ReplayIO()
    counters = SafetyCounters()
    intake = SensorIntake(io, safety, counters)
    rules = SafetyRules(counters)
    left, right = _Stream(run.left), _Stream(run.right)
    scans, odoms = _Stream(run.scans), _Stream(run.odoms)
    cycles: list[Cycle] = []

    def step(t: float, dt: float, map_pose: Pose2D | None, logged: dict[str, Any] | None,
             cmd_index: int | None) -> None:
        sent: list[Command] = []
        out = control_cycle(ctl, intake, rules, counters, sent.append, t, dt,
                            (lambda: map_pose) if map_pose is not None else None)
        logged_cmd = (run.commands[cmd_index][1]
                      if cmd_index is not None and cmd_index < len(run.commands) else None)
        cycle = Cycle(len(cycles), t, dt, logged_cmd, sent[0],
                      logged.get("state") if logged else None, out.record, logged, out.gate)
        cycles.append(cycle)
        if on_cycle is not None:
            on_cycle(cycle, out)

    def latest_at(t: float) -> None:
        io.left, io.right = left.latest(t), right.latest(t)
        io.scan, io.odom = scans.latest(t), odoms.latest(t)

    exact = run.is_walker_log
    if exact:
        assert run.tare is not None
        ctl.tare(*run.tare)
        previous, previous_t = -1, None
        for rec in run.records:
            seq, t = int(rec["seq"]), float(rec["stamp"])
            # Cycles in between ran without stepping the controller (stale F/T frames, refused
            # inputs): their inputs as of their time.
            for j in range(previous + 1, seq):
                tj = run.commands[j][0] if j < len(run.commands) else t
                latest_at(tj)
                step(tj, tj - previous_t if previous_t is not None else 1.0 / RATE_HZ,
                     None, None, j)
                previous_t = tj
            inn = rec.get("in") or {}
            left_row, right_row = inn.get("left"), inn.get("right")
            io.left = wrench_from_row(left_row) if left_row is not None else None
            io.right = wrench_from_row(right_row) if right_row is not None else None
            io.scan = _scan_at(run, inn.get("scan"))
            odom = inn.get("odom")
            io.odom = Odometry(*odom) if odom else None
            pose = inn.get("map_pose")
            step(t, float(rec["dt"]), Pose2D(*pose) if pose else None, rec, seq)
            previous, previous_t = seq, t
    else:
        _replay_bag(run, safety, ctl, latest_at, step)
    return ReplayResult(cycles, spec, exact, counters)


def _replay_bag(run: RecordedRun, safety: SafetyConfig, ctl: Any,
                latest_at: Callable[[float], None],
                step: Callable[[float, float, Pose2D | None, Any, int | None], None]) -> None:
    """A bag without walker's records: tare on its first frames, then 100 Hz cycles."""
    start = max(run.left[0].stamp_s, run.right[0].stamp_s, run.scans[0].stamp_s,
                run.odoms[0].stamp_s)
    tare_end = start + safety.tare_s
    lefts = [w for w in run.left if start <= w.stamp_s <= tare_end]
    rights = [w for w in run.right if start <= w.stamp_s <= tare_end]
    if len(lefts) < 2 or len(rights) < 2:
        raise InputError(f"{run.path}: the tare needs at least 2 frames per handle in the "
                         f"first {safety.tare_s} s; the bag has {len(lefts)} and {len(rights)}")
    ctl.tare(lefts, rights)
    end = max(run.left[-1].stamp_s, run.right[-1].stamp_s)
    cmd_times = [c[0] for c in run.commands]
    n = int(math.floor((end - tare_end) * RATE_HZ))
    period = 1.0 / RATE_HZ
    for i in range(n):
        t = tare_end + (i + 1) * period
        latest_at(t)
        j = bisect.bisect_right(cmd_times, t + 1e-9) - 1 if cmd_times else -1
        step(t, period, None, None, j if j >= 0 else None)
