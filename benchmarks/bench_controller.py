"""Benchmark: one full controller cycle (scan -> validity -> grid -> levels -> clusters ->
state/vote -> command -> motion shield -> limits) on scans cast from the shipped maps, against
the 10 ms budget of the 100 Hz loop. Every cycle gets a new scan (the planning cycle's worst
case; on the robot scans come at 40 Hz and the other 100 Hz cycles only run the shield).

The same run also times the cycle with the shield's per-cycle limit switched off
(`shield.enabled: false`) and prints the ratio.

Run: python benchmarks/bench_controller.py [--cycles N]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from walker.core.config import WalkerConfig
from walker.core.controller import Controller
from walker.core.messages import Odometry, Pose2D, Wrench
from walker.world.maps import load_map, shipped_map
from walker.world.raycast import cast_scan, lidar_pose_in_map

BUDGET_S = 0.010
CASES = {
    "t_junction": ("t_junction", Pose2D(0.5, 0.0, 0.0)),
    "open_hall": ("open_hall", Pose2D(0.0, 0.0, 0.0)),
}


def bench(name: str, pose: Pose2D, cycles: int, cfg: WalkerConfig) -> np.ndarray:
    occ = load_map(shipped_map(name))
    base = cast_scan(occ, lidar_pose_in_map(pose, cfg.grid), cfg.lidar,
                     rng=np.random.default_rng(1))
    # Distinct stamps so every step is a planning cycle, as at the lidar rate.
    scans = [dataclasses.replace(base, stamp_s=i * 0.025) for i in range(cycles)]
    c = Controller(cfg)
    rest = [Wrench(0.0)] * 40
    c.tare(rest, rest)
    grip = Wrench(0.0, (0.0, 4.0, 0.0))
    for k in range(30):
        c.step(grip, grip, None, Odometry(k * 0.01), 0.01)
    push_l = Wrench(0.0, (0.0, 4.0, 5.0))
    push_r = Wrench(0.0, (0.0, 4.0, 15.0))  # torque (15 - 5) * 0.243 = 2.43 N·m
    times = np.empty(cycles)
    for i, scan in enumerate(scans):
        t0 = time.perf_counter()
        c.step(push_l, push_r, scan, Odometry(0.3 + i * 0.01), 0.01)
        times[i] = time.perf_counter() - t0
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cycles", type=int, default=3000)
    args = parser.parse_args()
    cfg = WalkerConfig()
    off = dataclasses.replace(cfg, shield=dataclasses.replace(cfg.shield, enabled=False))
    Controller(cfg)  # build the geometry tables once, outside the timing
    print(f"{'scan':<12} {'median ms':>10} {'p99 ms':>8} {'median/budget':>14} "
          f"{'shield off ms':>14} {'on/off':>7}")
    for label, (name, pose) in CASES.items():
        t = bench(name, pose, args.cycles, cfg)
        t_off = bench(name, pose, args.cycles, off)
        med, p99 = float(np.median(t)), float(np.percentile(t, 99))
        med_off = float(np.median(t_off))
        print(f"{label:<12} {med * 1e3:>10.3f} {p99 * 1e3:>8.3f} {med / BUDGET_S:>14.4f} "
              f"{med_off * 1e3:>14.3f} {med / med_off:>7.2f}")


if __name__ == "__main__":
    main()
