"""What a pluggable controller implements, and what the control loop drives (SPEC 16).

A plugged controller is a class constructed as `Class(config)` (a `WalkerConfig`; a class
whose constructor takes no argument is constructed as `Class()`) with one method:

    step(left, right, scan, odometry, dt) -> record

called at every control cycle (100 Hz) with the latest handle wrenches (sensor frames, as the
devices send them), the latest scan (the same object until a new one arrives; None when there
is no lidar), the wheel odometry (its stamp is the cycle's time) and the time since the last
call. The record needs one attribute, `command` (a `walker.core.messages.Command`: forward
speed m/s and yaw rate rad/s); it may also carry `state` (one of `walker.core.record.STATES`),
`u_d` and `omega_d` (what the user asked for, m/s and rad/s), which the run's trace and tables
show. Optional methods: `tare(left, right)` (lists of hands-off frames at start-up),
`reset()` (the loop restarts the controller from rest after stale F/T frames) and
`command_sent(command)` (what went to the drives after the gates).

Whatever the plugged controller commands passes the safety layer (`walker.control.shielded`).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from walker.core.config import WalkerConfig
from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.core.record import ControllerRecord


class StepRecord(Protocol):
    """The minimal record of a plugged controller's step."""

    @property
    def command(self) -> Command: ...


@runtime_checkable
class PluggableController(Protocol):
    """A controller `--controller package.module:Class` can name (module doc)."""

    def step(self, left: Wrench, right: Wrench, scan: LaserScan | None, odometry: Odometry,
             dt: float) -> StepRecord: ...


class LoopController(Protocol):
    """What `walker.runtime.loop.ControlLoop` drives: the i-Walk `Controller`, or a plugged
    controller behind `Shielded`. Both return the full `ControllerRecord` and own the shield
    whose reach the loop reports."""

    config: WalkerConfig
    shield: Any

    def step(self, left: Wrench, right: Wrench, scan: LaserScan | None, odometry: Odometry,
             dt: float, map_pose: Pose2D | None = None) -> ControllerRecord: ...

    def tare(self, left: list[Wrench], right: list[Wrench]) -> None: ...

    def reset(self) -> None: ...

    def command_sent(self, command: Command) -> None: ...
