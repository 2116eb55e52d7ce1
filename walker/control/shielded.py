"""A plugged controller behind walker's safety layer (SPEC 16).

`Shielded` is what the control loop drives when `--controller` names anything but the i-Walk
controller. Each cycle:

1. the handle wrenches go through walker's own wrench processing (SPEC 2), tared at start-up
   like the i-Walk controller's, so the loop's hands-off gate and the run's force metrics mean
   the same for every controller;
2. a new scan goes to the safety layer (validity, blind monitor, the shield's points; SPEC 12),
   with the static map fused when the robot knows its pose in it (SPEC 7);
3. the plugged controller is stepped on the raw inputs (`walker.control.protocol`);
4. its command is checked (a `Command` of finite numbers), zeroed while the hands are off, then
   passes the motion shield and the base limits (`walker.core.safety_layer.SafetyLayer`).

The loop's gates (stale F/T or lidar, hands off, faults) apply after that, as for the i-Walk
controller. The record is a full `ControllerRecord` with mode `external` (or `hands_off`,
`blind`); the plugged record's `state`, `u_d` and `omega_d` are carried over when present.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker.control.protocol import PluggableController
from walker.core.config import WalkerConfig
from walker.core.grid import map_points_in_robot
from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.core.record import STATES, ControllerRecord, Mode, State
from walker.core.safety_layer import SafetyLayer
from walker.core.wrench import WrenchProcessor
from walker.errors import ConfigError, InputError

_ZERO = Command(0.0, 0.0)


class Shielded:
    """A plugged controller with walker's wrench processing, shield and limits (module doc).

    Args:
        inner: the plugged controller.
        config: the configuration (wrench processing, shield, limits).
        static_map_points_m: map-frame centres (n, 2) of a static map's occupied cells, fused
            into the shield when `step` is given a `map_pose`.
        name: how errors name the controller (its `--controller` value).
    """

    def __init__(self, inner: PluggableController, config: WalkerConfig,
                 static_map_points_m: NDArray[np.float64] | None = None,
                 name: str = "") -> None:
        self.inner = inner
        self.config = config
        self.name = name or type(inner).__name__
        self.wrench = WrenchProcessor(config.wrench)
        self.safety = SafetyLayer(config)
        self.shield = self.safety.shield
        self._static = static_map_points_m
        self._last_scan_stamp: float | None = None

    def tare(self, left: list[Wrench], right: list[Wrench]) -> None:
        self.wrench.tare(left, right)
        _call_optional(self.inner, "tare", left, right)

    def reset(self) -> None:
        """Back to rest (the calibration is kept), the plugged controller too."""
        self.safety.reset()
        self._last_scan_stamp = None
        _call_optional(self.inner, "reset")

    def command_sent(self, command: Command) -> None:
        self.safety.limiter.sent(command)
        _call_optional(self.inner, "command_sent", command)

    def step(self, left: Wrench, right: Wrench, scan: LaserScan | None, odometry: Odometry,
             dt: float, map_pose: Pose2D | None = None) -> ControllerRecord:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a finite number > 0 s, got {dt!r}")
        inputs = self.wrench.process(left, right)
        planned = scan is not None and scan.stamp_s != self._last_scan_stamp
        if planned:
            assert scan is not None
            static = (map_points_in_robot(self._static, map_pose)
                      if map_pose is not None and self._static is not None else None)
            self.safety.see(scan, odometry, static)
            self._last_scan_stamp = scan.stamp_s
        rec = self.inner.step(left, right, scan, odometry, dt)
        requested = self._command_of(rec)
        mode: Mode = "external"
        if not inputs.hands_on:
            requested, mode = _ZERO, "hands_off"
        shielded, command = self.safety.limit(requested, odometry, dt)
        if shielded.blind and mode == "external":
            mode = "blind"
        reported = getattr(rec, "state", "normal")
        state: State = next((s for s in STATES if s == reported), "normal")
        u_d = _number(rec, "u_d", requested.u_mps)
        omega_d = _number(rec, "omega_d", requested.omega_radps)
        return ControllerRecord(
            stamp_s=odometry.stamp_s, state=state, mode=mode, planned=planned, inputs=inputs,
            u_d=u_d, omega_d=omega_d, phi_h=self.config.k_max * omega_d, levels=(),
            selected=None, decided=False, decision_time_s=None, alpha=0.0, beta=0.0,
            phi_shared=0.0, kappa_shared=0.0,
            damping_ns_per_m=self.config.admittance.linear_damping_ns_per_m,
            command=command, requested=requested, shield=shielded, raw_state=state,
            blind=shielded.blind,
        )

    def _command_of(self, rec: Any) -> Command:
        cmd = getattr(rec, "command", None)
        if not isinstance(cmd, Command):
            raise ConfigError(
                f"controller {self.name}: step() returned {type(rec).__name__}, whose "
                f"`command` is {type(cmd).__name__}; expected a walker.core.messages.Command")
        if not (math.isfinite(cmd.u_mps) and math.isfinite(cmd.omega_radps)):
            # Dropped for this cycle (the loop counts it and sends zero).
            raise InputError(f"controller {self.name}: command ({cmd.u_mps}, "
                             f"{cmd.omega_radps}) is not finite")
        return cmd


def _number(rec: Any, attr: str, default: float) -> float:
    value = getattr(rec, attr, default)
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else default


def _call_optional(obj: Any, method: str, *args: Any) -> None:
    fn = getattr(obj, method, None)
    if callable(fn):
        fn(*args)
