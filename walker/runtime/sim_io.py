"""The simulated rollator behind the `RobotIO` interface, in real time (SPEC 10, 11).

`SimIO` runs the PyBullet layer (`walker.sim`: engine, world from a shipped map, rollator with
its F/T, odometry and lidar sensors) in its own thread, paced to the wall clock, the way a real
robot runs beside the control loop: the loop sees sensor samples appear at their rates, stamped
with `time.monotonic()` when they are produced, and its commands act on the drives whenever
they come. If the physics cannot keep up, samples arrive late and the loop's staleness rules
react as they would on the robot.

A scripted user (`walker.sim.user.make_user`, a `UserSpec` walker heading for a waypoint by
default) holds and pushes the handles; its clock starts when the drives are enabled, so the
loop's tare window sees the handles unloaded, as it should. Enabled drives follow the commands
(velocity loop with lag and torque limit); disabled, the rollator free-wheels. The watchdog
zeroes the command when commands stop for its timeout, like the device-side watchdog of the
real drives.

Everything PyBullet happens in the simulation thread (a PyBullet client is not meant to be
shared between threads); the loop's calls only exchange Python objects with it. The GUI is
opened when asked for (`gui=True`; `walker run` asks when a DISPLAY is set).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from typing import Any

import numpy as np

from walker.errors import SimulationError
from walker.hardware.interfaces import SensorCounters
from walker.messages import Command, LaserScan, Odometry, Pose2D, Wrench

DEFAULT_MAP = "open_hall"
DEFAULT_POSE = Pose2D(-6.0, 0.0, 0.0)


class SimIO:
    """The PyBullet rollator as a `walker.runtime.robot_io.RobotIO`, paced to the wall clock.

    Args:
        map_name: shipped map (`walker.maps.shipped_map`) or map YAML path.
        pose: start pose in the map frame.
        user: the simulated user (`walker.sim.scenario.UserSpec`); default: a walker at
            0.5 m/s heading for a point 10 m straight ahead.
        gui: open PyBullet's GUI.
        seed: seed of the sensor noise and the user's disturbances.
        max_steps_per_tick: physics steps run at most before the thread lets the loop in; when
            the physics falls further behind, simulated time slips (counted in `slip_s`).
    """

    def __init__(self, *, map_name: str = DEFAULT_MAP, pose: Pose2D = DEFAULT_POSE,
                 user: Any | None = None, gui: bool = False, seed: int = 0,
                 max_steps_per_tick: int = 12) -> None:
        self.map_name = map_name
        self.pose = pose
        self.user_spec = user
        self.gui = gui
        self.seed = seed
        self.max_steps_per_tick = max_steps_per_tick
        self.slip_s = 0.0
        self.watchdog_trips = 0
        self._sim_run_s = 0.0
        self._wall_start: float | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: str | None = None
        self._wrenches: tuple[Wrench | None, Wrench | None] = (None, None)
        self._odom: Odometry | None = None
        self._scan: LaserScan | None = None
        self._truth: tuple[float, Pose2D, float, float] | None = None
        self._command = Command(0.0, 0.0)
        self._command_at = 0.0
        self._enabled = False
        self._watchdog_s = 0.0
        self._frames = [0, 0, 0]  # F/T pairs, odometry, scans produced

    # ---- lifecycle ---------------------------------------------------------------------------
    def open(self) -> None:
        """Build the simulation in its thread and start it.

        Raises:
            SimulationError: the simulation could not be built (the message says why).
        """
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="walker-sim", daemon=True)
        self._thread.start()
        self._ready.wait(timeout=120.0)
        if self._error is not None or not self._ready.is_set():
            self.close()
            raise SimulationError(self._error or "the simulation did not start within 120 s")

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
            self._thread = None

    # ---- RobotIO -----------------------------------------------------------------------------
    def read_wrenches(self) -> tuple[Wrench | None, Wrench | None]:
        return self._wrenches

    def read_scan(self) -> LaserScan | None:
        return self._scan

    def read_odometry(self) -> Odometry | None:
        return self._odom

    def ground_truth(self) -> tuple[float, Pose2D, float, float] | None:
        return self._truth

    def send_command(self, command: Command) -> None:
        if self._error is not None:
            raise SimulationError(self._error)
        if not self._enabled:
            raise SimulationError("simulated drives: command before enable()")
        with self._lock:
            self._command = command
            self._command_at = time.monotonic()

    def enable(self) -> None:
        with self._lock:
            self._command = Command(0.0, 0.0)
            self._command_at = time.monotonic()
            self._enabled = True

    def disable(self) -> None:
        with self._lock:
            self._command = Command(0.0, 0.0)
            self._enabled = False

    def fault(self) -> str | None:
        if self._error is not None:
            return self._error
        if self._thread is None or not self._thread.is_alive():
            return "the simulation thread is not running"
        return None

    def set_watchdog(self, timeout_s: float) -> None:
        self._watchdog_s = float(timeout_s)

    def real_time_factor(self) -> float:
        """Simulated time over wall time since the simulation started (1.0: real time)."""
        if self._wall_start is None:
            return 0.0
        wall = time.monotonic() - self._wall_start
        return self._sim_run_s / wall if wall > 0 else 0.0

    def counters(self) -> dict[str, SensorCounters]:
        ft, _, scans = self._frames
        return {"left_ft": SensorCounters(frames_ok=ft), "right_ft": SensorCounters(frames_ok=ft),
                "lidar": SensorCounters(frames_ok=scans)}

    # ---- the simulation thread ---------------------------------------------------------------
    def _build(self) -> tuple[Any, Any, Any]:
        from walker.maps import load_map, shipped_map, shipped_map_names
        from walker.sim.engine import EngineConfig, SimEngine
        from walker.sim.rollator import SimRollator
        from walker.sim.scenario import UserSpec
        from walker.sim.user import make_user
        from walker.sim.world import SimWorld

        path = shipped_map(self.map_name) if self.map_name in shipped_map_names() \
            else self.map_name
        occ = load_map(path)
        rng = np.random.default_rng(self.seed)
        engine = SimEngine(EngineConfig(gui=self.gui))
        try:
            world = SimWorld(engine, occ)
            robot = SimRollator(engine, world, self.pose, rng=rng.spawn(1)[0], motorised=False)
            spec = self.user_spec
            if spec is None:
                ahead = (self.pose.x_m + 10.0 * math.cos(self.pose.yaw_rad),
                         self.pose.y_m + 10.0 * math.sin(self.pose.yaw_rad))
                spec = UserSpec(kind="walker", speed_mps=0.5, waypoints=(ahead,))
            user = make_user(spec, robot.params.handle_offset_m, rng.spawn(1)[0])
            engine.step(48)  # settle on the floor
        except BaseException:
            engine.close()
            raise
        return engine, robot, user

    def _run(self) -> None:
        try:
            engine, robot, user = self._build()
        except Exception as exc:  # noqa: BLE001 - reported to open() with its reason
            self._error = f"cannot build the simulation: {type(exc).__name__}: {exc}"
            self._ready.set()
            return
        try:
            self._ready.set()
            self._simulate(engine, robot, user)
        except Exception as exc:  # noqa: BLE001 - the loop sees it through fault()
            self._error = f"simulation failed: {type(exc).__name__}: {exc}"
        finally:
            engine.close()

    def _simulate(self, engine: Any, robot: Any, user: Any) -> None:
        dt = engine.dt
        wall0, sim0 = time.monotonic(), engine.time_s
        self._wall_start = wall0
        motorised = False
        user_t0: float | None = None
        while not self._stop.is_set():
            now = time.monotonic()
            behind = math.floor(((now - wall0) - (engine.time_s - sim0)) / dt)
            if behind <= 0:
                time.sleep(min(dt, wall0 + (engine.time_s - sim0) + dt - now))
                continue
            if behind > self.max_steps_per_tick:
                # Cannot keep up: let simulated time slip rather than run a burst.
                slip = (behind - self.max_steps_per_tick) * dt
                wall0 += slip
                self.slip_s += slip
                behind = self.max_steps_per_tick
            with self._lock:
                enabled, command, command_at = self._enabled, self._command, self._command_at
            if enabled and self._watchdog_s > 0 and now - command_at > self._watchdog_s:
                if command.u_mps or command.omega_radps:
                    self.watchdog_trips += 1
                command = Command(0.0, 0.0)
                with self._lock:
                    self._command = command
            if enabled != motorised:
                robot.set_motorised(enabled)
                motorised = enabled
                if enabled and user_t0 is None:
                    user_t0 = engine.time_s
            robot.apply_command(command if enabled else Command(0.0, 0.0))
            for _ in range(behind):
                t = engine.time_s
                if user_t0 is not None:
                    truth = robot.ground_truth()
                    hands = user.forces(t - user_t0, (truth.pose.x_m, truth.pose.y_m,
                                                      truth.pose.yaw_rad), truth.v_mps)
                    robot.apply_handle_forces(hands.left, hands.right)
                engine.step(1)
                self._sim_run_s += dt
                self._publish(robot.poll(), robot)

    def _publish(self, readings: Any, robot: Any) -> None:
        stamp = time.monotonic()
        if readings.wrenches is not None:
            left, right = readings.wrenches
            self._wrenches = (dataclasses.replace(left, stamp_s=stamp),
                              dataclasses.replace(right, stamp_s=stamp))
            self._frames[0] += 1
        if readings.odometry is not None:
            self._odom = dataclasses.replace(readings.odometry, stamp_s=stamp)
            self._frames[1] += 1
            truth = robot.ground_truth()
            self._truth = (stamp, truth.pose, truth.v_mps, truth.omega_radps)
        if readings.scan is not None:
            self._scan = dataclasses.replace(readings.scan, stamp_s=stamp)
            self._frames[2] += 1
