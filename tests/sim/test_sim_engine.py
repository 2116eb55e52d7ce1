"""Engine clock, rate timers and private clients (SPEC 10-11)."""

from __future__ import annotations

import pybullet as p
import pytest

from walker.core.messages import Command, Pose2D
from walker.errors import ConfigError, SimulationError
from walker.sim.engine import EngineConfig, RateTimer, SimEngine
from walker.sim.rollator import SimRollator
from walker.sim.world import SimWorld


def test_rate_timers_fire_at_their_rate_on_a_240_hz_clock():
    dt = 1.0 / 240.0
    timers = {100.0: RateTimer(100.0), 40.0: RateTimer(40.0)}
    fired: dict[float, list[int]] = {rate: [] for rate in timers}
    for k in range(240):  # t = 0 .. 239/240 s: one second
        for rate, timer in timers.items():
            if timer.due(k * dt):
                fired[rate].append(k)
    assert len(fired[100.0]) == 100
    assert len(fired[40.0]) == 40
    gaps = {b - a for a, b in zip(fired[100.0], fired[100.0][1:], strict=False)}
    assert gaps <= {2, 3}
    assert {b - a for a, b in zip(fired[40.0], fired[40.0][1:], strict=False)} == {6}


def test_rate_timer_drops_missed_samples_instead_of_bursting():
    timer = RateTimer(100.0)
    assert timer.due(0.0)
    assert timer.due(0.5)  # 49 samples missed: one fires, the next is due 0.51 s
    assert not timer.due(0.505)
    assert timer.due(0.51)


def test_step_until_counts_fixed_steps():
    with SimEngine() as engine:
        assert engine.step_until(0.1) == 24
        assert engine.time_s == pytest.approx(0.1)
        assert engine.step_until(0.1) == 0
        assert engine.steps == 24


def test_two_engines_in_one_process_are_independent(make_box_map):
    occ = make_box_map()
    with SimEngine() as a, SimEngine() as b:
        assert a.client_id != b.client_id
        robot_a = SimRollator(a, SimWorld(a, occ), Pose2D(0.0, 0.0, 0.0))
        robot_b = SimRollator(b, SimWorld(b, occ), Pose2D(0.0, 0.0, 0.0))
        robot_a.apply_command(Command(0.5, 0.0))
        a.step(240)
        assert robot_a.pose().x_m > 0.3
        assert abs(robot_b.pose().x_m) < 1e-3
        assert b.steps == 0


def test_closed_engine_refuses_to_step():
    engine = SimEngine()
    engine.close()
    engine.close()  # idempotent
    with pytest.raises(SimulationError, match="closed"):
        engine.step()


def test_engine_uses_its_own_client_not_the_default():
    with SimEngine() as engine:
        info = p.getConnectionInfo(physicsClientId=engine.client_id)
        assert info["isConnected"] == 1
        assert info["connectionMethod"] == p.DIRECT


@pytest.mark.parametrize("kwargs", [{"time_step_s": 0.0}, {"solver_iterations": 0},
                                    {"gravity_mps2": -1.0}])
def test_bad_engine_config_is_rejected(kwargs):
    with pytest.raises(ConfigError):
        EngineConfig(**kwargs)
