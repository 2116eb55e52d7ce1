"""Controllers compared on the same scenarios and users (SPEC 16.4, `walker sim compare`).

Every controller runs every scenario with seeds 0..N-1: the same randomised user per seed
(`walker.sim.battery.randomised`), the same sensor noise, the same physics. All runs go to one
process pool, so no controller gets a quieter machine than another.

A row aggregates one controller's runs of one scenario:

- success: runs whose outcome criteria held (`task_success`: collisions, clearance, exit,
  distance, heading, people, faults; not the i-Walk states, which a plugged controller does
  not have);
- collisions: summed; min clearance: the smallest (ground truth);
- user effort: the integral of |F| the user pushed with, N·s, mean per run;
- override time: time the command overruled a user who insists (`walker.sim.metrics`), s,
  mean per run;
- decision time: median over the runs that decided at a junction (only the i-Walk
  controller votes);
- cycle time: wall time of the controller's step, the median and the largest p99 of the runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from walker.control.loading import controller_name
from walker.core.config import WalkerConfig
from walker.errors import InputError
from walker.sim.battery import run_task
from walker.sim.battery_tasks import BatteryTask
from walker.sim.metrics import CLEARANCE_SEARCH_M
from walker.sim.parallel import run_tasks
from walker.sim.scenario import Scenario

ALL_SCENARIOS = "all scenarios"
"""The scenario name of a controller's total row."""


@dataclass(frozen=True)
class CompareRow:
    """One controller on one scenario (or on all of them), over its seeds (module doc)."""

    controller: str
    scenario: str
    runs: int
    successes: int
    collisions: int
    min_clearance_m: float
    min_clearance_beyond_search: bool
    user_effort_ns: float
    override_time_s: float
    decision_time_median_s: float | None
    cycle_ms_median: float | None
    cycle_ms_p99: float | None

    @property
    def success_rate(self) -> float:
        return self.successes / self.runs if self.runs else 0.0

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "success_rate": self.success_rate}


def aggregate(controller: str, scenario: str, runs: Sequence[dict[str, Any]]) -> CompareRow:
    """One row from the run JSONs (`RunResult.to_json()`) of one controller (module doc)."""
    search = min((r["clearance_search_m"] for r in runs), default=CLEARANCE_SEARCH_M)
    decisions = [r["decision"]["time_s"] for r in runs
                 if r["decision"] and r["decision"].get("time_s") is not None]
    medians = [r["controller_cycle_ms"]["median"] for r in runs
               if r["controller_cycle_ms"]["median"] is not None]
    p99s = [r["controller_cycle_ms"]["p99"] for r in runs
            if r["controller_cycle_ms"]["p99"] is not None]
    n = len(runs)
    return CompareRow(
        controller=controller,
        scenario=scenario,
        runs=n,
        successes=sum(bool(r["task_success"]) for r in runs),
        collisions=sum(r["collisions"] for r in runs),
        # A run with nothing within the search radius reports None: the radius bounds it.
        min_clearance_m=min((search if r["min_clearance_m"] is None else r["min_clearance_m"]
                             for r in runs), default=search),
        min_clearance_beyond_search=all(r["min_clearance_beyond_search"] for r in runs),
        user_effort_ns=sum(r["user_effort_ns"] for r in runs) / n if n else 0.0,
        override_time_s=sum(r["override_time_s"] for r in runs) / n if n else 0.0,
        decision_time_median_s=float(np.median(decisions)) if decisions else None,
        cycle_ms_median=float(np.median(medians)) if medians else None,
        cycle_ms_p99=float(max(p99s)) if p99s else None,
    )


@dataclass(frozen=True)
class Comparison:
    """Per controller (in the order given): one row per scenario, then the total row."""

    controllers: tuple[str, ...]
    rows: dict[str, tuple[CompareRow, ...]]
    totals: dict[str, CompareRow]
    seeds: int

    def to_json(self) -> dict[str, Any]:
        return {
            "seeds": self.seeds,
            "controllers": [
                {"controller": c, "rows": [r.to_json() for r in self.rows[c]],
                 "total": self.totals[c].to_json()}
                for c in self.controllers
            ],
        }


def compare(controllers: Sequence[str], scenarios: Sequence[Scenario], seeds: int, jobs: int,
            config: WalkerConfig | None = None,
            on_done: Callable[[dict[str, Any]], None] | None = None) -> Comparison:
    """Run every controller on every scenario x seed (module doc) in up to `jobs` processes."""
    config = config or WalkerConfig()
    names = tuple(controller_name(c) for c in controllers)
    if len(set(names)) != len(names):
        raise InputError(f"--controller: each controller once, got {', '.join(controllers)}")
    tasks = [BatteryTask(sc, seed, config, spec) for spec in controllers for sc in scenarios
             for seed in range(seeds)]
    runs: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for out in run_tasks(run_task, tasks, jobs):
        runs.setdefault((out["controller"], out["scenario"]), []).append(out)
        if on_done is not None:
            on_done(out)
    rows: dict[str, tuple[CompareRow, ...]] = {}
    totals: dict[str, CompareRow] = {}
    for spec, name in zip(controllers, names, strict=True):
        rows[name] = tuple(aggregate(name, sc.name, runs.get((spec, sc.name), []))
                           for sc in scenarios)
        every = [r for sc in scenarios for r in runs.get((spec, sc.name), [])]
        totals[name] = aggregate(name, ALL_SCENARIOS, every)
    return Comparison(names, rows, totals, seeds)
