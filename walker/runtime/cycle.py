"""One control cycle's decisions, shared by every runner (SPEC 14, 17.1).

Read the sensors (`SensorIntake`), restart the controller from rest when F/T frames come back
after going stale, step it when the rules allow, apply the rules to its command
(`SafetyRules`), send the command and hand it back. `walker.runtime.loop.ControlLoop` runs this
on the robot and the simulator, the Gymnasium environment per step, and `walker replay` on the
recorded streams, so all of them decide a cycle the same way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from walker.control.protocol import LoopController
from walker.core.messages import Command, Odometry, Pose2D
from walker.core.record import ControllerRecord
from walker.errors import InputError
from walker.runtime.intake import CycleInputs, SensorIntake
from walker.runtime.run_stats import SafetyCounters
from walker.runtime.safety_rules import ZERO, Gate, SafetyRules


@dataclass(frozen=True, slots=True)
class CycleOutcome:
    """What one cycle read and decided.

    Attributes:
        inputs: the sensor data and its health.
        record: the controller's record (None: not stepped, or it refused its inputs).
        controller_command: the controller's command as reported (zero when gated).
        command: the command sent.
        gate: the rule that changed the command, or None.
        map_pose: the pose in the static map the controller was given (None: none).
    """

    inputs: CycleInputs
    record: ControllerRecord | None
    controller_command: Command
    command: Command
    gate: Gate | None
    map_pose: Pose2D | None


def control_cycle(controller: LoopController, intake: SensorIntake, rules: SafetyRules,
                  counters: SafetyCounters, send: Callable[[Command], Any], start: float,
                  dt: float, read_map_pose: Callable[[], Pose2D | None] | None = None
                  ) -> CycleOutcome:
    """Read, step, gate and send one cycle at time `start`, `dt` after the previous one."""
    return decide_cycle(controller, intake.read(start), rules, counters, send, start, dt,
                        read_map_pose)


def decide_cycle(controller: LoopController, inputs: CycleInputs, rules: SafetyRules,
                 counters: SafetyCounters, send: Callable[[Command], Any], start: float,
                 dt: float, read_map_pose: Callable[[], Pose2D | None] | None = None
                 ) -> CycleOutcome:
    """`control_cycle` on inputs already read at `start` (the Gymnasium environment reads
    them for its observation first)."""
    if inputs.ft_stale_began:
        controller.reset()  # no old velocity may resume when frames come back
    rec: ControllerRecord | None = None
    raw = ZERO
    map_pose = None
    if rules.controller_may_step(inputs):
        base = inputs.odom if inputs.odom is not None else Odometry(start)
        map_pose = read_map_pose() if read_map_pose is not None else None
        try:
            rec = controller.step(inputs.left, inputs.right, inputs.scan,
                                  dataclasses.replace(base, stamp_s=start), dt,
                                  map_pose=map_pose)
            raw = rec.command
        except InputError:
            counters.input_errors += 1
    raw, cmd, gate = rules.apply(inputs, rec, raw)
    send(cmd)
    controller.command_sent(cmd)
    rules.sent(cmd)
    return CycleOutcome(inputs, rec, raw, cmd, gate, map_pose)
