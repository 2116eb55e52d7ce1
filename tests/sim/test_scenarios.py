"""Every shipped scenario in the closed loop (real PyBullet physics, the core controller).

The contract test runs each scenario briefly and checks the JSON keys and invariants; the
determinism test replays with the same seed and compares traces bit for bit; the outcome tests
run the thesis scenarios (and the beyond-the-thesis ones) to the end and assert what the
thesis reports.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.core.config import WalkerConfig
from walker.sim.harness import SIM_SAFETY, TRACE_FIELDS, SimRun
from walker.sim.scenario import builtin_scenarios, find_scenario

SCENARIOS = builtin_scenarios()
CONTRACT_KEYS = {"scenario", "seed", "success", "sim_time_s", "wall_time_s", "real_time_factor",
                 "collisions", "min_clearance_m", "states_visited", "time_in_state_s",
                 "decision", "exit"}


def test_the_shipped_set_is_complete():
    names = set(SCENARIOS)
    movements = ("forward", "backward", "back-forth", "turn360-left", "turn360-right",
                 "left-right", "l-curve-left", "l-curve-right", "s-curve-left", "s-curve-right")
    assert {f"{m}-{s}" for m in movements for s in ("slow", "medium", "fast")} <= names
    assert {"wall-diagonal", "wall-diagonal-torque", "t-junction-left", "t-junction-right",
            "near-wall", "crossroads-left", "crossroads-right", "crossroads-straight",
            "doorway-90", "doorway-80", "corridor-100", "bathroom", "kitchen", "office",
            "lab-run", "corridor-obstacles", "slip-patch"} <= names
    assert find_scenario("t-junction").name == "t-junction-left"


# The push-into-wall family (25 runs of one shape) is represented by two of its members; the
# ones beyond the rollator's traction tip over by design (tests/sim/test_safety_scenarios.py).
CONTRACT_SCENARIOS = sorted(n for n in SCENARIOS if not n.startswith("push-into-wall-")) + [
    "push-into-wall-10n-0deg", "push-into-wall-25n-60deg"]


@pytest.mark.parametrize("name", CONTRACT_SCENARIOS)
def test_contract(name):
    result = SimRun(SCENARIOS[name].with_duration(2.0), seed=3).run()
    d = result.to_json()
    assert CONTRACT_KEYS <= set(d)
    assert d["scenario"] == name and d["seed"] == 3
    assert d["sim_time_s"] == pytest.approx(2.0, abs=1 / 240)
    assert d["states_visited"] and all(
        a != b for a, b in zip(d["states_visited"], d["states_visited"][1:], strict=False))
    assert set(d["time_in_state_s"]) == set(d["states_visited"])
    controlled_s = 2.0 - SIM_SAFETY.tare_s  # the loop's cycles start after the tare
    assert sum(d["time_in_state_s"].values()) == pytest.approx(controlled_s, abs=0.03)
    assert d["collisions"] == 0
    tr = result.trace
    assert set(tr) == set(TRACE_FIELDS)
    # ~100 Hz control after the tare
    assert len(tr["t"]) == pytest.approx(controlled_s * 100, abs=2)
    assert np.all(np.abs(tr["u_cmd"]) <= 1.0 + 1e-9)
    assert np.all(np.abs(tr["omega_cmd"]) <= 1.0 + 1e-9)


@pytest.mark.parametrize("name", ["t-junction-left", "wall-diagonal-torque", "turn360-left-fast"])
def test_same_seed_same_trace(name):
    sc = SCENARIOS[name].with_duration(4.0)
    a = SimRun(sc, seed=11).run().trace
    b = SimRun(sc, seed=11).run().trace
    c = SimRun(sc, seed=12).run().trace
    for k in TRACE_FIELDS:
        assert np.array_equal(a[k], b[k]), k
    assert not np.array_equal(a["raw_left_fz"], c["raw_left_fz"])


def run(name, seed=0):
    return SimRun(find_scenario(name), seed=seed).run()


def test_wall_diagonal_assistive_no_collision():
    r = run("wall-diagonal")
    o = r.outcome
    assert o.success, o.failures
    assert "assistive" in o.states_visited and o.collisions == 0
    # The robot turned away from the wall (left, wall at x = 2 on the right): heading grew.
    assert o.net_yaw_rad > 0.3
    assert r.trace["x"].max() < 2.0 - 0.3


def test_wall_diagonal_torque_guidance_wins():
    r = run("wall-diagonal-torque")
    o = r.outcome
    assert o.success, o.failures
    tr = r.trace
    assistive = tr["state"] == 2
    # While assistive, the user twists right (omega_d < 0); the robot overrides the torque and
    # steers along the cluster, away from the wall: left of what the user asks, mostly left.
    pushing_right = assistive & (tr["omega_d"] < -0.1)
    assert pushing_right.sum() > 50
    assert np.all(tr["omega_cmd"][pushing_right] > tr["omega_d"][pushing_right])
    assert np.median(tr["omega_cmd"][pushing_right]) > 0.05
    assert o.collisions == 0 and r.trace["x"].max() < 2.0 - 0.3


RAMP_S = WalkerConfig().states.damping_ramp_s


def held_for(trace, mask, seconds):
    """Ticks of `mask` that have been in it for at least `seconds` (the damping ramp's time)."""
    n = int(round(seconds * 100.0))
    run_length = np.zeros(mask.size, dtype=int)
    count = 0
    for i, m in enumerate(mask):
        count = count + 1 if m else 0
        run_length[i] = count
    return run_length > n


def damping_is_ramped(trace):
    """No damping step exceeds the SPEC 13 log-space rate (26.33 to 1033.33 in RAMP_S)."""
    ratio = np.abs(np.diff(np.log(trace["damping"])))
    dt = np.diff(trace["t"])
    rate = math.log(1033.33 / 26.33) / RAMP_S
    # Pulling back uses the Normal damping directly (SPEC 9): none of these runs pulls back.
    return bool(np.all(ratio <= rate * dt + 1e-9))


@pytest.mark.parametrize("name, branch, exit_", [("t-junction-left", "left", "left_exit"),
                                                 ("t-junction-right", "right", "right_exit")])
def test_t_junction(name, branch, exit_):
    r = run(name)
    o = r.outcome
    assert o.success, o.failures
    assert "observing" in o.states_visited
    tr = r.trace
    observing = held_for(tr, tr["state"] == 1, RAMP_S)
    assert observing.any() and np.allclose(tr["damping"][observing], 56.33)
    assert damping_is_ramped(tr)
    assert o.decision["branch"] == branch and o.exit == exit_ and o.collisions == 0


def test_near_wall_idle_then_turn_in_place():
    r = run("near-wall")
    o = r.outcome
    assert o.success, o.failures
    tr = r.trace
    idle = tr["state"] == 3
    assert np.allclose(tr["damping"][held_for(tr, idle, RAMP_S)], 1033.33)
    assert damping_is_ramped(tr)
    # In idle, omega_cmd = 0.6 omega_d (after the acceleration limit has caught up).
    settled = idle & (np.abs(tr["omega_cmd"] - 0.6 * tr["omega_d"]) < 1e-9)
    assert settled.sum() > 0.5 * idle.sum()
    assert o.collisions == 0


@pytest.mark.parametrize("name", ["crossroads-left", "crossroads-right", "crossroads-straight",
                                  "doorway-80", "bathroom", "lab-run", "corridor-obstacles"])
def test_beyond_the_thesis(name):
    o = run(name).outcome
    assert o.success, o.failures


@pytest.mark.parametrize("name", ["forward-medium", "backward-fast", "back-forth-slow",
                                  "turn360-left-medium", "turn360-right-slow",
                                  "left-right-fast", "l-curve-left-medium",
                                  "l-curve-right-fast", "s-curve-left-slow",
                                  "s-curve-right-medium"])
def test_free_space_movements(name):
    r = run(name)
    o = r.outcome
    assert o.success, o.failures
    tr = r.trace
    moving = tr["hands_on"] > 0
    # Free space: the human drives; the command follows the admittance velocity (T-28).
    err = np.abs(tr["u_cmd"][moving] - np.clip(tr["u_d"][moving], -0.3, 1.0))
    assert np.percentile(err, 95) < 0.02
    assert math.isfinite(r.real_time_factor)


def test_slip_patch_makes_odometry_drift_from_ground_truth():
    r = run("slip-patch")
    assert r.outcome.success, r.outcome.failures
    tr = r.trace
    on_patch = (tr["x"] > -2.0 - 0.2) & (tr["x"] < 0.5) & (np.abs(tr["v_true"]) > 0.1)
    off_patch = (tr["x"] < -2.5) & (np.abs(tr["v_true"]) > 0.1)
    err = np.abs(tr["v_odom"] - tr["v_true"]) + 0.243 * np.abs(tr["omega_odom"] - tr["omega_true"])
    assert on_patch.any() and off_patch.any()
    # On normal floor the encoders agree with the truth within their noise; on ice they do not.
    assert np.median(err[off_patch]) < 0.01
    assert err[on_patch].max() > 5 * np.median(err[off_patch])
