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

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from walker.admittance import Admittance
from walker.bundle import PathBundle, make_bundle
from walker.clustering import find_clusters
from walker.config import BundleConfig, GridConfig, LimitsConfig, WalkerConfig
from walker.errors import InputError
from walker.grid import (
    GridGeometry,
    LocalGrid,
    build_grid,
    first_collisions,
    make_geometry,
    map_points_in_robot,
)
from walker.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.record import Cluster, ControllerRecord, LevelResult, Mode, State, WrenchInputs
from walker.selection import ClusterVoter, classify
from walker.shared_control import AngularCommand, angular_command, damping_for
from walker.wrench import WrenchProcessor


@functools.lru_cache(maxsize=8)
def planner_geometry(grid: GridConfig, bundle: BundleConfig) -> GridGeometry:
    """Bundles and grid tables for a configuration; computed once per process and reused."""
    bundles: tuple[PathBundle, ...] = tuple(
        make_bundle(r, bundle.phi_max_rad, bundle.endpoint_spacing_m, bundle.sample_step_m)
        for r in bundle.radii_m
    )
    return make_geometry(grid, bundles)


@dataclass(frozen=True)
class PlanResult:
    """One planning cycle: the grid, the levels and the state with its chosen cluster."""

    grid: LocalGrid = field(repr=False)
    levels: tuple[LevelResult, ...]
    state: State
    selected: Cluster | None
    decided: bool
    decision_time_s: float | None
    turn_in_place_free: bool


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


def velocity_limits(cmd: Command, lim: LimitsConfig) -> Command:
    """Clamp a command to the base's speed limits (SPEC 9: limits apply last)."""
    return Command(
        min(max(cmd.u_mps, -lim.u_max_mps), lim.u_max_mps),
        min(max(cmd.omega_radps, -lim.omega_max_radps), lim.omega_max_radps),
    )


