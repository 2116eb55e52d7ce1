"""Scenario batteries: scenarios x seeds with randomised users, in parallel processes.

Each run draws its own user from the seed (speed, force scale, torque onset, tremor and gait,
grip load and grip offsets), so a battery checks that an outcome holds for a population of
users, not for one script.

A row aggregates its runs' JSON (`walker.sim.metrics` says what each metric means): counts and
times are summed over the runs, the clearance is the smallest (with the runs' "nothing within
the search radius" flag only when every run had it), the state-switch rate is given as median
and maximum, the speed near obstacles as the maximum. People (SPEC 15): person collisions are
summed, the person clearance is the smallest (as the wall clearance), the stuck time the
longest of any run.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from walker.core.config import WalkerConfig
from walker.sim.harness import SimRun
from walker.sim.metrics import CLEARANCE_SEARCH_M
from walker.sim.parallel import run_tasks
from walker.sim.scenario import Scenario, UserSpec


def randomise_user(user: UserSpec, rng: np.random.Generator) -> UserSpec:
    """A plausible variation of a user: +-20 % speed/force, torque onset +-0.3 s, noise."""
    scale = float(rng.uniform(0.85, 1.15))
    shift = float(rng.uniform(-0.3, 0.3))
    script = tuple(
        dataclasses.replace(
            seg,
            force_n=seg.force_n * scale,
            torque_nm=seg.torque_nm * scale,
            # Torque-only segments (the turns) start a little earlier or later.
            start_s=max(0.0, seg.start_s + shift) if seg.force_n == 0 else seg.start_s,
            end_s=max(0.0, seg.start_s + shift) + (seg.end_s - seg.start_s)
            if seg.force_n == 0 else seg.end_s,
        )
        for seg in user.script
    )
    return dataclasses.replace(
        user,
        script=script,
        speed_mps=user.speed_mps * float(rng.uniform(0.8, 1.2)),
        turn_after_s=user.turn_after_s + max(0.0, shift),
        heading_gain_nm_per_rad=user.heading_gain_nm_per_rad * float(rng.uniform(0.8, 1.2)),
        tremor_n=user.tremor_n * float(rng.uniform(0.5, 2.0)),
        gait_ripple_n=user.gait_ripple_n * float(rng.uniform(0.5, 1.5)),
        gait_hz=user.gait_hz * float(rng.uniform(0.8, 1.2)),
        grip_n=float(rng.uniform(6.0, 10.0)),
        grip_offset_n=user.grip_offset_n * float(rng.uniform(0.5, 2.0)),
    )


def randomised(scenario: Scenario, seed: int) -> Scenario:
    """The scenario with a user drawn from `seed` (seed 0 keeps the scripted user)."""
    if seed == 0:
        return scenario
    rng = np.random.default_rng([seed, 7919])
    return dataclasses.replace(scenario, user=randomise_user(scenario.user, rng))


@dataclass(frozen=True)
class BatteryRow:
    """One scenario's summary over its seeds (module doc); every field is finite or None."""

    scenario: str
    runs: int
    successes: int
    collisions: int
    min_clearance_m: float
    decision_time_median_s: float | None
    decision_time_p90_s: float | None
    real_time_factor: float | None
    failures: tuple[tuple[int, str], ...]
    min_clearance_beyond_search: bool = False
    clearance_search_m: float = CLEARANCE_SEARCH_M
    near_misses: int = 0
    shield_interventions: int = 0
    blind_time_s: float = 0.0
    state_switches_per_min_median: float = 0.0
    state_switches_per_min_max: float = 0.0
    override_time_s: float = 0.0
    max_speed_near_obstacle_mps: float = 0.0
    gate_stops: int = 0
    """Times a loop gate (stale F/T or lidar, hands off while moving) stopped the robot."""
    people: int = 0
    """People in the scene (the most of any run)."""
    person_collisions: int = 0
    min_person_clearance_m: float = CLEARANCE_SEARCH_M
    min_person_clearance_beyond_search: bool = True
    max_stuck_s: float = 0.0

    @property
    def success_rate(self) -> float:
        return self.successes / self.runs if self.runs else 0.0

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["success_rate"] = self.success_rate
        d["failures"] = [{"seed": s, "why": w} for s, w in self.failures]
        return d


