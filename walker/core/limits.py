"""Base command limits, applied last (SPEC 9): speed limits, then acceleration on speeding up.

One limiter for every runner. A stop, or any slowing towards zero, is never slowed down, so a
safety rule (the shield, a gate, hands off) takes effect in the cycle it fires; the
acceleration limit only holds back speeding up, which also keeps a released stop from jumping
back to the controller's speed.
"""

from __future__ import annotations

from walker.core.config import LimitsConfig
from walker.core.messages import Command

_ZERO = Command(0.0, 0.0)


def velocity_limits(cmd: Command, lim: LimitsConfig) -> Command:
    """Clamp a command to the base's speed limits."""
    return Command(
        min(max(cmd.u_mps, -lim.u_max_mps), lim.u_max_mps),
        min(max(cmd.omega_radps, -lim.omega_max_radps), lim.omega_max_radps),
    )


def ramp(target: float, last: float, step: float) -> float:
    """Move from `last` towards `target` by at most `step`, except towards zero (free)."""
    if target * last >= 0 and abs(target) <= abs(last):
        return target  # slowing down or stopping: immediate
    base = 0.0 if target * last < 0 else last  # a sign change: the stop part is free
    return min(max(target, base - step), base + step)


class CommandLimiter:
    """Speed limits, then acceleration limits on speeding up only.

    Args:
        limits: the base's limits (m/s, rad/s, m/s², rad/s²).
    """

    def __init__(self, limits: LimitsConfig) -> None:
        self.limits = limits
        self._last = _ZERO

    @property
    def last(self) -> Command:
        return self._last

    def reset(self) -> None:
        self._last = _ZERO

    def sent(self, command: Command) -> None:
        """The command that actually went to the drives (a gate may have stopped it after
        `limit`); the next acceleration step starts from it."""
        self._last = command

    def limit(self, command: Command, dt: float | None) -> Command:
        """The command after limits, given the time since the last one (s).

        `dt = None` applies the speed limits only (a single planning cycle, `walker plan`).
        """
        lim = self.limits
        out = velocity_limits(command, lim)
        if dt is not None:
            out = Command(ramp(out.u_mps, self._last.u_mps, lim.accel_max_mps2 * dt),
                          ramp(out.omega_radps, self._last.omega_radps,
                               lim.alpha_max_radps2 * dt))
        self._last = out
        return out
