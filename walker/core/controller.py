"""The controller facade: one pure object from handle wrenches and a scan to a command (SPEC 1).

One `step` runs the SPEC 1 data flow: wrench processing (SPEC 2) -> admittance with the damping
the last state set (SPEC 3, T-37) -> intention (SPEC 7) -> on a new scan, local grid, path
bundles and clusters per level (SPEC 5-6) -> state and cluster selection, voting in Observing
(SPEC 8) -> shared controller (SPEC 9) -> limits. The same object runs in the simulator, on the
robot and in offline replay; it keeps no clock of its own (time comes from the odometry stamp
and dt), so identical inputs give identical outputs.

Resolutions beyond SPEC, documented here because they decide behaviour:
* Hands off (per `wrench.hands_on_mode`) gives a zero command and resets the admittance state,
  so re-gripping never resumes an old velocity.
* Until a first scan arrives the controller is pure admittance (`mode = free`) with the
  identified damping `admittance.linear_damping_ns_per_m`.
* Walking backwards (u_d < 0, SPEC 9): the human controls omega and the speed is limited to
  `shared.backward_speed_limit_mps`; pulling back (F_h < 0 at u_d <= 0) uses the Normal damping
  so that a user stopped in Idle in front of a wall can still back away.
* Votes are cast only while |phi_h| exceeds `voting.vote_phi_min_rad` (SPEC 8: no torque,
  no vote).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from walker.core.admittance import Admittance
from walker.core.bundle import PathBundle, make_bundle
from walker.core.clustering import find_clusters
from walker.core.config import BundleConfig, GridConfig, WalkerConfig
from walker.core.geometry_cache import cached_geometry
from walker.core.grid import (
    GridGeometry,
    LocalGrid,
    build_grid,
    first_collisions,
    make_geometry,
    map_points_in_robot,
)
from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.core.record import Cluster, ControllerRecord, LevelResult, Mode, State, WrenchInputs
from walker.core.safety_layer import SafetyLayer
from walker.core.scan_validity import ScanQuality
from walker.core.selection import ClusterVoter, classify, closest_cluster
from walker.core.shared_control import AngularCommand, angular_command, damping_for
from walker.core.shield import ShieldResult
from walker.core.state_gate import DampingRamp, StateGate
from walker.core.tight import plan_tight, tight_geometry
from walker.core.wrench import WrenchProcessor
from walker.errors import InputError


@functools.lru_cache(maxsize=8)
def planner_geometry(grid: GridConfig, bundle: BundleConfig) -> GridGeometry:
    """Bundles and grid tables for a configuration: kept per process, and on disk per
    configuration (`walker.core.geometry_cache`), so a new process loads them in
    milliseconds."""
    return cached_geometry(grid, bundle, compute_planner_geometry)


def compute_planner_geometry(grid: GridConfig, bundle: BundleConfig) -> GridGeometry:
    """Bundles and grid tables for a configuration, computed (SPEC 5-6)."""
    bundles: tuple[PathBundle, ...] = tuple(
        make_bundle(r, bundle.phi_max_rad, bundle.endpoint_spacing_m, bundle.sample_step_m)
        for r in bundle.radii_m
    )
    return make_geometry(grid, bundles)


@dataclass(frozen=True)
class PlanResult:
    """One planning cycle: the grid, the levels and the state with its chosen cluster.

    Attributes:
        state: the state acted on (after the SPEC 13 hysteresis).
        raw_state: the state the planner saw in this cycle (SPEC 8), before hysteresis.
        blind: the lidar counted as blind (SPEC 12.2); the levels then hold no clusters.
        quality: the scan's validity (REP 117 classes and the forward-sector fractions).
        tight: the tight-space level, when consulted (SPEC 6.1), else None.
        narrow: the selected cluster is a tight-space one: the robot guides the user through
            it at most at `TightConfig.max_speed_mps`.
    """

    grid: LocalGrid = field(repr=False)
    levels: tuple[LevelResult, ...]
    state: State
    selected: Cluster | None
    decided: bool
    decision_time_s: float | None
    turn_in_place_free: bool
    raw_state: State = "normal"
    blind: bool = False
    quality: ScanQuality | None = field(default=None, repr=False)
    tight: LevelResult | None = None
    narrow: bool = False


@dataclass(frozen=True)
class Decision:
    """The command of one cycle and how it was made (`Controller.decide`)."""

    mode: Mode
    angular: AngularCommand
    requested: Command
    shield: ShieldResult
    command: Command


def plan_levels(g: GridGeometry, grid: LocalGrid, config: WalkerConfig) -> tuple[LevelResult, ...]:
    """Cut every path at its first collision and cluster the free ones, per level (SPEC 5-6)."""
    levels = []
    for i, bundle in enumerate(g.bundles):
        hit = first_collisions(grid, i)
        free = hit >= bundle.n_samples
        reach = bundle.reach_before[np.arange(bundle.n_paths), hit]
        clusters = find_clusters(
            free, bundle.phis_rad, bundle.radius_m, config.clusters.c_sep, config.clusters.w_span_m
        )
        levels.append(LevelResult(bundle.radius_m, bundle.phis_rad, reach, free, clusters))
    return tuple(levels)


class Controller:
    """The i-Walk controller (SPEC 1-9) with the safety layer (SPEC 12-13).

    Args:
        config: the full configuration (SPEC defaults if omitted).
        static_map_points_m: optional map-frame centres (n, 2) of a static map's occupied
            cells; fused into the local grid and the shield whenever `step` is given a
            `map_pose`.
    """

    def __init__(
        self,
        config: WalkerConfig | None = None,
        static_map_points_m: NDArray[np.float64] | None = None,
    ) -> None:
        self.config = cfg = config or WalkerConfig()
        self.geometry = planner_geometry(cfg.grid, cfg.bundle)
        self.tight_geometry = (tight_geometry(self.geometry, cfg.tight, cfg.shield)
                               if cfg.tight.enabled else None)
        self._static_points = static_map_points_m
        self.wrench = WrenchProcessor(cfg.wrench)
        self.admittance = Admittance(cfg.admittance)
        self.voter = ClusterVoter(cfg.voting, cfg.bundle.phi_max_rad)
        self.safety = SafetyLayer(cfg)
        self.shield, self.blind, self.limiter = (self.safety.shield, self.safety.blind,
                                                 self.safety.limiter)
        self.gate = StateGate(cfg.states)
        self.damping = DampingRamp(cfg.damping, cfg.states,
                                   cfg.admittance.linear_damping_ns_per_m)
        self.reset()

    def reset(self) -> None:
        """Back to the state after construction (calibration is kept)."""
        self.admittance.reset()
        self.voter.reset()
        self.safety.reset()
        self.gate.reset()
        self.damping.reset(self.config.admittance.linear_damping_ns_per_m)
        self._plan: PlanResult | None = None
        self._last_scan_stamp: float | None = None
        self._yaw_since_plan = 0.0
        self._in_passage = False

    def command_sent(self, command: Command) -> None:
        """Tell the controller what went to the drives after the runner's gates (a stale
        lidar, hands off), so its one limiter ramps from the command really sent."""
        self.limiter.sent(command)

    def tare(self, left: list[Wrench], right: list[Wrench]) -> None:
        """Static bias and rest noise from wrenches recorded with hands off (SPEC 2, T-32)."""
        self.wrench.tare(left, right)

    @property
    def last_plan(self) -> PlanResult | None:
        return self._plan

    def plan(self, scan: LaserScan, phi_h: float, now_s: float,
             map_pose: Pose2D | None = None, odometry: Odometry | None = None) -> PlanResult:
        """Run one planning cycle (validity, grid, levels, clusters, state, voting) and keep it.

        Args:
            scan: the new scan.
            phi_h: the human intention angle (T-23), rad.
            now_s: the cycle's time, s.
            map_pose: the robot's pose in the static map, to fuse the map (optional).
            odometry: the odometry at the scan, so the shield can carry the scan's points
                along until the next one (None: the robot at the odometry origin).
        """
        cfg = self.config
        static = None
        if map_pose is not None and self._static_points is not None:
            static = map_points_in_robot(self._static_points, map_pose)
        seen = self.safety.see(scan, odometry or Odometry(now_s), static)
        quality, blind = seen.quality, seen.blind
        # The grid gets the same returns as the shield (none inside the footprint).
        grid = build_grid(self.geometry, scan, static, scan_points_m=seen.points_m)
        levels = plan_levels(self.geometry, grid, cfg)
        if blind:
            # Openings seen by a blind lidar are not openings (SPEC 12.2).
            levels = tuple(dataclasses.replace(lv, clusters=()) for lv in levels)
        groups = tuple(level.clusters for level in levels)
        raw, chosen = self._classify(groups, levels, phi_h)
        arc_blocked = intention_blocked(levels, phi_h, cfg.states.assist_horizon_m)
        openings = [c for g in groups for c in g]
        tight, passage = self._passage(grid, openings, raw, phi_h, blind)
        if passage is not None:
            # SPEC 6.1: a narrow opening the levels cannot see, followed robot-guided (as in
            # Assistive) and slowly.
            raw, chosen, openings = "assistive", passage, [passage]
        state = self.gate.update(raw, now_s, arc_blocked=arc_blocked)
        decided, decision_time = False, None
        if state == "observing":
            outcome = self.voter.update(
                groups, phi_h, now_s, turned_rad=self._yaw_since_plan,
                vote=abs(phi_h) > cfg.voting.vote_phi_min_rad,
            )
            levels = tuple(
                dataclasses.replace(lv, clusters=g)
                for lv, g in zip(levels, outcome.groups, strict=True)
            )
            chosen, decided = outcome.selected, outcome.decided
            decision_time = outcome.decision_time_s
        else:
            if self.voter.active:
                self.voter.reset()
            if state == "idle":
                chosen = None
            elif raw != state:
                # Held in Normal/Assistive while the planner sees otherwise: follow the opening
                # nearest the intention, if any (none: the Idle command, SPEC 9).
                chosen = closest_cluster(openings, phi_h)
        self._yaw_since_plan = 0.0
        sweep_free = grid.obstacle_distance_m() > cfg.shared.turn_sweep_radius_m
        narrow = passage is not None and chosen is passage and state != "observing"
        self._plan = PlanResult(grid, levels, state, chosen, decided, decision_time, sweep_free,
                                raw_state=raw, blind=blind, quality=quality, tight=tight,
                                narrow=narrow)
        return self._plan

    def _passage(self, grid: LocalGrid, openings: list[Cluster], raw: State, phi_h: float,
                 blind: bool) -> tuple[LevelResult | None, Cluster | None]:
        """The tight level (when consulted) and the passage to follow, if any (SPEC 6.1)."""
        tg, tight = self.tight_geometry, self.config.tight
        if tg is None or blind:
            return None, None
        window = tight.intent_window_rad
        # Entering a passage needs the levels to offer no opening near the intention (the
        # user's arc may still be free, through a gap too narrow for them); once in one,
        # it is followed while it lasts, whatever the far level sees through it (a door seen
        # from close by opens onto the room behind it).
        if (raw != "idle" and not self._in_passage
                and any(abs(c.phi_rad - phi_h) <= window for c in openings)):
            return None, None
        level = plan_tight(tg, grid, tight, idle=raw == "idle")
        candidates = [c for c in level.clusters
                      if raw == "idle" or abs(c.phi_rad - phi_h) <= window]
        passage = closest_cluster(candidates, phi_h) if candidates else None
        self._in_passage = passage is not None
        return level, passage

    def _classify(self, groups: tuple[tuple[Cluster, ...], ...],
                  levels: tuple[LevelResult, ...], phi_h: float) -> tuple[State, Cluster | None]:
        """SPEC 8 state with the SPEC 13 Normal/Assistive hysteresis and engagement test."""
        cfg = self.config
        engaged = self.gate.state == "assistive"
        frac = cfg.states.assist_exit_frac if engaged else cfg.shared.phi_assist_frac
        raw, chosen = classify(groups, phi_h, frac * cfg.bundle.phi_max_rad)
        # The arc test decides engaging only: once guiding, the robot turns the user's arc
        # off the obstacle, and leaving then would hand back control mid-manoeuvre.
        if raw == "assistive" and not engaged and not intention_blocked(
                levels, phi_h, cfg.states.assist_horizon_m):
            raw = "normal"
        return raw, chosen

    def step(
        self,
        left: Wrench,
        right: Wrench,
        scan: LaserScan | None,
        odometry: Odometry,
        dt: float,
        map_pose: Pose2D | None = None,
    ) -> ControllerRecord:
        """One control cycle.

        Args:
            left, right: the latest handle wrenches (sensor frames).
            scan: the latest scan, or None when there is no lidar; the planner runs only when
                its stamp changes, so passing the same scan again reuses the last plan.
            odometry: wheel odometry; its stamp is the step's time, its yaw rate follows
                clusters between scans and its pose carries the shield's points along.
            dt: time since the previous step, s (> 0).
            map_pose: the robot's pose in the static map, to fuse the map (optional).

        Returns:
            The record of everything decided; `record.command` is the velocity command.
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a finite number > 0 s, got {dt!r}")
        cfg = self.config
        inputs = self.wrench.process(left, right)
        self._yaw_since_plan += odometry.omega_radps * dt

        if not inputs.hands_on:
            self.admittance.reset()
            zero = Command(0.0, 0.0)
            decision = Decision("hands_off", AngularCommand(0.0, 0.0, 0.0, 0.0, 0.0, "hands_off"),
                                zero, *self.safety.limit(zero, odometry, dt))
            return self._finish(odometry.stamp_s, inputs, decision, 0.0, 0.0, 0.0,
                                planned=False)

        pulling_back = inputs.force_n < 0 and self.admittance.u_d <= 0
        damping = (cfg.damping.normal_ns_per_m if (pulling_back and self._plan)
                   else self.damping.value)
        desired = self.admittance.step(inputs.force_n, inputs.torque_nm, damping, dt)
        u_d, omega_d = desired.u_d, desired.omega_d
        phi_h = cfg.k_max * omega_d

        planned = False
        if scan is not None and scan.stamp_s != self._last_scan_stamp:
            self.plan(scan, phi_h, odometry.stamp_s, map_pose, odometry)
            self._last_scan_stamp = scan.stamp_s
            planned = True

        plan = self._plan
        if plan is None:
            self.damping.reset(cfg.admittance.linear_damping_ns_per_m)
        else:
            self.damping.step(damping_for(plan.state, cfg.damping), dt)
        decision = self.decide(plan, u_d, omega_d, odometry, dt)
        return self._finish(odometry.stamp_s, inputs, decision, u_d, omega_d, phi_h,
                            planned=planned)

    def decide(self, plan: PlanResult | None, u_d: float, omega_d: float,
               odometry: Odometry, dt: float | None) -> Decision:
        """SPEC 9 command, then the shield (SPEC 12), then the base limits.

        This is the single-cycle entry point every runner shares: `step` calls it each
        cycle, `walker plan` once (`dt = None`: no acceleration limit, no backing budget).
        """
        if plan is None:
            mode: Mode = "free"
            ang = AngularCommand(omega_d, 0.0, 0.0, 0.0, 0.0, "free")
            requested = Command(u_d, omega_d)
        else:
            mode, requested, ang = self.command_for(plan, u_d, omega_d)
        shielded, command = self.safety.limit(requested, odometry, dt,
                                              narrow=plan is not None and plan.narrow)
        if shielded.blind and mode == "planner":
            mode = "blind"
        return Decision(mode, ang, requested, shielded, command)

    def command_for(
        self, plan: PlanResult, u_d: float, omega_d: float
    ) -> tuple[Mode, Command, AngularCommand]:
        """SPEC 9 command for a plan and desired velocities, before the shield and limits.

        Returns (mode, command, angular): `backward` when u_d < 0 (human omega, limited
        speed), else `planner` with T-28 (u_cmd = u_d) and the T-29 angular command.
        """
        ang = angular_command(plan.state, plan.selected, u_d, omega_d,
                              self.config.k_max * omega_d, self.config.shared,
                              plan.turn_in_place_free)
        if u_d < 0:
            u = max(u_d, -self.config.shared.backward_speed_limit_mps)
            return "backward", Command(u, omega_d), ang
        if plan.state == "idle":
            # SPEC 13: Idle means "only turn in place" (thesis 6.2.4); T-37's F/b creep is
            # capped so that a harder push does not creep faster.
            return "planner", Command(min(u_d, self.config.states.idle_speed_cap_mps),
                                      ang.omega_radps), ang
        if plan.narrow:
            # SPEC 6.1: through a narrow opening at most at the tight speed, on the cluster's
            # path (the curvature holds, so the yaw rate scales with the speed).
            u = min(u_d, self.config.tight.max_speed_mps)
            return "planner", Command(u, u * plan.selected.kappa if plan.selected else 0.0), ang
        return "planner", Command(u_d, ang.omega_radps), ang

    def _finish(
        self,
        stamp: float,
        inputs: WrenchInputs,
        decision: Decision,
        u_d: float,
        omega_d: float,
        phi_h: float,
        planned: bool,
    ) -> ControllerRecord:
        plan = self._plan
        ang = decision.angular
        return ControllerRecord(
            stamp_s=stamp,
            state=plan.state if plan else "normal",
            mode=decision.mode,
            planned=planned,
            inputs=inputs,
            u_d=u_d,
            omega_d=omega_d,
            phi_h=phi_h,
            levels=plan.levels if plan else (),
            selected=plan.selected if plan else None,
            decided=plan.decided if plan else False,
            decision_time_s=plan.decision_time_s if plan else None,
            alpha=ang.alpha,
            beta=ang.beta,
            phi_shared=ang.phi_shared,
            kappa_shared=ang.kappa_shared,
            damping_ns_per_m=self.damping.value,
            command=decision.command,
            requested=decision.requested,
            shield=decision.shield,
            raw_state=plan.raw_state if plan else "normal",
            blind=decision.shield.blind,
            tight=plan.tight if plan else None,
            narrow=plan.narrow if plan else False,
        )


def intention_blocked(levels: tuple[LevelResult, ...], phi_h: float, horizon_m: float) -> bool:
    """Whether the path of the user's intention meets an obstacle within `horizon_m` (SPEC 13).

    On every level, the path closest to phi_h is the user's arc; it is blocked when it is cut
    before `horizon_m` of arc length. Assistive guidance is for a user whose own arc runs into
    something, not for one walking along a wall that the arc never meets.
    """
    for level in levels:
        i = int(np.argmin(np.abs(level.phis_rad - phi_h)))
        if not level.free[i] and level.reach_m[i] < horizon_m:
            return True
    return False
