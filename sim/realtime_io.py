"""The simulated rollator behind the `RobotIO` interface, in real time (SPEC 10, 11).

`SimIO` runs the simulated-robot environment (`walker.sim.env.SimEnv`, the same one `walker sim`
steps on its simulated clock: world from a map, rollator with its F/T, odometry and lidar
sensors, the user) in its own thread, paced to the wall clock, the way a real robot runs beside
the control loop: the loop sees sensor samples appear at their rates, stamped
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

from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.errors import SimulationError
from walker.hardware.interfaces import SensorCounters
from walker.sim.sim_drives import FrameCounts, SimDrives

DEFAULT_MAP = "open_hall"
DEFAULT_POSE = Pose2D(-6.0, 0.0, 0.0)


class SimIO:
    """The PyBullet rollator as a `walker.runtime.robot_io.RobotIO`, paced to the wall clock.

    Args:
        map_name: shipped map (`walker.world.maps.shipped_map`) or map YAML path.
        pose: start pose in the map frame.
        user: the simulated user (`walker.sim.scenario.UserSpec`); default: a walker at
            0.5 m/s heading for a point 10 m straight ahead.
        gui: open PyBullet's GUI.
        seed: seed of the sensor noise and the user's disturbances.
        max_steps_per_tick: physics steps run at most before the thread lets the loop in; when
            the physics falls further behind, simulated time slips (counted in `slip_s`).
        scenario: a `walker.sim.scenario.Scenario` whose map, start and user to simulate
            instead of `map_name`, `pose` and `user` (its user's clock starts when the drives
            are enabled, after the tare).
    """

    def __init__(self, *, map_name: str = DEFAULT_MAP, pose: Pose2D = DEFAULT_POSE,
                 user: Any | None = None, gui: bool = False, seed: int = 0,
                 max_steps_per_tick: int = 12, scenario: Any | None = None) -> None:
        self.scenario = scenario
        self.map_name = map_name
        self.pose = pose
        self.user_spec = user
        self.gui = gui
        self.seed = seed
        self.max_steps_per_tick = max_steps_per_tick
        self.slip_s = 0.0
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
        self.drives = SimDrives()  # shared with the simulation thread, under `_lock`
        self._frames = FrameCounts()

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
        with self._lock:
            self.drives.send(command, time.monotonic())

    def enable(self) -> None:
        with self._lock:
            self.drives.enable(time.monotonic())

    def disable(self) -> None:
        with self._lock:
            self.drives.disable()

    def fault(self) -> str | None:
        if self._error is not None:
            return self._error
        if self._thread is None or not self._thread.is_alive():
            return "the simulation thread is not running"
        return None

    def set_watchdog(self, timeout_s: float) -> None:
        with self._lock:
            self.drives.watchdog_s = float(timeout_s)

    @property
    def watchdog_trips(self) -> int:
        return self.drives.watchdog_trips

    def real_time_factor(self) -> float:
        """Simulated time over wall time since the simulation started (1.0: real time)."""
        if self._wall_start is None:
            return 0.0
        wall = time.monotonic() - self._wall_start
        return self._sim_run_s / wall if wall > 0 else 0.0

    def counters(self) -> dict[str, SensorCounters]:
        return self._frames.counters()

    # ---- the simulation thread ---------------------------------------------------------------
    def _build(self) -> Any:
        from walker.sim.engine import EngineConfig
        from walker.sim.env import SimEnv
        from walker.sim.scenario import MAX_DURATION_S, Scenario, UserSpec

        spec = self.user_spec
        if spec is None:
            ahead = (self.pose.x_m + 10.0 * math.cos(self.pose.yaw_rad),
                     self.pose.y_m + 10.0 * math.sin(self.pose.yaw_rad))
            spec = UserSpec(kind="walker", speed_mps=0.5, waypoints=(ahead,))
        scenario = self.scenario or Scenario(
            name="walker run", map=self.map_name,
            start=(self.pose.x_m, self.pose.y_m, self.pose.yaw_rad), user=spec,
            duration_s=MAX_DURATION_S)  # unused: the loop's --duration or Ctrl-C ends the run
        env = SimEnv(scenario, engine=EngineConfig(gui=self.gui), user_clock_at_enable=True)
        env.reset(self.seed)
        try:
            for _ in range(48):  # settle on the floor
                env.step()
        except BaseException:
            env.close()
            raise
        return env

    def _run(self) -> None:
        try:
            env = self._build()
        except Exception as exc:  # noqa: BLE001 - reported to open() with its reason
            self._error = f"cannot build the simulation: {type(exc).__name__}: {exc}"
            self._ready.set()
            return
        try:
            self._ready.set()
            self._simulate(env)
        except Exception as exc:  # noqa: BLE001 - the loop sees it through fault()
            self._error = f"simulation failed: {type(exc).__name__}: {exc}"
        finally:
            env.close()

    def _simulate(self, env: Any) -> None:
        dt = env.dt
        wall0, sim0 = time.monotonic(), env.time_s
        self._wall_start = wall0
        motorised = False
        while not self._stop.is_set():
            now = time.monotonic()
            behind = math.floor(((now - wall0) - (env.time_s - sim0)) / dt)
            if behind <= 0:
                time.sleep(min(dt, wall0 + (env.time_s - sim0) + dt - now))
                continue
            if behind > self.max_steps_per_tick:
                # Cannot keep up: let simulated time slip rather than run a burst.
                slip = (behind - self.max_steps_per_tick) * dt
                wall0 += slip
                self.slip_s += slip
                behind = self.max_steps_per_tick
            with self._lock:
                self.drives.expired(now)
                enabled, command = self.drives.enabled, self.drives.current
            # An unmotorised scenario keeps its drives off: the rollator is pushed by hand.
            drives_on = enabled and (self.scenario is None or self.scenario.motorised)
            if drives_on != motorised:
                env.set_drives(drives_on)
                motorised = drives_on
            env.command(command)
            for _ in range(behind):
                self._sim_run_s += dt
                self._publish(env.step(), env)
            if env.fault is not None:
                self._error = env.fault
                return

    def _publish(self, obs: Any, env: Any) -> None:
        stamp = time.monotonic()
        self._frames.count(obs)
        if obs.wrenches is not None:
            left, right = obs.wrenches
            self._wrenches = (dataclasses.replace(left, stamp_s=stamp),
                              dataclasses.replace(right, stamp_s=stamp))
        if obs.odometry is not None:
            self._odom = dataclasses.replace(obs.odometry, stamp_s=stamp)
            truth = obs.truth
            self._truth = (stamp, truth.pose, truth.v_mps, truth.omega_radps)
        if obs.scan is not None:
            self._scan = dataclasses.replace(obs.scan, stamp_s=stamp)
