"""Cost of one simulated lidar scan: PyBullet's rayTestBatch against the 2D wall caster (SPEC 11).

Run: ``python benchmarks/bench_lidar.py [--repeat 100] [--harness-seconds 10]``

Prints:

1. the cost of one 1081-beam `PlanarLidar.read` (link state, casting, beam model, noise) with
   `caster="bullet"` (`rayTestBatch` on the wall mesh) and `caster="walls"`
   (`walker.sim.lidar_caster.WallCaster`), the casting alone for both, and the ratios; on the
   shipped maps, a sparse 100 m hall and a dense 100 m building of 5 m rooms (the casters'
   cost follows the walls within the 20 m range, not the map's size);
2. the real-time factor of a closed-loop `SimRun` of near-wall with each caster.

Both casters are timed in the same process, interleaved, best of 5 rounds (the machine is shared;
the best round is the least disturbed). Timings are for the machine at hand: they belong here,
never in test assertions.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pybullet as p
from scipy.ndimage import distance_transform_edt

from walker.core.messages import Pose2D
from walker.sim.engine import SimEngine
from walker.sim.harness import SimRun
from walker.sim.lidar_caster import WallCaster
from walker.sim.rollator import SimRollator
from walker.sim.scenario import find_scenario
from walker.sim.world import RAY_MASK_WALLS, SimWorld
from walker.world.maps import OccupancyMap, load_map, shipped_map, shipped_map_names

ROUNDS = 5


def building_map(size_m: float = 100.0, room_m: float = 5.0, res: float = 0.05) -> OccupancyMap:
    """A square building of `room_m` rooms: 0.1 m walls, a 1 m door in the middle of every
    wall between two rooms (so beams run far down the lines of doors)."""
    n = int(round(size_m / res))
    occ = np.zeros((n, n), dtype=bool)
    step, wall, door = int(round(room_m / res)), 2, int(round(1.0 / res))
    for k in range(0, n + 1, step):
        k0 = min(k, n - wall)
        occ[k0:k0 + wall, :] = True
        occ[:, k0:k0 + wall] = True
    for k in range(step, n - 1, step):  # doors through the inner walls
        for m in range(0, n, step):
            mid = m + step // 2
            occ[k:k + wall, mid - door // 2:mid + door // 2] = False
            occ[mid - door // 2:mid + door // 2, k:k + wall] = False
    return OccupancyMap(occ, np.zeros_like(occ), res, Pose2D(-size_m / 2, -size_m / 2, 0.0))


def hall_map(size_m: float = 100.0, res: float = 0.05) -> OccupancyMap:
    """A 100 m hall with a border and a 0.4 m pillar every 10 m: as sparse as open_hall."""
    n = int(round(size_m / res))
    occ = np.zeros((n, n), dtype=bool)
    occ[:4, :] = occ[-4:, :] = occ[:, :4] = occ[:, -4:] = True
    step, side = int(round(10.0 / res)), int(round(0.4 / res))
    for i in range(step, n - step + 1, step):
        for j in range(step, n - step + 1, step):
            occ[i:i + side, j:j + side] = True
    return OccupancyMap(occ, np.zeros_like(occ), res, Pose2D(-size_m / 2, -size_m / 2, 0.0))


def roomiest_pose(occ_map: OccupancyMap) -> Pose2D:
    clearance = distance_transform_edt(occ_map.free)
    row, col = np.unravel_index(np.argmax(clearance), clearance.shape)
    x, y = occ_map.cell_to_world(row, col)
    return Pose2D(float(x), float(y), 0.4)


def scan_costs(label: str, occ_map: OccupancyMap, repeat: int) -> None:
    with SimEngine() as engine:
        world = SimWorld(engine, occ_map)
        robot = SimRollator(engine, world, roomiest_pose(occ_map),
                            rng=np.random.default_rng(0))
        engine.step(24)
        lidar, cid = robot.lidar, engine.client_id
        walls = WallCaster.from_world(world)
        origin, dirs = lidar.rays()
        rng_m = lidar.config.range_max_m
        starts, ends = np.tile(origin, (len(dirs), 1)), origin + rng_m * dirs

        def read(caster: str) -> None:
            lidar.caster = caster  # type: ignore[assignment]
            for _ in range(repeat):
                lidar.read(0.0)

        def ray_test() -> None:
            for _ in range(repeat):
                p.rayTestBatch(starts, ends, numThreads=1, collisionFilterMask=RAY_MASK_WALLS,
                               physicsClientId=cid)

        def wall_cast() -> None:
            for _ in range(repeat):
                walls.cast(origin, dirs, rng_m)

        jobs = {"read bullet": lambda: read("bullet"), "read walls": lambda: read("walls"),
                "cast bullet": ray_test, "cast walls": wall_cast}
        best = dict.fromkeys(jobs, np.inf)
        for _ in range(ROUNDS):
            for name, job in jobs.items():
                t0 = time.perf_counter()
                job()
                best[name] = min(best[name], (time.perf_counter() - t0) / repeat)
        lidar.caster = "auto"
        rects = len(world.rectangles)
    ms = {k: v * 1e3 for k, v in best.items()}
    print(f"  {label:20s} {rects:5d} rects  read: bullet {ms['read bullet']:6.3f} ms, "
          f"walls {ms['read walls']:6.3f} ms (x{ms['read bullet'] / ms['read walls']:4.1f})  "
          f"cast only: bullet {ms['cast bullet']:6.3f} ms, walls {ms['cast walls']:6.3f} ms "
          f"(x{ms['cast bullet'] / ms['cast walls']:4.1f})")


def harness_rtf(scenario: str, seconds: float, caster: str) -> tuple[float, float]:
    """Real-time factor and wall time of one `SimRun` with the lidar on `caster`."""
    sc = find_scenario(scenario).with_duration(seconds)
    run = SimRun(sc)
    chosen = False

    def on_tick(_tick) -> None:  # type: ignore[no-untyped-def]
        nonlocal chosen
        if not chosen and run.env.robot is not None:
            # The first scan (at reset) is taken with the default; every later one with this.
            run.env.robot.lidar.caster = caster  # type: ignore[assignment]
            chosen = True

    t0 = time.perf_counter()
    result = run.run(on_tick)
    wall = time.perf_counter() - t0
    return result.sim_time_s / wall, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=100, help="scans per timing")
    parser.add_argument("--harness-seconds", type=float, default=10.0,
                        help="simulated time of each closed-loop run (0 skips them)")
    parser.add_argument("--scenario", default="near-wall")
    args = parser.parse_args()
    print("one 1081-beam scan (best of 5 interleaved rounds):")
    for name in shipped_map_names():
        scan_costs(name, load_map(shipped_map(name)), args.repeat)
    scan_costs("hall 100 m, pillars", hall_map(), args.repeat)
    scan_costs("building 100 m, 5 m", building_map(), max(args.repeat // 2, 10))
    if args.harness_seconds > 0:
        print(f"closed loop, {args.scenario}, {args.harness_seconds:g} s simulated "
              f"(best of 2 interleaved runs each):")
        rtf = {"bullet": 0.0, "walls": 0.0}
        for _ in range(2):
            for caster in rtf:
                rtf[caster] = max(rtf[caster],
                                  harness_rtf(args.scenario, args.harness_seconds, caster)[0])
        print(f"  real-time factor: bullet {rtf['bullet']:.2f}, walls {rtf['walls']:.2f} "
              f"(x{rtf['walls'] / rtf['bullet']:.2f})")


if __name__ == "__main__":
    main()
