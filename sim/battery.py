"""Scenario batteries: scenarios x seeds with randomised users, in parallel processes.

Each run draws its own user from the seed (speed, force scale, torque onset, tremor and gait,
grip load and grip offsets), so a battery checks that an outcome holds for a population of
users, not for one script.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from walker.config import WalkerConfig
from walker.sim.harness import SimRun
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
    """One scenario's summary over its seeds."""

    scenario: str
    runs: int
    successes: int
    collisions: int
    min_clearance_m: float
    decision_time_median_s: float | None
    decision_time_p90_s: float | None
    real_time_factor: float
    failures: tuple[tuple[int, str], ...]

    @property
    def success_rate(self) -> float:
        return self.successes / self.runs if self.runs else 0.0

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["success_rate"] = self.success_rate
        d["failures"] = [{"seed": s, "why": w} for s, w in self.failures]
        if not math.isfinite(self.min_clearance_m):
            d["min_clearance_m"] = None
        return d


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
    """Run every scenario with seeds 0..seeds-1 in `jobs` processes; one row per scenario."""
    config = config or WalkerConfig()
    tasks = [(sc, seed, config) for sc in scenarios for seed in range(seeds)]
    results: dict[str, list[dict[str, Any]]] = {sc.name: [] for sc in scenarios}
    if jobs <= 1:
        outputs = map(_run_one, tasks)
        for out in outputs:
            results[out["scenario"]].append(out)
            if on_done:
                on_done(out)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for out in pool.map(_run_one, tasks):
                results[out["scenario"]].append(out)
                if on_done:
                    on_done(out)
    rows = []
    for sc in scenarios:
        outs = results[sc.name]
        times = [o["decision"]["time_s"] for o in outs if o["decision"]]
        clear = [o["min_clearance_m"] for o in outs if o["min_clearance_m"] is not None]
        rows.append(BatteryRow(
            scenario=sc.name,
            runs=len(outs),
            successes=sum(o["success"] for o in outs),
            collisions=sum(o["collisions"] for o in outs),
            min_clearance_m=min(clear) if clear else math.inf,
            decision_time_median_s=float(np.median(times)) if times else None,
            decision_time_p90_s=float(np.percentile(times, 90)) if times else None,
            real_time_factor=float(np.median([o["real_time_factor"] for o in outs])),
            failures=tuple((o["seed"], "; ".join(o["failures"])) for o in outs if not o["success"]),
        ))
    return rows