def summarise(scenario: str, outs: Sequence[dict[str, Any]]) -> BatteryRow:
    """One row from the `RunResult.to_json()` of each run of a scenario."""
    times = [o["decision"]["time_s"] for o in outs
             if o["decision"] and o["decision"].get("time_s") is not None]
    rtfs = [o["real_time_factor"] for o in outs if o["real_time_factor"] is not None]
    rates = [o["state_switches_per_min"] for o in outs]
    search = min((o["clearance_search_m"] for o in outs), default=CLEARANCE_SEARCH_M)
    return BatteryRow(
        scenario=scenario,
        runs=len(outs),
        successes=sum(o["success"] for o in outs),
        collisions=sum(o["collisions"] for o in outs),
        # A run beyond the search reports the radius, a lower bound: the min stays correct.
        min_clearance_m=min((o["min_clearance_m"] for o in outs), default=search),
        min_clearance_beyond_search=all(o["min_clearance_beyond_search"] for o in outs),
        clearance_search_m=search,
        decision_time_median_s=float(np.median(times)) if times else None,
        decision_time_p90_s=float(np.percentile(times, 90)) if times else None,
        real_time_factor=float(np.median(rtfs)) if rtfs else None,
        failures=tuple((o["seed"], "; ".join(o["failures"])) for o in outs if not o["success"]),
        near_misses=sum(o["near_misses"] for o in outs),
        shield_interventions=sum(o["shield_interventions"] for o in outs),
        blind_time_s=float(sum(o["blind_time_s"] for o in outs)),
        state_switches_per_min_median=float(np.median(rates)) if rates else 0.0,
        state_switches_per_min_max=float(max(rates, default=0.0)),
        override_time_s=float(sum(o["override_time_s"] for o in outs)),
        max_speed_near_obstacle_mps=float(
            max((o["max_speed_near_obstacle_mps"] for o in outs), default=0.0)),
        gate_stops=sum(o.get("gates", {}).get(g, 0) for o in outs
                       for g in ("ft_stale", "lidar_stale", "hands_off")),
        people=max((o.get("people", 0) for o in outs), default=0),
        person_collisions=sum(o.get("person_collisions", 0) for o in outs),
        min_person_clearance_m=min((o.get("min_person_clearance_m", search) for o in outs),
                                   default=search),
        min_person_clearance_beyond_search=all(
            o.get("min_person_clearance_beyond_search", True) for o in outs),
        max_stuck_s=float(max((o.get("max_stuck_s", 0.0) for o in outs), default=0.0)),
    )


def _run_one(args: tuple[Scenario, int, WalkerConfig]) -> dict[str, Any]:
    scenario, seed, config = args
    result = SimRun(randomised(scenario, seed), config, seed=seed).run()
    return result.to_json()


def run_battery(
    scenarios: Sequence[Scenario],
    seeds: int,
    jobs: int,
    config: WalkerConfig | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
) -> list[BatteryRow]:
    """Run every scenario with seeds 0..seeds-1 in up to `jobs` processes (capped at the runs
    and the CPUs, `sim.parallel`); one row per scenario."""
    config = config or WalkerConfig()
    tasks = [(sc, seed, config) for sc in scenarios for seed in range(seeds)]
    results: dict[str, list[dict[str, Any]]] = {sc.name: [] for sc in scenarios}
    for out in run_tasks(_run_one, tasks, jobs):
        results[out["scenario"]].append(out)
        if on_done:
            on_done(out)
    return [summarise(sc.name, results[sc.name]) for sc in scenarios]
