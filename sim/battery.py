"""Scenario batteries: settings x scenarios x seeds with randomised users, on a backend.

Each run draws its own user from the seed (speed, force scale, torque onset, tremor and gait,
grip load and grip offsets), so a battery checks that an outcome holds for a population of
users, not for one script.

A row aggregates its runs' JSON (`walker.sim.metrics` says what each metric means): counts and
times are summed over the runs, the clearance is the smallest (with the runs' "nothing within
the search radius" flag only when every run had it), the state-switch rate is given as median
and maximum, the speed near obstacles as the maximum. People (SPEC 15): person collisions are
summed, the person clearance is the smallest (as the wall clearance), the stuck time the
longest of any run.

SPEC 16.5: the runs execute on the process pool or a Ray cluster (`walker.sim.parallel`,
`walker.sim.ray_backend`) and come back as they finish; each can be appended to a results file
at once (`walker.sim.battery_file`), which `resume` continues after a kill; a sweep
(`walker.sim.sweep`) repeats the battery per configuration setting. Rows never depend on the
finishing order: each scenario's runs are taken in seed order. `run_battery` is the simple
entry point (one setting); `battery_tasks`, `run_battery_tasks` and `summarise_settings` are
its layers, and `run_sweep` the same with a sweep.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from walker.control.loading import DEFAULT as DEFAULT_CONTROLLER
from walker.core.config import WalkerConfig
from walker.errors import InputError
from walker.sim.battery_file import BatteryFile, open_battery_file, read_runs
from walker.sim.battery_tasks import BatteryTask, TaskKey, battery_tasks
from walker.sim.harness import SimRun
from walker.sim.metrics import CLEARANCE_SEARCH_M
from walker.sim.parallel import Backend, open_backend
from walker.sim.scenario import Scenario, UserSpec
from walker.sim.sweep import parse_sweep, setting_json, setting_label, sweep_settings

logger = logging.getLogger(__name__)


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


def run_task(task: BatteryTask) -> dict[str, Any]:
    """One run of a battery: the `RunResult.to_json()` of its scenario with the seed's user."""
    result = SimRun(randomised(task.scenario, task.seed), task.config, seed=task.seed,
                    controller=task.controller).run()
    return result.to_json()


def run_battery_tasks(
    tasks: Sequence[BatteryTask],
    jobs: int,
    *,
    backend: str = "process",
    address: str | None = None,
    results: BatteryFile | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[Backend], None] | None = None,
) -> dict[TaskKey, dict[str, Any]]:
    """Run the tasks not yet in `results` on `backend`; every task's run JSON, by key.

    Args:
        tasks: from `battery_tasks`.
        jobs: processes, or CPUs of a local Ray cluster (`walker.sim.parallel`).
        backend, address: `walker.sim.parallel.open_backend`.
        results: a results file (`walker.sim.battery_file.open_battery_file`): the runs it
            holds are not run again, and each new run is appended the moment it finishes.
            The runs returned are then read back from the file, old and new.
        on_done: called with each new run's JSON as it finishes (any order).
        on_start: called with the entered backend (its `workers`) before the first run.

    A run missing from the result means the battery was interrupted (the exception
    propagates) or the task was not given.
    """
    done = dict(results.runs) if results is not None else {}
    todo = [task for task in tasks if task.key not in done]
    backend_runner = open_backend(backend, jobs, max(1, len(todo)), address)
    if todo:  # a finished file needs no cluster
        with backend_runner as runner:
            if on_start is not None:
                on_start(runner)
            for index, run in runner.run_unordered(run_task, todo):
                key = todo[index].key
                if results is not None:
                    results.append(key, run)
                done[key] = run
                if on_done is not None:
                    on_done(run)
    if results is not None:
        return read_runs(results.path, tasks)  # the file is the record: report what it holds
    return done


