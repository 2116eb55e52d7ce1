"""Benchmark: closed-loop real-time factor of a scenario, and the harness's overhead over the
bare engine (the same stepSimulation calls and 1081-ray batches, with none of our code).

Run: python benchmarks/bench_harness.py [--scenario t-junction] [--repeat 3]

Both are measured in the same process, one after the other, and the best of `--repeat`
runs of each is kept (the machine is shared; the best run is the least disturbed).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pybullet as p

from walker.sim.engine import EngineConfig, SimEngine
from walker.sim.harness import SimRun
from walker.sim.rollator import SimRollator
from walker.sim.scenario import find_scenario
from walker.sim.world import SimWorld
from walker.world.maps import load_map
from walker.world.plan_cycle import resolve_map


def harness_time(name: str) -> tuple[float, float]:
    sc = find_scenario(name)
    t0 = time.perf_counter()
    result = SimRun(sc).run()
    return time.perf_counter() - t0, result.sim_time_s


def bare_time(name: str, sim_time_s: float) -> float:
    """stepSimulation at 240 Hz and one 1081-ray batch per 6 steps (40 Hz), nothing else."""
    sc = find_scenario(name)
    occ = load_map(resolve_map(sc.map))
    n = int(round(sim_time_s * 240))
    t0 = time.perf_counter()
    engine = SimEngine(EngineConfig())
    world = SimWorld(engine, occ)
    robot = SimRollator(engine, world, sc.start_pose)
    cid = engine.client_id
    lidar = robot.lidar_pose()
    ang = -2.356194490192345 + 0.004363323129985824 * np.arange(1081) + lidar.yaw_rad
    z = 0.3
    starts = [(lidar.x_m, lidar.y_m, z)] * 1081
    ends = [(lidar.x_m + 20 * np.cos(a), lidar.y_m + 20 * np.sin(a), z) for a in ang]
    for k in range(n):
        p.stepSimulation(physicsClientId=cid)
        if k % 6 == 0:
            p.rayTestBatch(starts, ends, numThreads=1, physicsClientId=cid)
    elapsed = time.perf_counter() - t0
    engine.close()
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default="t-junction")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    runs = [harness_time(args.scenario) for _ in range(args.repeat)]
    wall, sim = min(runs)
    bare = min(bare_time(args.scenario, sim) for _ in range(args.repeat))
    print(f"scenario {args.scenario}: {sim:.1f} s simulated")
    print(f"harness (closed loop, full lidar): {wall:.2f} s wall, "
          f"real-time factor {sim / wall:.1f}")
    print(f"bare engine (same steps and ray batches): {bare:.2f} s wall, "
          f"real-time factor {sim / bare:.1f}")
    print(f"harness / bare engine time: {wall / bare:.2f} "
          f"(overhead {100 * (wall / bare - 1):.0f} %)")


if __name__ == "__main__":
    main()
