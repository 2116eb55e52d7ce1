"""A Gymnasium environment on the simulated robot (SPEC 16.1).

`RollatorEnv` steps the one simulated-robot environment (`walker.sim.env.SimEnv`) one control
cycle (100 Hz) at a time, with the control loop's timing, tare, gates and safety layer, so an
agent learns on the robot `walker sim` runs. Importing this module registers it:

    gymnasium.make("walker.sim.gym_env:Rollator-v0", scenario="t-junction")
    # or: import walker.sim.gym_env; gymnasium.make("walker/Rollator-v0", scenario=...)

Observation (what a controller sees, never ground truth), a `spaces.Dict` of float32 Boxes:
`left_wrench`, `right_wrench` (force xyz N, torque xyz N·m, sensor frame: the newest good
frames), `scan` (the newest scan's ranges, m), `odometry` (x, y, yaw, v, omega from the wheel
encoders) and `scan_age_s` (time since that scan, so a lidar dropout shows).

Action: `action="velocity"`: [u m/s, omega rad/s] within the base limits; or
`action="admittance"`: [linear damping N·s/m, angular damping N·m·s] of walker's admittance
(SPEC 3), which turns the user's push into the command. Either way the command passes walker's
safety layer (`walker.control.shielded.Shielded`: shield, blind monitor, limits, hands off ->
zero) and the loop's gates (stale F/T, hands off, stale lidar), as any plugged controller's.

Reward: progress towards the scenario's exit region, or along the user's push (1.0 per m),
minus a clearance penalty below 0.15 m of true clearance (up to 1.0 per s), the user's effort
(0.005 per N·s of |F|) and 10.0 per collision; `RollatorEnv` defines each term, and its weights
are keywords. The reward may use ground truth; the observation does not. An episode terminates
on a collision, at the exit region or on a simulation fault, and is truncated at the scenario's
duration.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker.control.baselines import PureAdmittance
from walker.control.shielded import Shielded
from walker.core.config import WalkerConfig
from walker.core.messages import Command, LaserScan, Odometry, Wrench
from walker.errors import ConfigError, InputError, ScenarioError, SimulationError
from walker.optional import optional_import
from walker.runtime.cycle import decide_cycle
from walker.runtime.intake import CycleInputs, SensorIntake, frame_problem
from walker.runtime.run_stats import SafetyCounters
from walker.runtime.safety_rules import ZERO, SafetyRules
from walker.sim.battery import randomised
from walker.sim.clock_io import SimClockIO
from walker.sim.env import SimEnv, footprint_points, occupied_points
from walker.sim.harness import CONTROL_HZ, SIM_SAFETY
from walker.sim.rollator_params import RollatorParams, controller_config
from walker.sim.scenario import Region, Scenario, find_scenario
from walker.sim.sensors import SensorConfig

gym = optional_import("gymnasium", package="gymnasium", needed_for="the Gymnasium environment",
                      extra="gym", error=ConfigError)
spaces = gym.spaces

ENV_ID = "walker/Rollator-v0"
SHORT_ID = "Rollator-v0"
"""The id without its namespace, for gymnasium's "module:id" form
(`gymnasium.make("walker.sim.gym_env:Rollator-v0")` looks the id up as written after the colon)."""
ACTIONS = ("velocity", "admittance")
LINEAR_DAMPING_RANGE_NS_PER_M = (5.0, 1100.0)
"""The admittance action's linear damping bounds: from a light 5 N·s/m (about 5 s to reach
F/b) to beyond the i-Walk's Idle damping (1033.33 N·s/m, SPEC 9)."""
ANGULAR_DAMPING_RANGE_NMS = (1.0, 100.0)
"""The admittance action's angular damping bounds: about 0.1x to 10x the identified 9.34 N·m·s."""
ODOMETRY_HIGH = (1000.0, 1000.0, math.pi, 5.0, 10.0)
"""Bounds of the odometry observation (x m, y m, yaw rad, v m/s, omega rad/s), symmetric; values
are clipped to them, which no run reaches (the base's limits are 1 m/s and 1 rad/s)."""
PUSH_SIGN_DEADBAND_N = 2.5
"""A user's mean push below this (the wrench deadband, SPEC 2) has no direction for progress."""
_CYCLE_S = 1.0 / CONTROL_HZ
_TIME_TOL_S = 1e-9  # k / 240 and k / 100 are computed differently in floating point


