"""The control loop's safety rules on the controller's command (`walker.runtime.loop`).

- F/T frames stale or missing: the controller is not stepped; zero command.
- Hands off (SPEC 2): zero command; counted as a stop when the robot was commanded to move.
- Scan stale or missing: no forward motion, `u <= 0`; turning and backing away stay possible.

Each rule only stops (towards zero), which the controller's limiter never slows down, so a rule
takes effect in the cycle it fires.
"""

from __future__ import annotations

from typing import Literal

from walker.core.messages import Command
from walker.core.record import ControllerRecord
from walker.runtime.intake import CycleInputs
from walker.runtime.run_stats import SafetyCounters

Gate = Literal["ft_stale", "hands_off", "lidar_stale"]

ZERO = Command(0.0, 0.0)


class SafetyRules:
    """Applies the rules in order and counts their stops."""

    def __init__(self, counters: SafetyCounters) -> None:
        self._counters = counters
        self._moving = False  # the last command sent was not zero

    @staticmethod
    def controller_may_step(inputs: CycleInputs) -> bool:
        """False while the F/T frames are stale or missing (no stepping on old inputs)."""
        return not inputs.ft_stale and inputs.left is not None and inputs.right is not None

    def apply(self, inputs: CycleInputs, rec: ControllerRecord | None,
              raw: Command) -> tuple[Command, Command, Gate | None]:
        """(the controller's command as reported, the command to send, the rule that fired).

        `rec` is None when the controller was not stepped or refused its inputs.
        """
        gate: Gate | None = None
        if not self.controller_may_step(inputs):
            gate, raw = "ft_stale", ZERO
        elif rec is not None and not rec.inputs.hands_on:
            gate, raw = "hands_off", ZERO
            if self._moving:
                self._counters.hands_off_stops += 1
                self._counters.safety_stops += 1
        cmd = raw
        if gate is None and inputs.lidar_stale and cmd.u_mps > 0:
            gate, cmd = "lidar_stale", Command(0.0, cmd.omega_radps)
        return raw, cmd, gate

    def sent(self, cmd: Command) -> None:
        """The command that went to the drives."""
        self._moving = cmd.u_mps != 0.0 or cmd.omega_radps != 0.0
