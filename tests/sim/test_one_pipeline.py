"""One control pipeline: `walker sim` and `walker run --clock sim` are the same loop.

Both CLI paths are run as a user would, each writing its run log; the commands in the two logs
must agree bit for bit. A stale lidar in a scenario must reach the loop's gate.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from walker.cli.app import app
from walker.sim.harness import SimRun
from walker.sim.scenario import find_scenario

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402

runner = CliRunner()


def commands(bag) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    """(bag time ns since the first /cmd_vel message, (u, omega)) of every /cmd_vel message,
    in log order. Logs are stamped on the wall clock of their own start, so only the times
    relative to the run compare between two runs."""
    stamps, rows = [], []
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/cmd_vel"]
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.append(t_ns)
            rows.append((msg.linear.x, msg.angular.z))
    t = np.asarray(stamps, dtype=np.int64)
    return t - t[0], np.asarray(rows)


def test_walker_sim_and_walker_run_on_the_simulated_clock_send_the_same_commands(tmp_path):
    sim_log, run_log = tmp_path / "sim", tmp_path / "run"
    # A randomised user (seed 3) through the T-junction: the planner, the voting, the shield.
    r = runner.invoke(app, ["sim", "t-junction-right", "--seed", "3", "--duration", "6",
                            "--log", str(sim_log), "--json"])
    assert r.exit_code in (0, 1), r.output
    r = runner.invoke(app, ["run", "--clock", "sim", "--scenario", "t-junction-right",
                            "--seed", "3", "--duration", "4", "--log", str(run_log), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["stop_reason"] == "duration"
    (ta, a), (tb, b) = commands(sim_log), commands(run_log)
    assert len(b) >= 400
    moving = np.abs(b[:, 0]) > 0.05
    assert moving.sum() > 100, "the user must have pushed the robot into motion"
    # `walker run` stopped earlier (4 s after arming against 6 s of simulated time), and its
    # shutdown zero is its last message; everything before is the same, bit for bit, at the
    # same times since the first command (1 ns: each log rounds its own wall-clock start).
    n = len(b) - 1
    assert np.array_equal(a[:n], b[:n])
    assert np.max(np.abs(ta[:n] - tb[:n])) <= 1
    assert b[-1, 0] == 0.0 and b[-1, 1] == 0.0


def test_a_lidar_that_goes_quiet_fires_the_stale_lidar_gate_and_stops_forward_motion():
    sc = find_scenario("lidar-stale-1s")
    result = SimRun(sc, seed=0).run()
    assert result.outcome.success, result.outcome.failures
    assert result.gates["lidar_stale"] == 1
    # 150 ms after the last scan (4.0 s) the gate forbids forward motion until scans return.
    t, u = result.trace["t"], result.trace["u_cmd"]
    gated = (t > 4.0 + 0.15 + 0.02) & (t < 5.0)
    assert gated.any() and np.all(u[gated] <= 0.0)
    assert u[(t > 6.0) & (t < 12.0)].max() > 0.05  # and the walk goes on after it


def test_a_scenario_with_fuse_map_fuses_the_static_map_into_the_local_grid():
    import dataclasses

    from walker.core.config import WalkerConfig
    from walker.core.controller import Controller
    from walker.sim.env import SimEnv
    from walker.sim.harness import build_sim_loop

    sc = find_scenario("lab-run")
    assert sc.fuse_map
    env = SimEnv(dataclasses.replace(sc, duration_s=2.0))
    io, controller, loop, _ = build_sim_loop(env, WalkerConfig(), seed=0)
    try:
        assert loop.run(duration_s=0.5).stop_reason == "duration"
        fused = set(controller.last_plan.grid.obstacle_cells.tolist())
        scan = controller.last_plan.grid.scan  # the scan that plan was made from
        # The true pose goes to the controller as the pose in the map.
        truth = env.ground_truth().pose
        assert io.read_map_pose() == truth
        alone = Controller(WalkerConfig())
        alone.tare(*[[w] * 3 for w in io.read_wrenches()])
        scan_only = set(alone.plan(scan, 0.0, scan.stamp_s).grid.obstacle_cells.tolist())
    finally:
        env.close()
    # The map adds the walls the lidar cannot see (behind other walls, beyond the returns).
    assert len(fused) > len(scan_only) + 50
    assert len(scan_only - fused) < 0.05 * len(scan_only)