@dataclass(frozen=True)
class SettingRows:
    """A sweep setting's rows: one per scenario, in the battery's scenario order."""

    setting: tuple[tuple[str, Any], ...]
    label: str
    rows: tuple[BatteryRow, ...]

    def to_json(self) -> dict[str, Any]:
        return {"setting": setting_json(self.setting), "label": self.label,
                "scenarios": [row.to_json() for row in self.rows]}


def summarise_settings(tasks: Sequence[BatteryTask],
                       runs: dict[TaskKey, dict[str, Any]]) -> list[SettingRows]:
    """Rows per setting, in the tasks' order of settings and scenarios; each row from its
    scenario's runs in seed order, whatever order they finished in. Tasks without a run
    (an interrupted battery) are left out of their row."""
    grouped: dict[tuple[tuple[str, Any], ...], dict[str, list[BatteryTask]]] = {}
    for task in tasks:
        grouped.setdefault(task.setting, {}).setdefault(task.scenario.name, []).append(task)
    out = []
    for setting, by_scenario in grouped.items():
        rows = []
        for name, scenario_tasks in by_scenario.items():
            ordered = sorted(scenario_tasks, key=lambda t: t.seed)
            rows.append(summarise(name, [runs[t.key] for t in ordered if t.key in runs]))
        out.append(SettingRows(setting, setting_label(setting), tuple(rows)))
    return out


def run_sweep(
    scenarios: Sequence[Scenario],
    seeds: int,
    jobs: int,
    config: WalkerConfig | None = None,
    sweep: Sequence[str] = (),
    *,
    controller: str = DEFAULT_CONTROLLER,
    duration_s: float | None = None,
    backend: str = "process",
    address: str | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    on_done: Callable[[dict[str, Any]], None] | None = None,
) -> list[SettingRows]:
    """`run_battery` for every setting of `sweep` (`--sweep` options, `walker.sim.sweep`);
    rows per setting. Everything is validated before the first run."""
    settings = sweep_settings(parse_sweep(sweep), config or WalkerConfig())
    tasks = battery_tasks(scenarios, seeds, settings, controller=controller,
                          duration_s=duration_s)
    if out is None:
        if resume:
            raise InputError("resume needs a results file (--out)")
        runs = run_battery_tasks(tasks, jobs, backend=backend, address=address,
                                 on_done=on_done)
        return summarise_settings(tasks, runs)
    with open_battery_file(out, tasks, resume) as results:
        if results.dropped_bytes:
            logger.warning("%s: %s", results.path, cut_line_note(results.dropped_bytes))
        runs = run_battery_tasks(tasks, jobs, backend=backend, address=address,
                                 results=results, on_done=on_done)
    return summarise_settings(tasks, runs)


def cut_line_note(dropped_bytes: int) -> str:
    """What a repaired results file is told (`walker.sim.battery_file.repair_cut_tail`)."""
    return (f"its last line was cut off (killed in the middle of writing it): dropped its "
            f"{dropped_bytes} bytes; that run is run again")


def run_battery(
    scenarios: Sequence[Scenario],
    seeds: int,
    jobs: int,
    config: WalkerConfig | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
    *,
    controller: str = DEFAULT_CONTROLLER,
    duration_s: float | None = None,
    backend: str = "process",
    address: str | None = None,
    out: str | Path | None = None,
    resume: bool = False,
) -> list[BatteryRow]:
    """Run every scenario with seeds 0..seeds-1 on `backend` (`jobs` processes by default,
    capped at the runs and the CPUs); one row per scenario, in the order given.

    `controller`: a built-in name or `package.module:Class` (SPEC 16); `duration_s`
    overrides every scenario's duration; `out`/`resume`: a results file (`run_sweep`).
    `on_done` gets each run's JSON as it finishes, in finishing order.
    """
    per_setting = run_sweep(scenarios, seeds, jobs, config, controller=controller,
                            duration_s=duration_s, backend=backend, address=address, out=out,
                            resume=resume, on_done=on_done)
    return list(per_setting[0].rows) if per_setting else []
