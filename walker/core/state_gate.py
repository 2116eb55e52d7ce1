"""State hysteresis and ramped damping (SPEC 13): the planner's state, steadied for the user.

The planner classifies every scan (SPEC 8). Taken raw, that state can flip every scan where a
cluster's span or angle sits at a threshold, and the damping (T-37) flips with it. Two rules
steady it:

* `StateGate`: a new state must be seen for `confirm_s` before it is taken, and a state is
  kept for at least `min_dwell_s`. Assistive -> Normal waits `assist_release_s` instead of
  `confirm_s` while the user's arc still meets an obstacle: in a corridor of obstacles a second
  apart, the raw state leaves Assistive between them, and following it would switch the
  guidance off and on at every obstacle. A user whose arc is clear gets Normal back at once.
  Safety does not wait for either: the shield acts on every
  cycle whatever the state.
* `DampingRamp`: the linear damping moves to the state's value in log space (the values span
  26 to 1033 N·s/m), a full change between the extreme values taking `damping_ramp_s`.
"""

from __future__ import annotations

import math

from walker.core.config import DampingConfig, StatesConfig
from walker.core.record import State


class StateGate:
    """Minimum dwell and confirmation on the planner's raw state."""

    def __init__(self, config: StatesConfig) -> None:
        self._cfg = config
        self.reset()

    def reset(self) -> None:
        self.state: State | None = None
        self._since_s = 0.0
        self._candidate: State | None = None
        self._candidate_since_s = 0.0
        self.switches = 0

    def update(self, raw: State, now_s: float, arc_blocked: bool = False) -> State:
        """Feed one planning cycle's raw state; returns the state to act on.

        `arc_blocked`: the user's intended arc meets an obstacle within the horizon (SPEC 13);
        it holds Assistive against a raw Normal for `assist_release_s`.
        """
        if self.state is None:
            self.state, self._since_s = raw, now_s
            return raw
        if raw == self.state:
            self._candidate = None
            return self.state
        if raw != self._candidate:
            self._candidate, self._candidate_since_s = raw, now_s
        confirm_s = self._cfg.confirm_s
        if self.state == "assistive" and raw == "normal" and arc_blocked:
            confirm_s = max(confirm_s, self._cfg.assist_release_s)
        if (now_s - self._candidate_since_s >= confirm_s - 1e-9
                and now_s - self._since_s >= self._cfg.min_dwell_s - 1e-9):
            self.state, self._since_s = raw, now_s
            self._candidate = None
            self.switches += 1
        return self.state


class DampingRamp:
    """Linear damping that follows the state's value at a bounded rate in log space."""

    def __init__(self, damping: DampingConfig, states: StatesConfig, initial: float) -> None:
        values = [damping.normal_ns_per_m, damping.assistive_ns_per_m,
                  damping.observing_ns_per_m, damping.idle_ns_per_m]
        span = math.log(max(values) / min(values))
        ramp_s = states.damping_ramp_s
        self._rate = math.inf if ramp_s <= 0 or span == 0 else span / ramp_s
        self.value = initial

    def reset(self, value: float) -> None:
        self.value = value

    def step(self, target: float, dt: float) -> float:
        """Move towards `target` for `dt` seconds; returns the new damping."""
        if not math.isfinite(self._rate):
            self.value = target
            return target
        step = self._rate * dt
        delta = math.log(target / self.value)
        self.value *= math.exp(min(max(delta, -step), step))
        return self.value
