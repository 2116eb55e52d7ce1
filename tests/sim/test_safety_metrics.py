"""Safety metrics (`walker.sim.metrics`): each function on hand-computed arrays, the battery's
aggregation, the tables, and real PyBullet runs whose JSON must carry every key, strictly."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from rich.console import Console

from walker.cli.sim_cmd import battery_tables, live_table, summary_table
from walker.sim import metrics as m
from walker.sim.battery import summarise
from walker.sim.env import CLEARANCE_FIELDS, CLEARANCE_HZ
from walker.sim.harness import TRACE_FIELDS, SimRun
from walker.sim.scenario import find_scenario

SAFETY_KEYS = {
    "collisions", "min_clearance_m", "min_clearance_beyond_search", "clearance_search_m",
    "near_misses", "near_miss_time_s", "shield_interventions", "shield_time_s",
    "shield_reasons", "blind_time_s", "state_switches", "state_switches_per_min",
    "override_time_s", "max_speed_near_obstacle_mps", "near_obstacle_time_s",
}
BATTERY_SAFETY_KEYS = {
    "collisions", "min_clearance_m", "min_clearance_beyond_search", "clearance_search_m",
    "near_misses", "shield_interventions", "blind_time_s", "state_switches_per_min_median",
    "state_switches_per_min_max", "override_time_s", "max_speed_near_obstacle_mps",
}


def strict(d):
    """Round trip through strict JSON (raises on NaN or infinity)."""
    return json.loads(json.dumps(d, allow_nan=False))


# -- the pure functions -------------------------------------------------------------------------

def test_sample_periods_last_sample_gets_the_nominal_period():
    assert m.sample_periods([0.0, 0.1, 0.3], 0.05) == pytest.approx([0.1, 0.2, 0.05])
    assert m.sample_periods([], 0.05).size == 0


def test_time_where_sums_the_periods_of_the_true_samples():
    t = [0.0, 0.01, 0.02, 0.04, 0.05]
    assert m.time_where(t, [True, False, True, True, True], 0.01) == pytest.approx(
        0.01 + 0.02 + 0.01 + 0.01)
    assert m.time_where(t, [False] * 5, 0.01) == 0.0
    assert m.time_where([], [], 0.01) == 0.0


@pytest.mark.parametrize("mask, edges", [
    ([False, True, True, False, True], 2),
    ([True, False, True], 2),  # starting inside an episode counts it
    ([True, True, True], 1),
    ([False, False], 0),
    ([], 0),
])
def test_rising_edges(mask, edges):
    assert m.rising_edges(mask) == edges


def test_episodes_below_end_at_the_threshold_and_ignore_inf():
    clearance = [0.3, 0.1, 0.12, 0.2, 0.14, 0.15, 0.1, math.inf]
    # below: F T T F T F T F -> three starts; exactly 0.15 ends an episode
    assert m.episodes_below(clearance, 0.15) == 3
    assert m.episodes_below([math.inf, math.inf], 0.15) == 0


def test_from_first():
    assert m.from_first([False, False, True, False, True]).tolist() == [
        False, False, True, True, True]
    assert m.from_first([False, False]).tolist() == [False, False]


def test_changes_counts_state_switches():
    assert m.changes([0, 0, 1, 1, 3, 0]) == 3
    assert m.changes([2]) == 0 and m.changes([]) == 0


def test_per_minute():
    assert m.per_minute(3, 30.0) == pytest.approx(6.0)
    assert m.per_minute(3, 0.0) == 0.0


@pytest.mark.parametrize("tau, w_cmd, w_d, expected", [
    (7.0, -0.1, 0.5, True),    # turns the other way
    (7.0, 0.2, 0.5, True),     # 0.2 < 0.5 * 0.5: much less than asked
    (7.0, 0.3, 0.5, False),    # follows well enough
    (-7.0, -0.3, -0.5, False),  # same, twisting right
    (-7.0, 0.1, -0.5, True),   # twisting right, the command turns left
    (-7.0, -0.2, -0.5, True),
    (6.0, -1.0, 0.5, False),   # 6 < 0.8 * 8: not insisting
    (6.4, 0.0, 0.5, True),     # exactly at the torque threshold counts
    (7.0, 0.0, 0.0, False),    # nothing asked, nothing overruled
])
def test_override_rule(tau, w_cmd, w_d, expected):
    assert m.overridden([tau], [w_cmd], [w_d], max_torque_nm=8.0).tolist() == [expected]


def test_override_needs_a_torque_even_with_a_zero_reference():
    assert m.overridden([0.0, 0.5], [0.0, -0.1], [0.3, 0.3], max_torque_nm=0.0).tolist() == [
        False, True]


def test_max_where():
    assert m.max_where([0.1, 0.4, 0.3], [True, False, True]) == pytest.approx(0.3)
    assert m.max_where([0.1, 0.4], [False, False]) == 0.0


def test_time_by_label_skips_excluded_and_unknown_labels():
    t = [0.0, 0.01, 0.02, 0.03, 0.04]
    got = m.time_by_label(t, [0, 1, 1, 2, -1], ("clear", "stop", "limited"), 0.01,
                          exclude=("clear",))
    assert list(got) == ["stop", "limited"]
    assert got["stop"] == pytest.approx(0.02) and got["limited"] == pytest.approx(0.01)


def test_strict_clearance():
    assert m.strict_clearance(math.inf, 1.0) == (1.0, True)
    assert m.strict_clearance(0.3, 1.0) == (0.3, False)


def synthetic_trace(n=12):
    """12 control ticks at 0.01 s and 6 clearance samples at 0.02 s, hand-built."""
    t = np.arange(n) * 0.01
    return {
        "t": t,
        "state": np.array([3, 0, 0, 3, 3, 3, 0, 0, 1, 1, 1, 1], float),
        "planned": np.array([0, 0, 1, 0, 1, 0, 1, 0, 1, 0, 1, 0], float),
        "blind": np.array([1, 1, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0], float),
        "shield": np.array([0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 1], float),
        # reasons: 0 clear, 1 limited, 2 stop, 3 turn_only
        "shield_reason": np.array([0, 1, 2, 0, 0, 3, 0, 0, 0, 2, 2, 2], float),
        "user_torque": np.array([0, 0, 7, 7, 7, 7, -7, -7, 0, 0, 0, 0], float),
        "omega_cmd": np.array([0, 0, -0.1, 0.4, 0.2, 0.0, -0.4, 0.1, 0, 0, 0, 0]),
        "omega_d": np.array([0, 0, 0.5, 0.5, 0.5, 0.5, -0.5, -0.5, 0, 0, 0, 0]),
    }, {
        "t": np.arange(6) * 0.02,
        "clearance_m": np.array([0.6, 0.4, 0.12, 0.2, 0.1, math.inf]),
        "v_true": np.array([0.9, -0.3, 0.2, 0.1, 0.05, 0.8]),
    }


def test_safety_metrics_on_a_synthetic_run():
    trace, clearance = synthetic_trace()
    s = m.safety_metrics(trace, clearance, collisions=2, max_torque_nm=8.0,
                         shield_reasons=("clear", "limited", "stop", "turn_only"),
                         control_period_s=0.01, clearance_period_s=0.02)
    d = strict(s.to_json())
    assert set(d) == SAFETY_KEYS
    assert d["collisions"] == 2
    assert d["min_clearance_m"] == pytest.approx(0.1) and not d["min_clearance_beyond_search"]
    assert d["near_misses"] == 2 and d["near_miss_time_s"] == pytest.approx(0.04)
    assert d["shield_interventions"] == 3 and d["shield_time_s"] == pytest.approx(0.06)
    assert d["shield_reasons"] == pytest.approx({"limited": 0.01, "stop": 0.04, "turn_only": 0.01})
    # blind at ticks 0, 1, 5, 6; the first plan is tick 2, so only 5 and 6 count
    assert d["blind_time_s"] == pytest.approx(0.02)
    # the 3 -> 0 at tick 1 comes before the first plan (tick 2): placeholder, not counted
    assert d["state_switches"] == 3
    assert d["state_switches_per_min"] == pytest.approx(3 / 0.10 * 60)
    # ticks 2 (other way), 4 (0.2 < 0.25), 5 (0), 7 (right twist, left command): 0.04 s
    assert d["override_time_s"] == pytest.approx(0.04)
    assert d["max_speed_near_obstacle_mps"] == pytest.approx(0.3)
    assert d["near_obstacle_time_s"] == pytest.approx(0.08)


def test_nothing_in_reach_and_an_empty_run_stay_strict_json():
    trace, clearance = synthetic_trace()
    clearance = dict(clearance, clearance_m=np.full(6, math.inf))
    s = m.safety_metrics(trace, clearance, collisions=0, max_torque_nm=8.0,
                         shield_reasons=("clear", "limited", "stop", "turn_only"),
                         control_period_s=0.01, clearance_period_s=0.02)
    d = strict(s.to_json())
    assert d["min_clearance_m"] == 1.0 and d["min_clearance_beyond_search"] is True
    assert d["clearance_search_m"] == 1.0
    assert d["near_misses"] == 0 and d["max_speed_near_obstacle_mps"] == 0.0
    empty = m.safety_metrics({k: np.empty(0) for k in trace}, {k: np.empty(0) for k in clearance},
                             collisions=0, max_torque_nm=8.0, shield_reasons=("clear",),
                             control_period_s=0.01, clearance_period_s=0.02)
    d = strict(empty.to_json())
    assert d["min_clearance_beyond_search"] and d["state_switches_per_min"] == 0.0


# -- battery aggregation and tables --------------------------------------------------------------

def run_json(**over):
    base = {
        "scenario": "x", "seed": 0, "success": True, "real_time_factor": 8.0, "failures": [],
        "decision": None, "collisions": 0, "min_clearance_m": 1.0,
        "min_clearance_beyond_search": True, "clearance_search_m": 1.0, "near_misses": 0,
        "near_miss_time_s": 0.0, "shield_interventions": 0, "shield_time_s": 0.0,
        "shield_reasons": {}, "blind_time_s": 0.0, "state_switches": 0,
        "state_switches_per_min": 0.0, "override_time_s": 0.0,
        "max_speed_near_obstacle_mps": 0.0, "near_obstacle_time_s": 0.0,
    }
    return {**base, **over}


def test_battery_row_aggregates_the_safety_metrics():
    outs = [
        run_json(seed=0, collisions=1, near_misses=2, shield_interventions=3, blind_time_s=0.5,
                 state_switches_per_min=4.0, override_time_s=1.0,
                 max_speed_near_obstacle_mps=0.2, decision={"time_s": 1.0}),
        run_json(seed=1, min_clearance_m=0.3, min_clearance_beyond_search=False, near_misses=1,
                 shield_interventions=1, blind_time_s=0.25, state_switches_per_min=10.0,
                 override_time_s=0.5, max_speed_near_obstacle_mps=0.4, success=False,
                 failures=["a", "b"], real_time_factor=None),
        run_json(seed=2, state_switches_per_min=6.0),
    ]
    row = summarise("x", outs)
    d = strict(row.to_json())
    assert BATTERY_SAFETY_KEYS <= set(d)
    assert d["runs"] == 3 and d["successes"] == 2
    assert d["collisions"] == 1 and d["near_misses"] == 3 and d["shield_interventions"] == 4
    assert d["blind_time_s"] == pytest.approx(0.75) and d["override_time_s"] == pytest.approx(1.5)
    assert d["min_clearance_m"] == pytest.approx(0.3) and not d["min_clearance_beyond_search"]
    assert d["state_switches_per_min_median"] == 6.0 and d["state_switches_per_min_max"] == 10.0
    assert d["max_speed_near_obstacle_mps"] == pytest.approx(0.4)
    assert d["real_time_factor"] == 8.0 and d["decision_time_median_s"] == 1.0
    assert d["failures"] == [{"seed": 1, "why": "a; b"}]


def test_battery_clearance_beyond_search_only_when_every_run_is():
    row = summarise("x", [run_json(), run_json(seed=1)])
    d = strict(row.to_json())
    assert d["min_clearance_m"] == 1.0 and d["min_clearance_beyond_search"] is True
    text = render(*battery_tables([row], "battery"))
    assert "nothing within 1 m" in text and "None" not in text


def render(*tables, width=120):
    console = Console(record=True, width=width)
    for table in tables:
        console.print(table)
    return console.export_text()


def test_battery_tables_keep_scenario_names_whole_at_80_columns():
    row = summarise("wall-diagonal-torque", [run_json(min_clearance_m=0.123,
                                                      min_clearance_beyond_search=False,
                                                      state_switches_per_min=12.25)])
    text = render(*battery_tables([row], "battery"), width=80)
    assert "wall-diagonal-torque" in text and "0.123" in text and "12.2/12.2" in text


# -- real runs ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def near_wall():
    """The user pushes into a wall for 12 s (torque from 9 s); one live tick kept for tables."""
    sc = find_scenario("near-wall").with_duration(12.0)
    sc = dataclasses.replace(sc, success=dataclasses.replace(sc.success, min_clearance_m=0.5))
    ticks = []

    def keep(tick):
        if not ticks or (tick.t_s > 11.0 and len(ticks) < 2):
            ticks.append(tick)

    return SimRun(sc, seed=0).run(keep), ticks


def test_near_wall_json_has_every_metric_strictly(near_wall):
    result, _ = near_wall
    d = strict(result.to_json())
    assert SAFETY_KEYS <= set(d)
    assert d["collisions"] == 0
    # A user pushing into a wall must be stopped by the shield.
    assert d["shield_interventions"] >= 1 and d["shield_time_s"] > 0
    assert sum(v for k, v in d["shield_reasons"].items() if k != "off") == pytest.approx(
        d["shield_time_s"])
    # The start is blind only until the first scan is planned on; the lidar sees fine here.
    assert d["blind_time_s"] == 0.0
    tr = result.trace
    first = int(np.argmax(tr["planned"] > 0))
    assert first > 0  # hands off until the grip: no planning, a placeholder state
    assert d["state_switches"] == m.changes(tr["state"][first:])
    assert d["state_switches_per_min"] == pytest.approx(
        60 * d["state_switches"] / (tr["t"][-1] - tr["t"][first] + 0.01))
    assert not d["min_clearance_beyond_search"] and d["min_clearance_m"] < 0.5
    assert d["near_obstacle_time_s"] > 0 and d["max_speed_near_obstacle_mps"] < 0.1
    assert (d["near_misses"] > 0) == (d["near_miss_time_s"] > 0)
    assert any(f.startswith("min clearance ") and f.endswith(" m < 0.5 m")
               for f in d["failures"])


def test_near_wall_traces(near_wall):
    result, _ = near_wall
    assert set(result.trace) == set(TRACE_FIELDS)
    assert {"blind", "shield", "shield_reason", "planned"} <= set(result.trace)
    c = result.clearance
    assert set(c) == set(CLEARANCE_FIELDS)
    assert len(c["t"]) == pytest.approx((12.0 - 0.3) * CLEARANCE_HZ, abs=2)
    assert np.all(np.diff(c["t"]) > 0)


def test_tables_show_the_safety_metrics(near_wall):
    result, ticks = near_wall
    text = render(summary_table(strict(result.to_json())))
    for needle in ("near misses", "shield reasons", "blind time", "state switches",
                   "user overridden", "max speed near obstacle", "min clearance"):
        assert needle in text
    live = render(live_table(ticks[-1]))
    assert "shield" in live and "clearance" in live and "true 0." in live
    assert "BLIND" not in live
    blind_tick = dataclasses.replace(ticks[-1], record=dataclasses.replace(ticks[-1].record,
                                                                           blind=True))
    assert "BLIND" in render(live_table(blind_tick))


def test_nothing_within_reach_is_not_a_bare_null():
    d = strict(SimRun(find_scenario("forward-slow").with_duration(1.5), seed=0).run().to_json())
    assert d["min_clearance_m"] == 1.0 and d["min_clearance_beyond_search"] is True
    assert d["clearance_search_m"] == 1.0
    assert "nothing within 1 m" in render(summary_table(d))