class _HeldCommand:
    """The velocity action as a plugged controller (`walker.control.protocol`): `step` returns
    the command the agent chose this cycle."""

    def __init__(self) -> None:
        self.command = ZERO

    def step(self, left: Wrench, right: Wrench, scan: LaserScan | None, odometry: Odometry,
             dt: float) -> _HeldCommand:
        return self


class _AgentDamping(PureAdmittance):
    """The admittance action: the pure-admittance baseline with the damping the agent chose."""

    def set_damping(self, linear_ns_per_m: float, angular_nms: float) -> None:
        self.admittance.config = dataclasses.replace(
            self.config.admittance, linear_damping_ns_per_m=linear_ns_per_m,
            angular_damping_nms=angular_nms)


def resolve_scenario(scenario: Scenario | str | Path) -> Scenario:
    """A Scenario, a shipped scenario's name (`walker sim --list`) or a scenario YAML path."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, Path)):
        return find_scenario(str(scenario))
    raise ScenarioError(f"scenario must be a name, a YAML path or a Scenario, got "
                        f"{type(scenario).__name__}")


def distance_to(region: Region, x: float, y: float) -> float:
    """Distance from a point to an axis-aligned region, m (0 inside)."""
    dx = max(region.x_min - x, 0.0, x - region.x_max)
    dy = max(region.y_min - y, 0.0, y - region.y_max)
    return math.hypot(dx, dy)


class RollatorEnv(gym.Env):
    """One scenario as a Gymnasium environment; one step is one 100 Hz control cycle.

    Timing: `reset(seed)` resets `SimEnv` with that seed (as `walker sim --seed`), holds the
    hands-off tare of the harness (`SIM_SAFETY.tare_s` of F/T frames to walker's wrench
    processing), enables the drives and returns the observation at the first cycle. A step
    sends the command and runs 240 Hz physics steps until the next deadline `k / 100 s` (the
    first physics step at or after it, as the harness's loop on the simulated clock).

    Observation (module doc): the wrenches within the sensor range the loop accepts
    (+-`max_force_n`, +-`max_torque_nm`; frames beyond are dropped); `scan` in
    [0, range_max] with NaN (invalid) -> 0, -inf (too close) -> 0 and +inf (no return) ->
    range_max; `odometry` clipped to `ODOMETRY_HIGH` (yaw in [-pi, pi]); `scan_age_s` in
    [0, duration + 1 s] (the time since reset before any scan).

    Reward per step, the sum of these terms (each in `info["reward_terms"]`):

    - progress, weight `progress_weight` = 1.0 per m: the decrease of the distance from the
      robot to the `success.exit` region; without an exit region, the distance travelled along
      the robot's heading in the direction of the user's push (0 below
      `PUSH_SIGN_DEADBAND_N`);
    - clearance, `clearance_weight` = 1.0 per s: -(1 - c / `clearance_threshold_m`) x dt while
      the true body-to-wall clearance c (SimEnv's 20 Hz sample) is below the threshold (0.15 m,
      a near miss);
    - effort, `effort_weight` = 0.005 per N·s: -|F| x dt of the user's push on the handles;
    - collision, `collision_penalty` = 10.0: minus this per new contact with a wall or person.

    `terminated` on a collision, on reaching the exit region, or on a simulation fault (tipped
    over); `truncated` at the scenario's duration. `info`: `t_s`, the true `pose`,
    `clearance_m`, `collisions`, `person_collisions`, `shield` (its reason, "-" when the
    controller was not stepped), `gate` (the loop rule that changed the command, or None),
    `fault` and `reward_terms`.

    Args:
        scenario: a shipped scenario's name, a scenario YAML path or a Scenario.
        action: "velocity" or "admittance" (module doc).
        randomise_user: draw the user from each seed as the battery does
            (`walker.sim.battery.randomised`; seed 0 keeps the scripted user).
        render_mode: None or "rgb_array" (a top-down image of the map, goals and robot).
        config: the controller configuration (shield, limits, admittance); SPEC defaults.
        progress_weight, clearance_weight, clearance_threshold_m, effort_weight,
        collision_penalty: the reward's weights (above).

    Attributes:
        sim: the `SimEnv` under the environment (ground truth, for evaluation only).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(CONTROL_HZ)}

    def __init__(self, scenario: Scenario | str | Path = "t-junction", *,
                 action: str = "velocity", randomise_user: bool = False,
                 render_mode: str | None = None, config: WalkerConfig | None = None,
                 progress_weight: float = 1.0, clearance_weight: float = 1.0,
                 clearance_threshold_m: float = 0.15, effort_weight: float = 0.005,
                 collision_penalty: float = 10.0) -> None:
        if action not in ACTIONS:
            raise ConfigError(f"unknown action mode {action!r}; expected one of "
                              f"{', '.join(ACTIONS)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ConfigError(f"unknown render_mode {render_mode!r}; expected None or "
                              "'rgb_array'")
        weights = {"progress_weight": progress_weight, "clearance_weight": clearance_weight,
                   "effort_weight": effort_weight, "collision_penalty": collision_penalty,
                   "clearance_threshold_m": clearance_threshold_m}
        for name, value in weights.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
        sc = resolve_scenario(scenario)
        if not sc.motorised:
            raise ScenarioError(f"{sc.name}: motorised is false (a rollator pushed by hand); "
                                "the environment needs drives to command")
        self.scenario = sc
        self.action_mode = action
        self.randomise_user = randomise_user
        self.render_mode = render_mode
        self.reward_params = {k: float(v) for k, v in weights.items()}
        self.config = controller_config(RollatorParams(), config or WalkerConfig())
        self.sim = SimEnv(sc)  # checks the start and the people against the map now
        self._io = SimClockIO(self.sim, fuse_map=sc.fuse_map)
        self._static = occupied_points(self.sim.occ_map) if sc.fuse_map else None
        lim = self.config.limits
        if action == "velocity":
            high = np.array([lim.u_max_mps, lim.omega_max_radps], dtype=np.float32)
            self.action_space = spaces.Box(-high, high, dtype=np.float32)
        else:
            self.action_space = spaces.Box(
                np.array([LINEAR_DAMPING_RANGE_NS_PER_M[0], ANGULAR_DAMPING_RANGE_NMS[0]],
                         dtype=np.float32),
                np.array([LINEAR_DAMPING_RANGE_NS_PER_M[1], ANGULAR_DAMPING_RANGE_NMS[1]],
                         dtype=np.float32), dtype=np.float32)
        lidar = SensorConfig().lidar  # the lidar SimEnv's rollator carries
        self._range_max = float(lidar.range_max_m)
        f, t = SIM_SAFETY.max_force_n, SIM_SAFETY.max_torque_nm
        wrench_high = np.array([f, f, f, t, t, t], dtype=np.float32)
        odom_high = np.array(ODOMETRY_HIGH, dtype=np.float32)
        self._odom_high = odom_high.astype(np.float64)
        self._age_high = sc.duration_s + 1.0
        self.observation_space = spaces.Dict({
            "left_wrench": spaces.Box(-wrench_high, wrench_high, dtype=np.float32),
            "right_wrench": spaces.Box(-wrench_high, wrench_high, dtype=np.float32),
            "scan": spaces.Box(0.0, self._range_max, shape=(lidar.n_beams,), dtype=np.float32),
            "odometry": spaces.Box(-odom_high, odom_high, dtype=np.float32),
            "scan_age_s": spaces.Box(0.0, self._age_high, shape=(1,), dtype=np.float32),
        })
        self._base_image: NDArray[np.uint8] | None = None
        self._ready = False

    # ---- episode -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise InputError(f"reset takes no options, got {sorted(options)}")
        # A given seed is the run's seed (as `walker sim --seed`); without one, the next of
        # the generator the last seeded reset set up.
        run_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
        if self.randomise_user:
            self.sim.close()
            self.sim = SimEnv(randomised(self.scenario, run_seed))
            self._io = SimClockIO(self.sim, fuse_map=self.scenario.fuse_map)
        sim = self.sim
        sim.reset(run_seed)
        inner = _HeldCommand() if self.action_mode == "velocity" else _AgentDamping(self.config)
        self._inner = inner
        self._controller = Shielded(inner, self.config, self._static, name="agent")
        self._counters = SafetyCounters()
        self._intake = SensorIntake(self._io, SIM_SAFETY, self._counters)
        self._rules = SafetyRules(self._counters)
        self._tare()
        sim.command(ZERO)
        sim.set_drives(True)
        self._cycle = round(sim.time_s * CONTROL_HZ)
        self._last_start = sim.time_s - _CYCLE_S  # the loop's first dt is one period
        self._inputs = self._intake.read(sim.time_s)
        self._collisions = self._all_collisions()
        self._distance = self._goal_distance()
        self._ready = True
        info = {"t_s": sim.time_s, "pose": self._pose(), "clearance_m": sim.last_clearance,
                "collisions": sim.collisions, "person_collisions": self._person_collisions()}
        return self._observation(self._inputs), info

    def _tare(self) -> None:
        """Hands off for the harness's tare window: its good F/T frames tare the wrench
        processing (SPEC 2); the window ends on a cycle deadline before the user takes hold."""
        sim = self.sim
        lefts: list[Wrench] = []
        rights: list[Wrench] = []
        end = SIM_SAFETY.tare_s
        while True:
            if sim.wrenches is not None:
                for side, w in zip((lefts, rights), sim.wrenches, strict=True):
                    fresh = not side or side[-1].stamp_s != w.stamp_s
                    if fresh and frame_problem(w, SIM_SAFETY.max_force_n,
                                               SIM_SAFETY.max_torque_nm) is None:
                        side.append(w)
            if sim.time_s + _TIME_TOL_S >= end:
                break
            sim.step()
        if len(lefts) < 2 or len(rights) < 2:
            raise SimulationError(f"{self.scenario.name}: tare: only {len(lefts)} left and "
                                  f"{len(rights)} right usable F/T frames")
        self._controller.tare(lefts, rights)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise ScenarioError(f"{self.scenario.name}: call reset() before step()")
        sim = self.sim
        a = self._action(action)
        if isinstance(self._inner, _HeldCommand):
            self._inner.command = Command(float(a[0]), float(a[1]))
        else:
            self._inner.set_damping(float(a[0]), float(a[1]))
        shield, gate = self._control()
        # Physics until the next deadline; the user's effort and push over the same steps.
        self._cycle += 1
        deadline = self._cycle / CONTROL_HZ
        pose0 = sim.ground_truth().pose
        effort = push = 0.0
        t0 = sim.time_s
        while sim.time_s + _TIME_TOL_S < deadline:
            sim.step()
            effort += abs(sim.hands.force_n) * sim.dt
            push += sim.hands.force_n * sim.dt
        self._inputs = self._intake.read(sim.time_s)
        terms, terminated = self._reward(pose0, effort, push / (sim.time_s - t0))
        truncated = not terminated and (
            sim.time_s >= self.scenario.duration_s - 0.5 * _CYCLE_S)  # the harness's end
        info = {"t_s": sim.time_s, "pose": self._pose(), "clearance_m": sim.last_clearance,
                "collisions": sim.collisions, "person_collisions": self._person_collisions(),
                "shield": shield, "gate": gate, "fault": sim.fault, "reward_terms": terms}
        reward = float(sum(terms.values()))
        return self._observation(self._inputs), reward, terminated, truncated, info

    def _action(self, action: Any) -> NDArray[np.float64]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise InputError(f"action must be 2 numbers ({self.action_mode}), got shape "
                             f"{a.shape}")
        if not np.all(np.isfinite(a)):
            raise InputError(f"action must be finite, got {a.tolist()}")
        return np.clip(a, self.action_space.low, self.action_space.high)

    def _control(self) -> tuple[str, str | None]:
        """One cycle of the loop (`walker.runtime.loop`): the controller behind its safety
        layer, then the loop's gates; the command goes to the drives. (shield reason, gate)."""
        start = self.sim.time_s
        dt = start - self._last_start
        self._last_start = start
        out = decide_cycle(self._controller, self._inputs, self._rules, self._counters,
                           self.sim.command, start, dt, self._io.read_map_pose)
        rec = out.record
        return (rec.shield.reason if rec is not None and rec.shield is not None else "-"), out.gate

    # ---- reward ------------------------------------------------------------------------------
    def _reward(self, pose0: Any, effort_ns: float,
                mean_push_n: float) -> tuple[dict[str, float], bool]:
        sim, w = self.sim, self.reward_params
        pose = sim.ground_truth().pose
        exit_name = self.scenario.success.exit
        if exit_name is not None:
            distance = self._goal_distance()
            progress = self._distance - distance
            self._distance = distance
        else:
            along = ((pose.x_m - pose0.x_m) * math.cos(pose0.yaw_rad)
                     + (pose.y_m - pose0.y_m) * math.sin(pose0.yaw_rad))
            direction = np.sign(mean_push_n) if abs(mean_push_n) >= PUSH_SIGN_DEADBAND_N else 0
            progress = float(direction * along)
        threshold = w["clearance_threshold_m"]
        shortfall = (max(0.0, 1.0 - sim.last_clearance / threshold) if threshold > 0 else 0.0)
        collisions = self._all_collisions()
        new = collisions - self._collisions
        self._collisions = collisions
        terms = {
            "progress": w["progress_weight"] * progress,
            # 0.0 - x: a term that is zero is +0.0, not -0.0
            "clearance": 0.0 - w["clearance_weight"] * shortfall * _CYCLE_S,
            "effort": 0.0 - w["effort_weight"] * effort_ns,
            "collision": 0.0 - w["collision_penalty"] * new,
        }
        reached = (exit_name is not None
                   and self.scenario.goals[exit_name].contains(pose.x_m, pose.y_m))
        return terms, bool(new > 0 or reached or sim.fault is not None)

    def _goal_distance(self) -> float:
        exit_name = self.scenario.success.exit
        if exit_name is None:
            return 0.0
        pose = self.sim.ground_truth().pose
        return distance_to(self.scenario.goals[exit_name], pose.x_m, pose.y_m)

    def _person_collisions(self) -> int:
        people = self.sim.people
        return 0 if people is None else people.collisions

    def _all_collisions(self) -> int:
        return self.sim.collisions + self._person_collisions()

    def _pose(self) -> tuple[float, float, float]:
        p = self.sim.ground_truth().pose
        return (p.x_m, p.y_m, p.yaw_rad)

    # ---- observation -------------------------------------------------------------------------
    def _observation(self, inputs: CycleInputs) -> dict[str, NDArray[np.float32]]:
        now = self.sim.time_s
        scan = inputs.scan
        if scan is None:
            ranges = np.zeros(self.observation_space["scan"].shape, dtype=np.float32)
            age = now  # no scan since the reset
        else:
            r = scan.ranges.copy()
            r[np.isnan(r) | (r < 0)] = 0.0  # invalid, and -inf (too close)
            r = np.clip(r, 0.0, self._range_max)  # +inf (no return) -> range_max
            ranges = r.astype(np.float32)
            age = now - scan.stamp_s
        odom = inputs.odom or Odometry(now)
        odometry = np.clip([odom.x_m, odom.y_m, odom.yaw_rad, odom.v_mps, odom.omega_radps],
                           -self._odom_high, self._odom_high)
        return {
            "left_wrench": _wrench(inputs.left),
            "right_wrench": _wrench(inputs.right),
            "scan": ranges,
            "odometry": odometry.astype(np.float32),
            "scan_age_s": np.array([min(max(age, 0.0), self._age_high)], dtype=np.float32),
        }

    # ---- render and close --------------------------------------------------------------------
    def render(self) -> NDArray[np.uint8] | None:
        """A top-down image (H, W, 3): free white, walls dark, goal regions green, the exit
        darker, the robot's footprint red and its heading blue."""
        if self.render_mode != "rgb_array":
            return None
        occ = self.sim.occ_map
        scale = max(1, math.ceil(max(occ.shape) / 480))
        if self._base_image is None:
            self._base_image = self._map_image(scale)
        image = self._base_image.copy()
        robot = self.sim.robot
        if robot is not None and self._ready:
            x, y, yaw = self._pose()
            pts = footprint_points(robot.params, occ.resolution_m * scale / 2)
            c, s = math.cos(yaw), math.sin(yaw)
            mx, my = x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]
            _paint(image, occ, scale, mx, my, (220, 30, 30))
            ahead = np.linspace(0.0, 1.0, 40)  # beyond the frame's front
            _paint(image, occ, scale, x + c * ahead, y + s * ahead, (30, 60, 220))
        return image

    def _map_image(self, scale: int) -> NDArray[np.uint8]:
        occ = self.sim.occ_map
        h, w = occ.shape
        rows, cols = -(-h // scale), -(-w // scale)

        def blocks(a: NDArray[np.bool_]) -> NDArray[np.bool_]:
            padded = np.zeros((rows * scale, cols * scale), dtype=bool)
            padded[:h, :w] = a
            return padded.reshape(rows, scale, cols, scale).any(axis=(1, 3))

        image = np.full((rows, cols, 3), 255, dtype=np.uint8)
        image[blocks(occ.unknown)] = (170, 170, 170)
        r, c = np.mgrid[0:rows, 0:cols]
        gx, gy = occ.cell_to_world(r * scale + scale / 2 - 0.5, c * scale + scale / 2 - 0.5)
        for name, region in self.scenario.goals.items():
            inside = ((gx >= region.x_min) & (gx <= region.x_max)
                      & (gy >= region.y_min) & (gy <= region.y_max))
            image[inside] = (120, 200, 120) if name == self.scenario.success.exit else (
                200, 235, 200)
        image[blocks(occ.occupied)] = (40, 40, 40)
        return image[::-1].copy()  # row 0 of the map is its lowest y: the image's bottom

    def close(self) -> None:
        """Close the PyBullet client (safe to call twice)."""
        self.sim.close()
        self._ready = False


def _wrench(w: Wrench | None) -> NDArray[np.float32]:
    if w is None:
        return np.zeros(6, dtype=np.float32)
    return np.array([*w.force_n, *w.torque_nm], dtype=np.float32)


def _paint(image: NDArray[np.uint8], occ: Any, scale: int, x: NDArray[np.float64],
           y: NDArray[np.float64], colour: tuple[int, int, int]) -> None:
    """Colour the pixels under map-frame points (those off the map are left out)."""
    rows, cols = occ.world_to_cell(x, y)
    rows, cols = rows // scale, cols // scale
    h, w = image.shape[:2]
    keep = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    image[h - 1 - rows[keep], cols[keep]] = colour


for _id in (ENV_ID, SHORT_ID):
    if _id not in gym.registry:
        gym.register(id=_id, entry_point="walker.sim.gym_env:RollatorEnv")
