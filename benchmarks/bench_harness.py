"""Benchmark: the closed-loop harness against its floor, the bare physics engine (SPEC 14).

Run: python benchmarks/bench_harness.py [--repeat 2] [--scenarios t-junction lab-run ...]

For each case, in one process:

- harness: `SimRun` of the scenario, i.e. `walker sim` without printing: the robot's control
  loop and controller, the user, the 100 Hz F/T and odometry, the 1081-beam 40 Hz lidar and the
  safety observers, at 240 Hz physics;
- bare engine, still: the same rollator URDF in the same world, `stepSimulation` at 240 Hz for
  the same simulated time, with no lidar, no controller and none of our code (a rollator at
  rest costs the engine less than one that drives);
- bare engine, driven: the same, with the wheels given the run's own commands (set directly as
  motor targets), so the engine simulates the same motion: the physics floor of that run;
- the ratios harness / bare, the goal being 2.5 or less.

Cases are the given shipped scenarios and the forward-medium user on two 100 m maps (a hall
with pillars and a building of 5 m rooms, built by `bench_lidar.py`): the harness's cost must
not grow with the map. The best of `--repeat` runs of each is kept (the machine is shared; the
best run is the least disturbed). Timings belong here, never in test assertions.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import pybullet as p
from bench_lidar import building_map, hall_map, roomiest_pose

from walker.sim.engine import EngineConfig, SimEngine
from walker.sim.harness import RunResult, SimRun
from walker.sim.rollator import SimRollator
from walker.sim.rollator_urdf import JOINT_NAMES
from walker.sim.scenario import Scenario, find_scenario
from walker.sim.world import SimWorld
from walker.world.maps import load_map, save_map
from walker.world.plan_cycle import resolve_map

DEFAULT_SCENARIOS = ("t-junction", "lab-run", "near-wall")


def harness_time(sc: Scenario) -> tuple[float, RunResult]:
    t0 = time.perf_counter()
    result = SimRun(sc).run()
    return time.perf_counter() - t0, result


def bare_time(sc: Scenario, sim_time_s: float,
              drive: dict[str, np.ndarray] | None = None) -> float:
    """The scenario's world and rollator, stepSimulation at 240 Hz for `sim_time_s`, nothing
    else; with `drive` (a run's trace), the wheels also get that run's commands, set directly
    as motor targets whenever they change, so the engine simulates the same motion."""
    occ = load_map(resolve_map(sc.map))
    t0 = time.perf_counter()
    engine = SimEngine(EngineConfig())
    world = SimWorld(engine, occ)
    robot = SimRollator(engine, world, sc.start_pose, motorised=drive is not None)
    cid, dt, body = engine.client_id, engine.dt, robot.body_id
    names = {p.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
             for j in range(p.getNumJoints(body, physicsClientId=cid))}
    wheels = [names[JOINT_NAMES[role]] for role in ("left_wheel", "right_wheel")]
    prm = robot.params
    k, last = 0, None
    for i in range(int(round(sim_time_s / dt))):
        if drive is not None:
            t = i * dt
            while k + 1 < len(drive["t"]) and drive["t"][k + 1] <= t:
                k += 1
            cmd = (float(drive["u_cmd"][k]), float(drive["omega_cmd"][k]))
            if cmd != last:
                last = cmd
                targets = robot.kinematics.wheel_speeds(*cmd, prm.max_wheel_speed_radps)
                p.setJointMotorControlArray(body, wheels, p.VELOCITY_CONTROL,
                                            targetVelocities=list(targets),
                                            forces=[prm.motor_torque_limit_nm] * 2,
                                            physicsClientId=cid)
        p.stepSimulation(physicsClientId=cid)
    elapsed = time.perf_counter() - t0
    engine.close()
    return elapsed


def big_map_cases(folder: Path) -> list[Scenario]:
    """The forward-medium user on a 100 m hall and a 100 m building, from their roomiest
    cell."""
    base = find_scenario("forward-medium")
    cases = []
    for name, occ in (("hall-100m", hall_map()), ("building-100m", building_map())):
        path = folder / f"{name}.yaml"
        save_map(occ, path)
        pose = roomiest_pose(occ)
        cases.append(dataclasses.replace(base, name=name, map=str(path),
                                         start=(pose.x_m, pose.y_m, pose.yaw_rad),
                                         goals={}, thesis=False))
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="*", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--no-big-maps", action="store_true", help="skip the 100 m maps")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cases = [find_scenario(n) for n in args.scenarios]
        if not args.no_big_maps:
            cases += big_map_cases(Path(tmp))
        print(f"{'case':16s} {'sim s':>6s} {'harness s':>10s} {'RTF':>6s} "
              f"{'bare, still s':>14s} {'ratio':>6s} {'bare, driven s':>15s} {'ratio':>6s}")
        for sc in cases:
            wall, result = min((harness_time(sc) for _ in range(args.repeat)),
                               key=lambda run: run[0])
            sim = result.sim_time_s
            still = min(bare_time(sc, sim) for _ in range(args.repeat))
            driven = min(bare_time(sc, sim, result.trace) for _ in range(args.repeat))
            print(f"{sc.name:16s} {sim:6.1f} {wall:10.2f} {sim / wall:6.1f} {still:14.2f} "
                  f"{wall / still:6.2f} {driven:15.2f} {wall / driven:6.2f}", flush=True)


if __name__ == "__main__":
    main()