class Controller:
    """The i-Walk controller (SPEC 1-9).

    Args:
        config: the full configuration (SPEC defaults if omitted).
        static_map_points_m: optional map-frame centres (n, 2) of a static map's occupied
            cells; fused into the local grid whenever `step` is given a `map_pose`.
    """

    def __init__(
        self,
        config: WalkerConfig | None = None,
        static_map_points_m: NDArray[np.float64] | None = None,
    ) -> None:
        self.config = config or WalkerConfig()
        self.geometry = planner_geometry(self.config.grid, self.config.bundle)
        self._static_points = static_map_points_m
        self.wrench = WrenchProcessor(self.config.wrench)
        self.admittance = Admittance(self.config.admittance)
        self.voter = ClusterVoter(self.config.voting, self.config.bundle.phi_max_rad)
        self.reset()

    def reset(self) -> None:
        """Back to the state after construction (calibration is kept)."""
        self.admittance.reset()
        self.voter.reset()
        self._plan: PlanResult | None = None
        self._last_scan_stamp: float | None = None
        self._yaw_since_plan = 0.0
        self._damping = self.config.admittance.linear_damping_ns_per_m
        self._last_cmd = Command(0.0, 0.0)

    def tare(self, left: list[Wrench], right: list[Wrench]) -> None:
        """Static bias and rest noise from wrenches recorded with hands off (SPEC 2, T-32)."""
        self.wrench.tare(left, right)

    @property
    def last_plan(self) -> PlanResult | None:
        return self._plan

    def plan(self, scan: LaserScan | None, phi_h: float, now_s: float,
             map_pose: Pose2D | None = None) -> PlanResult:
        """Run one planning cycle (grid, levels, clusters, state, voting) and keep it."""
        static = None
        if map_pose is not None and self._static_points is not None:
            static = map_points_in_robot(self._static_points, map_pose)
        grid = build_grid(self.geometry, scan, static)
        levels = plan_levels(self.geometry, grid, self.config)
        groups = tuple(level.clusters for level in levels)
        phi_assist = self.config.shared.phi_assist_frac * self.config.bundle.phi_max_rad
        state, chosen = classify(groups, phi_h, phi_assist)
        decided, decision_time = False, None
        if state == "observing":
            outcome = self.voter.update(
                groups, phi_h, now_s, turned_rad=self._yaw_since_plan,
                vote=abs(phi_h) > self.config.voting.vote_phi_min_rad,
            )
            levels = tuple(
                LevelResult(lv.radius_m, lv.phis_rad, lv.reach_m, lv.free, g)
                for lv, g in zip(levels, outcome.groups, strict=False)
            )
            chosen, decided = outcome.selected, outcome.decided
            decision_time = outcome.decision_time_s
        elif self.voter.active:
            self.voter.reset()
        self._yaw_since_plan = 0.0
        sweep_free = grid.obstacle_distance_m() > self.config.shared.turn_sweep_radius_m
        self._plan = PlanResult(grid, levels, state, chosen, decided, decision_time, sweep_free)
        return self._plan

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
            odometry: wheel odometry; its stamp is the step's time and its yaw rate is used to
                follow clusters between scans.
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
            return self._finish(odometry.stamp_s, inputs, "hands_off", Command(0.0, 0.0),
                                0.0, 0.0, 0.0, 0.0, 0.0, planned=False)

        pulling_back = inputs.force_n < 0 and self.admittance.u_d <= 0
        damping = cfg.damping.normal_ns_per_m if (pulling_back and self._plan) else self._damping
        desired = self.admittance.step(inputs.force_n, inputs.torque_nm, damping, dt)
        u_d, omega_d = desired.u_d, desired.omega_d
        phi_h = cfg.k_max * omega_d

        planned = False
        if scan is not None and scan.stamp_s != self._last_scan_stamp:
            self._check_scan(scan)
            self.plan(scan, phi_h, odometry.stamp_s, map_pose)
            self._last_scan_stamp = scan.stamp_s
            planned = True

        plan = self._plan
        if plan is None:
            self._damping = cfg.admittance.linear_damping_ns_per_m
            return self._finish(odometry.stamp_s, inputs, "free", Command(u_d, omega_d),
                                u_d, omega_d, phi_h, 0.0, 0.0, planned=planned, dt=dt)
        self._damping = damping_for(plan.state, cfg.damping)
        mode, cmd, ang = self.command_for(plan, u_d, omega_d)
        return self._finish(odometry.stamp_s, inputs, mode, cmd, u_d, omega_d, phi_h,
                            ang.alpha, ang.beta, planned=planned, phi_shared=ang.phi_shared,
                            kappa_shared=ang.kappa_shared, dt=dt)

    def command_for(
        self, plan: PlanResult, u_d: float, omega_d: float
    ) -> tuple[Mode, Command, AngularCommand]:
        """SPEC 9 command for a plan and desired velocities, before the base limits.

        Returns (mode, command, angular): `backward` when u_d < 0 (human omega, limited
        speed), else `planner` with T-28 (u_cmd = u_d) and the T-29 angular command.
        """
        ang = angular_command(plan.state, plan.selected, u_d, omega_d,
                              self.config.k_max * omega_d, self.config.shared,
                              plan.turn_in_place_free)
        if u_d < 0:
            u = max(u_d, -self.config.shared.backward_speed_limit_mps)
            return "backward", Command(u, omega_d), ang
        return "planner", Command(u_d, ang.omega_radps), ang

    def _check_scan(self, scan: LaserScan) -> None:
        r = scan.ranges
        if np.isnan(r).all():
            raise InputError(f"scan at t={scan.stamp_s:.3f} s has no valid range (all NaN)")

    def _finish(
        self,
        stamp: float,
        inputs: WrenchInputs,
        mode: Mode,
        raw: Command,
        u_d: float,
        omega_d: float,
        phi_h: float,
        alpha: float,
        beta: float,
        planned: bool,
        phi_shared: float = 0.0,
        kappa_shared: float = 0.0,
        dt: float | None = None,
    ) -> ControllerRecord:
        cmd = self._limit(raw, dt)
        plan = self._plan
        return ControllerRecord(
            stamp_s=stamp,
            state=plan.state if plan else "normal",
            mode=mode,
            planned=planned,
            inputs=inputs,
            u_d=u_d,
            omega_d=omega_d,
            phi_h=phi_h,
            levels=plan.levels if plan else (),
            selected=plan.selected if plan else None,
            decided=plan.decided if plan else False,
            decision_time_s=plan.decision_time_s if plan else None,
            alpha=alpha,
            beta=beta,
            phi_shared=phi_shared,
            kappa_shared=kappa_shared,
            damping_ns_per_m=self._damping,
            command=cmd,
        )

    def _limit(self, cmd: Command, dt: float | None) -> Command:
        """Base velocity limits, then acceleration limits relative to the last command.

        `dt = None` skips the acceleration limit: used for the hands-off stop, which must not
        be slowed down.
        """
        lim = self.config.limits
        limited = velocity_limits(cmd, lim)
        u, w = limited.u_mps, limited.omega_radps
        if dt is not None:
            du = lim.accel_max_mps2 * dt
            dw = lim.alpha_max_radps2 * dt
            u = min(max(u, self._last_cmd.u_mps - du), self._last_cmd.u_mps + du)
            w = min(max(w, self._last_cmd.omega_radps - dw), self._last_cmd.omega_radps + dw)
        self._last_cmd = Command(u, w)
        return self._last_cmd
