"""The simulated rollator: drive, handle forces, sensors and ground truth (SPEC 1-2, 10-11).

`SimRollator` loads the URDF generated from `RollatorParams` into a `SimWorld` and stands for
the i-Walk's hardware:

- Drive: the rear wheels are velocity-controlled (PyBullet VELOCITY_CONTROL, torque limit
  `motor_torque_limit_nm`). A command (u, omega) becomes wheel speeds
  `w_{l,r} = (u -/+ omega T/2) / r` (`walker.core.kinematics.DiffDrive`; both scaled by one factor
  when one exceeds `max_wheel_speed_radps`, keeping the curvature), which reach the motors
  through a first-order lag of time constant `velocity_loop_time_constant_s` standing for the
  drives' low-level velocity loop (thesis: too slow for abrupt motion). Casters are free.
- Unmotorised mode (`set_motorised(False)`): each drive holds velocity 0 with only
  `bearing_friction_nm` of torque, i.e. Coulomb bearing/gear friction; the viscous rolling
  resistance is the URDF joint damping, active in both modes. Pushed with a constant force F the
  robot then reaches `(F - F_c) / b_l` (`passive_dynamics`, closed form in
  `walker.sim.rollator_params`).
- Handle forces (`apply_handle_forces`): the user's hands, as external forces at the grip
  centres, re-applied before every physics step (PyBullet clears external forces after each);
  they reach the chassis through the fixed handle joints where the F/T sensors sit.
- Sensors at their own rates (`poll`), or on demand (`read_wrenches`, `read_odometry`,
  `read_scan`); ground truth, wall contacts and clearance for metrics.
- Lidar faults (`lidar_faults`, a scenario's NaN, blocked-window and dropout windows) act in
  the lidar's read path and in `poll`, so the controller gets them as from a faulty driver.

Frames: the map frame is the world frame; the robot frame has its origin at the rear-axle
midpoint (CONTRACTS.md); `Pose2D` poses are of that origin.

Known limit: standing still with the motors holding zero, Bullet's sequential-impulse solver
lets the robot creep in yaw by about 1e-4 rad/s (0.5 degree a minute) through the free caster
swivels; the encoders see it, so odometry and ground truth stay consistent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from walker.core.kinematics import DiffDrive
from walker.core.messages import Command, LaserScan, Odometry, Pose2D, Wrench
from walker.errors import InputError, SimulationError
from walker.sim.engine import RateTimer, SimEngine
from walker.sim.lidar_caster import WallCaster
from walker.sim.rollator_params import RollatorParams
from walker.sim.rollator_urdf import JOINT_NAMES, urdf_file
from walker.sim.scenario import LidarFault
from walker.sim.sensors import (
    HandleForceTorque,
    PlanarLidar,
    SensorConfig,
    Side,
    WheelOdometry,
    yaw_of,
)
from walker.sim.world import (
    GROUP_ROBOT_BODY,
    GROUP_ROBOT_WHEEL,
    MASK_ROBOT_BODY,
    MASK_ROBOT_WHEEL,
    SimWorld,
)

Vec3 = tuple[float, float, float]

# Contacts closer than this count as a collision (Bullet keeps points up to a few mm apart in
# its manifolds; only touching or penetrating ones are real contacts).
COLLISION_TOLERANCE_M = 1e-3

_ORIGIN = (0.0, 0.0, 0.0)

ORIGIN_POSE = Pose2D(0.0, 0.0, 0.0)
"""The map origin, heading +x: the default start pose."""


@dataclass(frozen=True)
class GroundTruth:
    """True state of the robot from the physics engine.

    Attributes:
        stamp_s: simulated time, s.
        pose: robot-frame origin (rear-axle midpoint) and heading in the map frame.
        v_mps: forward speed of the robot-frame origin (robot x), m/s.
        v_lateral_mps: sideways speed of the origin (robot y), m/s; non-zero only when the
            rear wheels skid.
        omega_radps: yaw rate, rad/s (positive left).
        wheel_speeds_radps: (left, right) actual wheel joint speeds, rad/s.
    """

    stamp_s: float
    pose: Pose2D
    v_mps: float
    v_lateral_mps: float
    omega_radps: float
    wheel_speeds_radps: tuple[float, float]


@dataclass(frozen=True)
class SensorReadings:
    """What `SimRollator.poll` found due; None for a sensor whose period has not elapsed.

    Attributes:
        wrenches: (left, right) handle F/T readings.
        odometry: wheel-encoder odometry.
        scan: lidar scan.
    """

    wrenches: tuple[Wrench, Wrench] | None = None
    odometry: Odometry | None = None
    scan: LaserScan | None = None


def _vec3(name: str, value: Vec3 | NDArray[np.float64]) -> Vec3:
    # Plain floats, not an array: this runs twice per physics step.
    try:
        x, y, z = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be three finite numbers (N), got {value!r}") from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise InputError(f"{name} must be three finite numbers (N), got {value!r}")
    return x, y, z


class SimRollator:
    """The rollator in a simulated world.

    Args:
        engine: the physics engine (and clock).
        world: the static scene; walls and floor are taken from it.
        pose: initial pose of the robot-frame origin in the map frame.
        params: geometry and physics (defaults: the i-Walk-like rollator).
        sensors: sensor rates, noise and options.
        rng: noise source for all sensors (each gets its own child stream, so adding a reading
            of one sensor never changes another's noise); None for exact readings.
        motorised: start with the drives on (True) or free-wheeling (False).
        lidar_faults: lidar faults to inject (a scenario's `lidar_faults`), on the simulation
            clock; `poll` withholds the scans of a dropout, the lidar alters the others.

    Raises:
        SimulationError: if the URDF cannot be loaded.
    """

    def __init__(
        self,
        engine: SimEngine,
        world: SimWorld,
        pose: Pose2D = ORIGIN_POSE,
        *,
        params: RollatorParams | None = None,
        sensors: SensorConfig | None = None,
        rng: np.random.Generator | None = None,
        motorised: bool = True,
        lidar_faults: Sequence[LidarFault] = (),
    ) -> None:
        self.engine = engine
        self.world = world
        self.params = params or RollatorParams()
        self.sensor_config = sensors or SensorConfig()
        self._cid = cid = engine.client_id
        prm = self.params
        # The driven axle: wheel speeds for commands, and the encoders' odometry.
        self.kinematics = DiffDrive(prm.rear_wheel_radius_m, prm.track_m)

        orn = p.getQuaternionFromEuler((0.0, 0.0, pose.yaw_rad))
        try:
            with urdf_file(prm) as path:
                # Without the flag PyBullet recomputes inertias from the collision shapes.
                self.body_id = p.loadURDF(str(path), (pose.x_m, pose.y_m, prm.axle_height_m),
                                          orn, flags=p.URDF_USE_INERTIA_FROM_FILE,
                                          physicsClientId=cid)
        except p.error as exc:
            raise SimulationError(f"cannot load the rollator URDF: {exc}") from exc
        body = self.body_id

        joints: dict[str, int] = {}
        links: dict[str, int] = {"base_link": -1}
        for j in range(p.getNumJoints(body, physicsClientId=cid)):
            info = p.getJointInfo(body, j, physicsClientId=cid)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
        self._joint = {role: joints[name] for role, name in JOINT_NAMES.items()}
        self._wheels = [self._joint["left_wheel"], self._joint["right_wheel"]]
        self._handles = (self._joint["left_handle"], self._joint["right_handle"])
        wheel_links = {links[n] for n in ("left_wheel", "right_wheel", "left_caster_wheel",
                                          "right_caster_wheel")}
        # Links that can touch a wall (the caster forks have no collision shape).
        self._body_links = tuple(sorted(
            link for link in set(links.values()) - wheel_links
            if p.getCollisionShapeData(body, link, physicsClientId=cid)))
        # How far those links reach from the robot-frame origin (at the start pose, at rest).
        x0, y0 = pose.x_m, pose.y_m
        self._body_extent_m = max(
            math.hypot(x - x0, y - y0)
            for link in self._body_links
            for lo, hi in [p.getAABB(body, link, physicsClientId=cid)]
            for x in (lo[0], hi[0]) for y in (lo[1], hi[1]))

        for link in links.values():
            p.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0,
                             physicsClientId=cid)
            if link in wheel_links:
                p.changeDynamics(body, link, lateralFriction=prm.wheel_friction,
                                 rollingFriction=0.0, spinningFriction=0.0,
                                 physicsClientId=cid)
                p.setCollisionFilterGroupMask(body, link, GROUP_ROBOT_WHEEL, MASK_ROBOT_WHEEL,
                                              physicsClientId=cid)
            else:
                p.changeDynamics(body, link, lateralFriction=prm.body_friction,
                                 physicsClientId=cid)
                p.setCollisionFilterGroupMask(body, link, GROUP_ROBOT_BODY, MASK_ROBOT_BODY,
                                              physicsClientId=cid)
        # PyBullet motorises every revolute joint by default; the casters must swivel and roll
        # freely (their resistance is the URDF joint damping).
        for role in ("left_swivel", "right_swivel", "left_caster", "right_caster"):
            p.setJointMotorControl2(body, self._joint[role], p.VELOCITY_CONTROL, force=0.0,
                                    physicsClientId=cid)

        # The base's PyBullet pose is its centre of mass; keep the offset to the robot frame.
        dyn = p.getDynamicsInfo(body, -1, physicsClientId=cid)
        self._inertial_pos, self._inertial_orn = dyn[3], dyn[4]
        self._inv_inertial = p.invertTransform(self._inertial_pos, self._inertial_orn)

        streams = rng.spawn(3) if rng is not None else [None, None, None]
        cfg = self.sensor_config
        grip_offset = (-prm.grip_length_m / 2, 0.0, 0.0)
        self.ft = HandleForceTorque(cid, body, self._handles, grip_offset, prm.handle_mass_kg,
                                    engine.config.gravity_mps2, cfg, streams[0])
        self.odometry = WheelOdometry(cid, body, (self._wheels[0], self._wheels[1]),
                                      self.kinematics, cfg, streams[1])
        self.lidar = PlanarLidar(cid, body, self._joint["lidar"], cfg.lidar, cfg.lidar_threads,
                                 streams[2], lidar_faults, walls=WallCaster.from_world(world))
        self._ft_hook = self.ft.needs_step_hook
        self._ft_timer = RateTimer(cfg.ft_rate_hz, engine.time_s)
        self._odom_timer = RateTimer(cfg.odometry_rate_hz, engine.time_s)
        self._scan_timer = RateTimer(cfg.lidar.rate_hz, engine.time_s)

        self._cmd_wheels = [0.0, 0.0]  # commanded wheel speeds, rad/s
        self._targets = [0.0, 0.0]  # lagged motor targets, rad/s
        self._motorised = motorised
        self._forces_local: tuple[Vec3, Vec3] = (_ORIGIN, _ORIGIN)
        self._forces_on = False
        self._apply_drive_mode()
        engine.add_pre_step(self._pre_step)
        self.odometry.reset(pose)

    # -- commands ----------------------------------------------------------------------------

    @property
    def motorised(self) -> bool:
        """Whether the drives follow commands (True) or free-wheel with bearing friction."""
        return self._motorised

    def set_motorised(self, on: bool) -> None:
        """Switch the drives on (follow `apply_command`) or off (passive, pushed by hand).

        Switching on starts the velocity loop from the wheels' current speeds (bumpless).
        """
        on = bool(on)
        if on == self._motorised:
            return
        self._motorised = on
        if on:
            self._targets = list(self.wheel_speeds())
        self._apply_drive_mode()

    def apply_command(self, command: Command) -> None:
        """Set the base velocity command (held until the next one).

        Args:
            command: forward speed u (m/s) and yaw rate omega (rad/s) of the robot frame.
                Ignored by the drives while unmotorised (kept for when they switch on). Wheel
                speeds beyond `max_wheel_speed_radps` scale both wheels down by one factor
                (`walker.core.kinematics.saturate`), so the robot drives the commanded arc.

        Raises:
            InputError: a non-finite command.
        """
        left, right = self.kinematics.wheel_speeds(command.u_mps, command.omega_radps,
                                                   self.params.max_wheel_speed_radps)
        self._cmd_wheels = [left, right]

    @property
    def commanded_wheel_speeds(self) -> tuple[float, float]:
        """(left, right) wheel speeds the last command asks for, rad/s (after saturation)."""
        return self._cmd_wheels[0], self._cmd_wheels[1]

    @property
    def motor_targets(self) -> tuple[float, float]:
        """(left, right) lagged velocity targets currently given to the motors, rad/s."""
        return self._targets[0], self._targets[1]

    def apply_handle_forces(self, left_xyz: Vec3 | NDArray[np.float64],
                            right_xyz: Vec3 | NDArray[np.float64]) -> None:
        """Set the hand forces on the two grips (held until changed).

        Args:
            left_xyz, right_xyz: force on each grip centre in the robot frame (x forward, y left,
                z up), N. A push forward is +x; leaning on the handles is -z.
        """
        left = _vec3("left handle force", left_xyz)
        right = _vec3("right handle force", right_xyz)
        self._forces_local = (left, right)
        self._forces_on = any(left) or any(right)
        self.ft.set_applied_forces(left, right)

    def set_sensor_offset(self, side: Side, force_n: Vec3 = (0.0, 0.0, 0.0),
                          torque_nm: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """Offset one handle sensor's readings (sensor frame): a grip bias (SPEC 2)."""
        self.ft.set_offset(side, force_n, torque_nm)

    # -- per physics step --------------------------------------------------------------------

    def _apply_drive_mode(self) -> None:
        prm = self.params
        if self._motorised:
            self._send_targets()
        else:
            p.setJointMotorControlArray(self.body_id, self._wheels, p.VELOCITY_CONTROL,
                                        targetVelocities=[0.0, 0.0],
                                        forces=[prm.bearing_friction_nm] * 2,
                                        physicsClientId=self._cid)

    def _send_targets(self) -> None:
        tau = self.params.motor_torque_limit_nm
        p.setJointMotorControlArray(self.body_id, self._wheels, p.VELOCITY_CONTROL,
                                    targetVelocities=self._targets, forces=[tau, tau],
                                    physicsClientId=self._cid)

    def _pre_step(self, dt: float) -> None:
        if self._ft_hook:
            self.ft.before_step(dt)
        if self._motorised:
            cmd, tgt = self._cmd_wheels, self._targets
            if cmd[0] != tgt[0] or cmd[1] != tgt[1]:
                a = 1.0 - math.exp(-dt / self.params.velocity_loop_time_constant_s)
                for i in (0, 1):
                    err = cmd[i] - tgt[i]
                    # Snap when the remaining error is negligible, so converged targets stop
                    # costing a motor-command call every step.
                    tgt[i] = cmd[i] if abs(err) < 1e-6 else tgt[i] + a * err
                self._send_targets()
        if self._forces_on:
            # LINK_FRAME: the force is in the grip's axes (parallel to the robot frame) and the
            # position (0, 0, 0) is the grip's centre of mass, where the hand holds it.
            cid, body = self._cid, self.body_id
            for link, force in zip(self._handles, self._forces_local, strict=True):
                p.applyExternalForce(body, link, force, _ORIGIN, p.LINK_FRAME,
                                     physicsClientId=cid)

    # -- sensors -----------------------------------------------------------------------------

    def read_wrenches(self) -> tuple[Wrench, Wrench]:
        """Sample both handle F/T sensors now: (left, right), sensor frames, N and N·m."""
        return self.ft.read(self.engine.time_s)

    def read_odometry(self) -> Odometry:
        """Sample the wheel encoders now (integrates the odometry pose since the last read)."""
        return self.odometry.read(self.engine.time_s)

    def read_scan(self) -> LaserScan:
        """Take a lidar scan now (NaN and blocked faults apply; a dropout does not: an
        on-demand read is a test's look at the sensor, not the driver's stream)."""
        return self.lidar.read(self.engine.time_s)

    def poll(self) -> SensorReadings:
        """Read every sensor whose period has elapsed on the simulation clock.

        Call after every physics step (or at least as often as the fastest sensor) so each
        sensor fires at its own rate: F/T and odometry at 100 Hz, lidar at 40 Hz by default.
        Inside a lidar dropout the scan is taken (so the noise stream does not shift) but not
        delivered: `scan` stays None, as from a driver that has gone quiet.
        """
        t = self.engine.time_s
        wrenches = self.ft.read(t) if self._ft_timer.due(t) else None
        odom = self.odometry.read(t) if self._odom_timer.due(t) else None
        scan = self.lidar.read(t) if self._scan_timer.due(t) else None
        if scan is not None and not self.lidar.delivers(t):
            scan = None
        return SensorReadings(wrenches, odom, scan)

    # -- ground truth ------------------------------------------------------------------------

    def _base_frame(self) -> tuple[tuple[float, float, float],
                                   tuple[float, float, float, float]]:
        com_pos, com_orn = p.getBasePositionAndOrientation(self.body_id,
                                                           physicsClientId=self._cid)
        return p.multiplyTransforms(com_pos, com_orn, *self._inv_inertial)

    def pose(self) -> Pose2D:
        """Robot-frame origin (rear-axle midpoint) and heading in the map frame."""
        pos, orn = self._base_frame()
        return Pose2D(pos[0], pos[1], yaw_of(orn))

    def tilt_rad(self) -> float:
        """Angle between the robot's up axis and the world's: 0 upright, pi/2 on its side."""
        _, orn = self._base_frame()
        m = p.getMatrixFromQuaternion(orn)
        return math.acos(max(-1.0, min(1.0, m[8])))

    def lidar_pose(self) -> Pose2D:
        """Lidar scan origin and heading in the map frame."""
        return self.lidar.pose()

    def wheel_speeds(self) -> tuple[float, float]:
        """(left, right) actual wheel joint speeds, rad/s."""
        (_, wl, _, _), (_, wr, _, _) = p.getJointStates(self.body_id, self._wheels,
                                                        physicsClientId=self._cid)
        return wl, wr

    def ground_truth(self) -> GroundTruth:
        """Pose and velocities of the robot frame from the physics state."""
        cid, body = self._cid, self.body_id
        com_pos, com_orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        pos, orn = p.multiplyTransforms(com_pos, com_orn, *self._inv_inertial)
        lin, ang = p.getBaseVelocity(body, physicsClientId=cid)  # of the COM, world frame
        # Horizontal velocity of the axle midpoint: v_com + w x (p_origin - p_com).
        rx, ry, rz = pos[0] - com_pos[0], pos[1] - com_pos[1], pos[2] - com_pos[2]
        vx = lin[0] + ang[1] * rz - ang[2] * ry
        vy = lin[1] + ang[2] * rx - ang[0] * rz
        yaw = yaw_of(orn)
        c, s = math.cos(yaw), math.sin(yaw)
        return GroundTruth(
            stamp_s=self.engine.time_s,
            pose=Pose2D(pos[0], pos[1], yaw),
            v_mps=c * vx + s * vy,
            v_lateral_mps=-s * vx + c * vy,
            omega_radps=ang[2],
            wheel_speeds_radps=self.wheel_speeds(),
        )

    def wall_contacts(self) -> int:
        """Number of contact points between the robot and the walls (touching or penetrating)."""
        is_wall = self.world.is_wall
        return sum(1 for c in p.getContactPoints(bodyA=self.body_id, physicsClientId=self._cid)
                   if is_wall(c[2]) and c[8] <= COLLISION_TOLERANCE_M)

    def in_collision(self) -> bool:
        """Whether the robot touches a wall after the last physics step."""
        return self.wall_contacts() > 0

    def min_clearance(self, max_distance_m: float = 1.0) -> float:
        """Smallest distance between the robot's body (chassis, handles, lidar) and any wall.

        The wheels are inside the chassis footprint and are left out, as they are for wall
        contacts (`walker.sim.world` collision groups).

        Args:
            max_distance_m: search radius, m; farther walls are not looked at.

        Returns:
            Distance in metres (<= 0 when touching or penetrating), `inf` if no wall is within
            `max_distance_m`.
        """
        cid, body = self._cid, self.body_id
        pose = self.pose()
        reach = max_distance_m + max(1.0, self._body_extent_m)  # plus the robot's own extent
        if not self.world.occ_map.any_occupied_near(pose.x_m, pose.y_m, reach):
            return math.inf  # the walls are the map's occupied cells: none within reach
        best = math.inf
        for wall in self.world.walls_near((pose.x_m, pose.y_m), reach):
            # One query per link: asking for the whole body would also run the wheels.
            for link in self._body_links:
                for c in p.getClosestPoints(body, wall, max_distance_m, linkIndexA=link,
                                            physicsClientId=cid):
                    best = min(best, c[8])
        return best

    # -- lifetime ----------------------------------------------------------------------------

    def reset(self, pose: Pose2D) -> None:
        """Teleport to `pose` at rest: zero velocities, wheel angles, lag, forces; odometry and
        sensor schedules restart from here."""
        cid, body = self._cid, self.body_id
        orn = p.getQuaternionFromEuler((0.0, 0.0, pose.yaw_rad))
        com_pos, com_orn = p.multiplyTransforms((pose.x_m, pose.y_m, self.params.axle_height_m),
                                                orn, self._inertial_pos, self._inertial_orn)
        p.resetBasePositionAndOrientation(body, com_pos, com_orn, physicsClientId=cid)
        p.resetBaseVelocity(body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), physicsClientId=cid)
        for j in range(p.getNumJoints(body, physicsClientId=cid)):
            p.resetJointState(body, j, 0.0, 0.0, physicsClientId=cid)
        self._cmd_wheels = [0.0, 0.0]
        self._targets = [0.0, 0.0]
        self.apply_handle_forces((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._apply_drive_mode()
        self.odometry.reset(pose)
        self.ft.reset()
        t = self.engine.time_s
        for timer in (self._ft_timer, self._odom_timer, self._scan_timer):
            timer.reset(t)

    def remove(self) -> None:
        """Take the robot out of the simulation (its pre-step hook and its body)."""
        self.engine.remove_pre_step(self._pre_step)
        if not self.engine.closed:
            p.removeBody(self.body_id, physicsClientId=self._cid)
