"""One planning cycle on a scan cast from a map: what `walker plan` shows (CONTRACTS.md).

The robot is at rest before the cycle and has no votes yet; the command is the SPEC 9
command for the given intention (u_d, omega_d), with the base's velocity limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from walker.core.config import WalkerConfig
from walker.core.controller import Controller, Decision, PlanResult
from walker.core.messages import Command, LaserScan, Odometry, Pose2D
from walker.core.record import LevelResult
from walker.core.shared_control import AngularCommand, damping_for
from walker.core.shield import ShieldResult
from walker.core.tight import plan_tight
from walker.errors import InputError
from walker.world.maps import OccupancyMap, load_map, shipped_map
from walker.world.raycast import cast_scan, lidar_pose_in_map


@dataclass(frozen=True)
class PlanReport:
    """Result of `plan_on_map`: inputs, the scan, the plan and the command."""

    map_path: Path | None
    occ_map: OccupancyMap
    pose: Pose2D
    u_d: float
    omega_d: float
    phi_h: float
    scan: LaserScan
    plan: PlanResult
    angular: AngularCommand
    command: Command
    damping_ns_per_m: float
    decision: Decision
    tight: LevelResult | None = None
    """The tight-space level at this pose (the plan's own if it was consulted)."""

    def to_json(self) -> dict[str, Any]:
        """The CONTRACTS.md `walker plan --json` object (extra keys allowed). `tight` is the
        tight-space level (SPEC 6.1), computed for the report even when the controller did not
        consult it (`consulted`), with `narrow` when the robot follows one of its clusters."""
        sel = self.plan.selected
        q = self.plan.quality
        return {
            "state": self.plan.state,
            "levels": [level_json(lv) for lv in self.plan.levels],
            "tight": None if self.tight is None else {
                **level_json(self.tight), "consulted": self.plan.tight is not None,
                "narrow": self.plan.narrow},
            "selected": None
            if sel is None
            else {
                "level_radius_m": sel.level_radius_m,
                "phi_rad": sel.phi_rad,
                "span_m": sel.span_m,
                "kappa": sel.kappa,
            },
            "command": {"u_cmd": self.command.u_mps, "omega_cmd": self.command.omega_radps},
            "damping": {"linear_ns_per_m": self.damping_ns_per_m},
            "intention": {"u_d": self.u_d, "omega_d": self.omega_d, "phi_h": self.phi_h},
            "pose": {"x_m": self.pose.x_m, "y_m": self.pose.y_m, "yaw_rad": self.pose.yaw_rad},
            "alpha": self.angular.alpha,
            "beta": self.angular.beta,
            "phi_shared": self.angular.phi_shared,
            "mode": self.decision.mode,
            "blind": self.plan.blind,
            "scan": {
                "valid_fraction": q.valid_fraction if q else 1.0,
                "too_close_fraction": q.too_close_fraction if q else 0.0,
            },
            "requested": {"u_cmd": self.decision.requested.u_mps,
                          "omega_cmd": self.decision.requested.omega_radps},
            "shield": shield_json(self.decision.shield),
        }


def level_json(lv: LevelResult) -> dict[str, Any]:
    """One planning level: its paths, free paths and clusters."""
    return {
        "radius_m": lv.radius_m,
        "n_paths": lv.n_paths,
        "n_free": lv.n_free,
        "clusters": [{"phi_rad": c.phi_rad, "span_m": c.span_m, "kappa": c.kappa,
                      "kappa_min": c.kappa_min, "kappa_max": c.kappa_max}
                     for c in lv.clusters],
    }


def shield_json(r: ShieldResult) -> dict[str, Any]:
    """What the shield did, as strict JSON (SPEC 12.1).

    Distances beyond the shield's horizon have no number: `contact_distance_m` is then null
    with `contact_in_horizon: false`, `clearance_m` null with `clearance_in_reach: false`, and
    `speed_limit_mps` null with `limited: false`.
    """
    return {
        "reason": r.reason,
        "limited": math.isfinite(r.speed_limit_mps),
        "scale": r.scale,
        "speed_limit_mps": r.speed_limit_mps if math.isfinite(r.speed_limit_mps) else None,
        "contact_in_horizon": math.isfinite(r.contact_distance_m),
        "contact_distance_m": (r.contact_distance_m if math.isfinite(r.contact_distance_m)
                               else None),
        "clearance_in_reach": math.isfinite(r.clearance_m),
        "clearance_m": r.clearance_m if math.isfinite(r.clearance_m) else None,
    }


def resolve_map(name_or_path: str | Path) -> Path:
    """A map YAML path as given, or a map shipped in `worlds/` by name."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    if p.is_dir() or (p.suffix in (".yaml", ".yml") and not p.exists() and p.parent != Path(".")):
        return p  # let load_map report the missing file with its path
    return shipped_map(str(name_or_path))


def check_pose_on_map(occ_map: OccupancyMap, pose: Pose2D, path: Path | None = None,
                      allow_unknown: bool = False) -> None:
    """Refuse a pose off the map, inside an obstacle, or in unknown map space unless
    `allow_unknown` (a typo or a wrong map, not a situation to plan in).

    Unknown cells (grey in a map_server image) were never observed: nothing there says the
    robot could stand there. Off the map, the message gives the map's extent, in its own grid
    frame when the map_server origin has a yaw (`OccupancyMap.describe_extent`).
    """
    what = f"{path}: pose" if path is not None else "pose"
    row, col = occ_map.locate(pose.x_m, pose.y_m, what=what)
    if bool(occ_map.occupied[row, col]):
        raise InputError(f"{what} ({pose.x_m:g}, {pose.y_m:g}) is inside an obstacle")
    if bool(occ_map.unknown[row, col]) and not allow_unknown:
        raise InputError(
            f"{what} ({pose.x_m:g}, {pose.y_m:g}) is in unknown map space (cell row {row}, "
            f"column {col} was never observed); pass --allow-unknown to plan there anyway"
        )


def plan_on_map(
    map_name_or_path: str | Path,
    pose: Pose2D,
    u_d: float = 0.0,
    omega_d: float = 0.0,
    config: WalkerConfig | None = None,
    allow_unknown: bool = False,
) -> PlanReport:
    """Cast a scan from the map at the pose and run one planning cycle on it (the pose is
    checked first: `check_pose_on_map`)."""
    config = config or WalkerConfig()
    path = resolve_map(map_name_or_path)
    occ_map = load_map(path)
    check_pose_on_map(occ_map, pose, path, allow_unknown)
    scan = cast_scan(occ_map, lidar_pose_in_map(pose, config.grid), config.lidar)
    controller = Controller(config)
    phi_h = config.k_max * omega_d
    plan = controller.plan(scan, phi_h, now_s=0.0)
    decision = controller.decide(plan, u_d, omega_d, Odometry(0.0), dt=None)
    angular, command = decision.angular, decision.command
    tight = plan.tight
    if tight is None and controller.tight_geometry is not None:
        # Shown whether or not the controller needed it.
        tight = plan_tight(controller.tight_geometry, plan.grid, config.tight,
                           idle=plan.raw_state == "idle")
    return PlanReport(
        map_path=path,
        occ_map=occ_map,
        pose=pose,
        u_d=u_d,
        omega_d=omega_d,
        phi_h=phi_h,
        scan=scan,
        plan=plan,
        angular=angular,
        command=command,
        damping_ns_per_m=damping_for(plan.state, config.damping),
        decision=decision,
        tight=tight,
    )
