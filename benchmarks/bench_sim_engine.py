"""Cost of the physics layer (SPEC 10-11): engine steps, lidar rays, wall shapes, solver iterations.

Run: ``python benchmarks/bench_sim_engine.py [--seconds 20] [--map t_junction]``

Prints, for the rollator driving a constant command in a shipped map:

1. real-time factors (simulated / wall-clock time) of the bare 240 Hz engine, of the engine with
   the 40 Hz 1081-beam lidar, and with every sensor (F/T and odometry at 100 Hz as well);
2. the cost of one 1081-ray scan against mesh and box walls for 1, 2 and "Bullet decides"
   threads;
3. per-step cost and motor tracking for 10 versus 50 solver iterations.

Timings are for the machine at hand: they belong here, never in test assertions.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from walker.core.messages import Command, Pose2D
from walker.sim.engine import EngineConfig, RateTimer, SimEngine
from walker.sim.rollator import SimRollator
from walker.sim.sensors import SensorConfig
from walker.sim.world import SimWorld, WallShape
from walker.world.maps import load_map, shipped_map

START = Pose2D(-4.0, 0.0, 0.0)
COMMAND = Command(0.5, 0.05)


def _sim(occ_map, *, wall_shape: WallShape = "mesh", iterations: int | None = None,
         sensors: SensorConfig | None = None) -> tuple[SimEngine, SimRollator]:
    config = EngineConfig() if iterations is None else EngineConfig(solver_iterations=iterations)
    engine = SimEngine(config)
    world = SimWorld(engine, occ_map, wall_shape=wall_shape)
    robot = SimRollator(engine, world, START, sensors=sensors,
                        rng=np.random.default_rng(0))
    robot.apply_command(COMMAND)
    engine.step(24)  # settle on the floor
    return engine, robot


def real_time_factors(occ_map, seconds: float) -> None:
    n = int(round(seconds * 240))
    for label in ("engine only", "engine + lidar 40 Hz", "engine + all sensors"):
        engine, robot = _sim(occ_map)
        with engine:
            lidar_timer = RateTimer(40.0, engine.time_s)
            t0 = time.perf_counter()
            if label == "engine only":
                engine.step(n)
            elif label == "engine + lidar 40 Hz":
                for _ in range(n):
                    engine.step(1)
                    if lidar_timer.due(engine.time_s):
                        robot.read_scan()
            else:
                for _ in range(n):
                    engine.step(1)
                    robot.poll()
            wall = time.perf_counter() - t0
        print(f"  {label:24s} {n / 240 / wall:8.1f} x real time  "
              f"({wall / n * 1e6:6.1f} us per 1/240 s step)")


def ray_costs(occ_map, repeats: int = 200) -> None:
    for shape in ("mesh", "boxes"):
        for threads in (1, 2, 0):
            engine, robot = _sim(occ_map, wall_shape=shape,
                                 sensors=SensorConfig(lidar_threads=threads))
            with engine:
                robot.read_scan()
                t0 = time.perf_counter()
                for _ in range(repeats):
                    robot.read_scan()
                cost = (time.perf_counter() - t0) / repeats
                bodies = len(robot.world.wall_ids)
            print(f"  walls={shape:5s} ({bodies:3d} bodies) threads={threads}  "
                  f"{cost * 1e3:6.3f} ms per 1081-beam scan")


def solver_iterations(occ_map, seconds: float) -> None:
    for iterations in (10, 50):
        engine, robot = _sim(occ_map, iterations=iterations)
        with engine:
            n = int(round(seconds * 240))
            t0 = time.perf_counter()
            engine.step(n)
            cost = (time.perf_counter() - t0) / n
            truth = robot.ground_truth()
            left, right = robot.commanded_wheel_speeds
            wl, wr = truth.wheel_speeds_radps
        print(f"  iterations={iterations:2d}  {cost * 1e6:6.1f} us/step  "
              f"v={truth.v_mps:.4f} m/s (cmd {COMMAND.u_mps})  "
              f"omega={truth.omega_radps:.4f} rad/s (cmd {COMMAND.omega_radps})  "
              f"wheel error {100 * max(abs(wl / left - 1), abs(wr / right - 1)):.2f} %")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated time per run")
    parser.add_argument("--map", default="t_junction", help="shipped map name")
    args = parser.parse_args()
    occ_map = load_map(shipped_map(args.map))
    print(f"map {args.map}: {occ_map}")
    print("real-time factors:")
    real_time_factors(occ_map, args.seconds)
    print("lidar scan cost:")
    ray_costs(occ_map)
    print("solver iterations (constant command, robot in the stem):")
    solver_iterations(occ_map, min(args.seconds, 5.0))
    print(f"(one physics step is {1e6 / 240:.0f} us of simulated time)")


if __name__ == "__main__":
    main()
