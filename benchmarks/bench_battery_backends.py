"""Benchmark: a battery on the process pool against the same battery on a local Ray cluster
(SPEC 16.5).

Run: python benchmarks/bench_battery_backends.py [--jobs 2] [--seeds 4] [--duration 4]
     [--repeat 2] [--scenarios wall-diagonal near-wall t-junction]

The same tasks (scenarios x seeds, 12 runs by default, each `--duration` s of simulated time)
run, in this one process:

- process: `run_battery_tasks` on the process pool of `--jobs` workers (forked, so they start
  with walker imported);
- ray, cold: the first battery on a fresh local cluster of `--jobs` CPUs, from the first
  submission to the last result: Ray starts its workers, and each imports walker;
- ray, warm: the same battery again on that cluster (a long-lived cluster, or `--address`);
- ray, end to end: the cold battery with the cluster's start and shutdown, what
  `walker sim battery --backend ray` costs without `--address`.

Printed as runs per minute and as the ratio Ray / process (the goal for a warm cluster is
0.90 or more). The pool and the warm Ray battery take turns, `--repeat` times each, with the
cluster up throughout (its idle processes weigh on both); the best and the median of each are
printed: the machine is shared, the best run is the least disturbed and the median the
typical one. The runs of both backends are
checked to be the same, apart from their wall-clock fields. Timings belong here, never in test
assertions.
"""

from __future__ import annotations

import argparse
import statistics
import time

from walker.core.config import WalkerConfig
from walker.sim.battery import battery_tasks, run_battery_tasks, run_task
from walker.sim.ray_backend import RayBackend
from walker.sim.scenario import find_scenario
from walker.sim.sweep import Setting

WALL_CLOCK_FIELDS = ("wall_time_s", "real_time_factor", "controller_cycle_ms")


def timed(fn) -> tuple[float, dict]:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def same_runs(a: dict, b: dict) -> bool:
    def strip(run: dict) -> dict:
        return {k: v for k, v in run.items() if k not in WALL_CLOCK_FIELDS}
    return a.keys() == b.keys() and all(strip(a[k]) == strip(b[k]) for k in a)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["wall-diagonal", "near-wall",
                                                        "t-junction"])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    tasks = battery_tasks([find_scenario(n) for n in args.scenarios], args.seeds,
                          [Setting((), WalkerConfig())], duration_s=args.duration)
    n = len(tasks)

    def on_ray(backend: RayBackend) -> dict:
        return {tasks[i].key: run for i, run in backend.run_unordered(run_task, tasks)}

    pool_times, warm_times = [], []
    t0 = time.perf_counter()
    with RayBackend(args.jobs, n) as backend:
        init_s = time.perf_counter() - t0
        cold_s, ray_runs = timed(lambda: on_ray(backend))
        for _ in range(args.repeat):
            wall, pool_runs = timed(lambda: run_battery_tasks(tasks, args.jobs))
            pool_times.append(wall)
            warm_times.append(timed(lambda: on_ray(backend))[0])
        t_shutdown = time.perf_counter()
    shutdown_s = time.perf_counter() - t_shutdown
    end_to_end_s = init_s + cold_s + shutdown_s

    print(f"{n} runs of {args.duration:g} s simulated ({', '.join(args.scenarios)} x "
          f"{args.seeds} seeds), {args.jobs} workers; ray init {init_s:.1f} s, "
          f"shutdown {shutdown_s:.1f} s")
    print(f"{'backend':24s} {'wall (s)':>9s} {'runs/min':>9s} {'/ process':>10s}")
    for pick, of in (("best", min), ("median", statistics.median)):
        pool_rate = n / (of(pool_times) / 60)
        rows = [(f"process ({pick})", of(pool_times)), (f"ray, warm ({pick})", of(warm_times))]
        if pick == "best":
            rows += [("ray, cold", cold_s), ("ray, end to end", end_to_end_s)]
        for name, wall in rows:
            rate = n / (wall / 60)
            print(f"{name:24s} {wall:9.2f} {rate:9.1f} {rate / pool_rate:10.2f}")
    print("same runs on both backends (wall-clock fields aside):", same_runs(pool_runs, ray_runs))


if __name__ == "__main__":
    main()
