"""The simulated rollator as a `RobotIO` on a simulated clock (SPEC 10-11).

`SimClockIO` puts a `walker.sim.env.SimEnv` behind the interface the control loop drives
(`walker.runtime.robot_io.RobotIO`), with the simulation's time as the clock: `clock()` is the
simulated time and `sleep(s)` runs physics steps until that much simulated time has passed. The
loop (`walker.runtime.loop.ControlLoop`) then runs exactly as on the robot, with its start-up,
tare, gates, limiter and log, only as fast as the machine goes and bit for bit repeatable.

A cycle's deadline falls between physics steps (100 Hz against 240 Hz), so a cycle runs at the
first step at or after it, 2 or 3 steps after the previous one; `dt` is measured, as on the
robot. Commands act from the next physics step on. The device-side watchdog is simulated too:
commands older than its timeout are replaced by zero.

With `fuse_map`, `read_map_pose()` gives the true pose, standing in for a localiser, so the
controller fuses the static map (SPEC 7).
"""

from __future__ import annotations

from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.hardware.interfaces import SensorCounters
from walker.sim.env import SimEnv
from walker.sim.sim_drives import ZERO, FrameCounts, SimDrives


class SimClockIO:
    """A `RobotIO` (and clock) over a simulated-robot environment.

    Args:
        env: the environment; `open()` resets it with `seed`.
        seed: the run's seed.
        fuse_map: give the controller the true pose in the map (`read_map_pose`).
    """

    def __init__(self, env: SimEnv, seed: int = 0, fuse_map: bool = False) -> None:
        self.env = env
        self.seed = seed
        self.fuse_map = fuse_map
        self._open = False
        self.drives = SimDrives()
        self._frames = FrameCounts()

    # ---- the clock ---------------------------------------------------------------------------
    def clock(self) -> float:
        """Simulated time, s."""
        return self.env.time_s

    def sleep(self, seconds: float) -> None:
        """Run physics steps until `seconds` of simulated time have passed (at least one)."""
        env = self.env
        end = env.time_s + max(seconds, 0.0)
        # No tolerance on `end`: the loop spins on `clock() < deadline` afterwards, and a clock
        # an ulp short of its deadline would never get there.
        self._physics_step()
        while env.time_s < end:
            self._physics_step()

    def _physics_step(self) -> None:
        env = self.env
        if self.drives.expired(env.time_s):
            env.command(ZERO)
        self._frames.count(env.step())

    # ---- RobotIO -----------------------------------------------------------------------------
    def open(self) -> None:
        if not self._open:
            self.env.reset(self.seed)
            self._open = True

    def close(self) -> None:
        self._open = False
        self.drives.disable()

    def read_wrenches(self) -> tuple[Wrench | None, Wrench | None]:
        w = self.env.wrenches
        return (None, None) if w is None else w

    def read_scan(self) -> LaserScan | None:
        return self.env.scan

    def read_odometry(self) -> Odometry | None:
        return self.env.odometry

    def read_map_pose(self) -> Pose2D | None:
        return self.env.ground_truth().pose if self.fuse_map else None

    def ground_truth(self) -> tuple[float, Pose2D, float, float] | None:
        t = self.env.truth
        return (self.env.time_s, t.pose, t.v_mps, t.omega_radps)

    def send_command(self, command: Command) -> None:
        self.drives.send(command, self.env.time_s)
        self.env.command(command)

    def enable(self) -> None:
        self.drives.enable(self.env.time_s)
        self.env.command(ZERO)
        # An unmotorised scenario (demonstrations for identification) keeps its drives off:
        # the loop runs, the rollator is pushed by hand.
        self.env.set_drives(self.env.scenario.motorised)

    def disable(self) -> None:
        self.env.command(ZERO)
        self.env.set_drives(False)
        self.drives.disable()

    def fault(self) -> str | None:
        return self.env.fault

    def set_watchdog(self, timeout_s: float) -> None:
        self.drives.watchdog_s = float(timeout_s)

    @property
    def watchdog_trips(self) -> int:
        return self.drives.watchdog_trips

    def counters(self) -> dict[str, SensorCounters]:
        return self._frames.counters()
