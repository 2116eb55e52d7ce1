"""SPEC 13: state confirmation, minimum dwell, Assistive release hold and the damping ramp."""

from __future__ import annotations

import math

import pytest

from walker.core.config import DampingConfig, StatesConfig
from walker.core.state_gate import DampingRamp, StateGate

DT = 0.025  # one scan period at 40 Hz


def feed(gate: StateGate, raw: str, t0: float, t1: float,
         arc_blocked: bool = False) -> list[tuple[float, str]]:
    """Feed `raw` every scan period from t0 (inclusive) to t1 (exclusive)."""
    out = []
    n = round((t1 - t0) / DT)
    for k in range(n):
        t = t0 + k * DT
        out.append((t, gate.update(raw, t, arc_blocked=arc_blocked)))
    return out


def first_time_in(history: list[tuple[float, str]], state: str) -> float | None:
    return next((t for t, s in history if s == state), None)


def test_a_new_state_is_taken_after_confirm_s_and_not_before_min_dwell() -> None:
    gate = StateGate(StatesConfig(min_dwell_s=1.0, confirm_s=0.3, assist_release_s=2.0))
    feed(gate, "normal", 0.0, 0.5)
    # Idle seen from 0.5 s: confirmed at 0.8 s, but Normal (taken at 0 s) must last until 1.0 s.
    history = feed(gate, "idle", 0.5, 2.0)
    assert first_time_in(history, "idle") == pytest.approx(1.0)
    # Once in Idle (at 1.0 s), Normal from 2.0 s is confirmed at 2.3 s, past Idle's dwell.
    history = feed(gate, "normal", 2.0, 3.0)
    assert first_time_in(history, "normal") == pytest.approx(2.3)
    assert gate.switches == 2


def test_a_flicker_shorter_than_confirm_s_never_switches() -> None:
    gate = StateGate(StatesConfig(min_dwell_s=0.0, confirm_s=0.3))
    t = 0.0
    for _ in range(40):  # 0.2 s of Assistive, 0.2 s of Normal, repeated
        for raw in ("assistive", "normal"):
            for _ in range(8):
                assert gate.update(raw, t) == "assistive"
                t += DT
    assert gate.switches == 0


def test_a_blocked_arc_holds_assistive_for_assist_release_s_of_normal() -> None:
    gate = StateGate(StatesConfig(min_dwell_s=1.0, confirm_s=0.3, assist_release_s=2.0))
    feed(gate, "assistive", 0.0, 3.0)
    # A 1.5 s gap before the next obstacle on the user's arc keeps the guidance on ...
    history = feed(gate, "normal", 3.0, 4.5, arc_blocked=True)
    assert {s for _, s in history} == {"assistive"}
    feed(gate, "assistive", 4.5, 6.0, arc_blocked=True)
    # ... and a longer stretch hands back to Normal 2.0 s after it began.
    history = feed(gate, "normal", 6.0, 9.0, arc_blocked=True)
    assert first_time_in(history, "normal") == pytest.approx(8.0)
    assert gate.switches == 1


def test_a_clear_arc_gets_normal_back_after_confirm_s() -> None:
    gate = StateGate(StatesConfig(min_dwell_s=1.0, confirm_s=0.3, assist_release_s=2.0))
    feed(gate, "assistive", 0.0, 3.0)
    history = feed(gate, "normal", 3.0, 4.0, arc_blocked=False)
    assert first_time_in(history, "normal") == pytest.approx(3.3)


def test_leaving_assistive_for_another_state_waits_only_confirm_s() -> None:
    gate = StateGate(StatesConfig(min_dwell_s=1.0, confirm_s=0.3, assist_release_s=2.0))
    feed(gate, "assistive", 0.0, 3.0)
    history = feed(gate, "observing", 3.0, 4.0, arc_blocked=True)
    assert first_time_in(history, "observing") == pytest.approx(3.3)


def test_damping_ramp_moves_in_log_space_at_the_configured_rate() -> None:
    damping = DampingConfig()
    ramp = DampingRamp(damping, StatesConfig(damping_ramp_s=0.5), damping.normal_ns_per_m)
    values = [damping.normal_ns_per_m, damping.assistive_ns_per_m,
              damping.observing_ns_per_m, damping.idle_ns_per_m]
    span = math.log(max(values) / min(values))
    # After 0.1 s towards Idle the log-damping has moved 0.1 / 0.5 of the full span.
    value = damping.normal_ns_per_m
    for _ in range(10):
        value = ramp.step(damping.idle_ns_per_m, 0.01)
    assert math.log(value / damping.normal_ns_per_m) == pytest.approx(0.2 * span)
    # The whole span takes 0.5 s, then it holds the target exactly.
    for _ in range(60):
        value = ramp.step(damping.idle_ns_per_m, 0.01)
    assert value == pytest.approx(damping.idle_ns_per_m, rel=1e-12)


def test_a_zero_ramp_time_steps_the_damping() -> None:
    damping = DampingConfig()
    ramp = DampingRamp(damping, StatesConfig(damping_ramp_s=0.0), damping.normal_ns_per_m)
    assert ramp.step(damping.idle_ns_per_m, 0.01) == damping.idle_ns_per_m
