"""Simulated sensors of the rollator: handle F/T, wheel odometry, planar lidar (SPEC 2, 10-11).

Each sensor reads the PyBullet state of one robot and returns the message the real device would
send (`walker.core.messages`), with its own noise drawn from a `numpy.random.Generator`; without a
generator the readings are exact. Rates are the caller's business (`SensorConfig` holds the
nominal ones and `walker.sim.engine.RateTimer` schedules them).

Handle F/T (Bota SensONE-like), sign conventions. Each sensor sits at the joint between the
chassis and a grip and measures the wrench the grip side exerts on the chassis side, expressed in
the sensor frame about the sensor origin. The sensor is mounted with

    sensor +Z = robot +x (forward, along the grip axis)
    sensor +Y = robot -z (down)
    sensor +X = robot -y (to the right)

so a user pushing the handle forward reads +Z (SPEC 2: push axis fz, sign +1), and a hand resting
on or pressing down on the grip reads +Y (grip axis fy). An inward (towards the robot's centre)
squeeze reads +X on the left and -X on the right handle. At rest the grip's own weight
(0.4 kg -> 3.92 N) reads +Y, and its lever arm behind the sensor a torque about X: a real static
bias that the controller's tare removes. Accelerating the robot adds the grip's inertial load
(-m a), as on the real sensor.

Source of the F/T wrench: PyBullet's joint reaction (`enableJointForceTorqueSensor`) is exact at
rest but, in PyBullet 3.2.7, carries an error that grows with the square of the speed while the
wheels spin (about +0.7 N push and -1.0 N grip at a steady 1 m/s), a known weakness of
Bullet's Featherstone joint feedback. The default source (`FtSource` "newton_euler") therefore
evaluates the same joint wrench by Newton-Euler on the grip: applied hand force + wall contacts
on the grip + weight - m a, with the acceleration of the grip's centre over the latest physics
step (velocities recorded before each step, `before_step`). The two agree to a few
hundredths of a newton at rest, in quasi-static pushing and with a wall pressing on the grips
(tests check it); `ft_source="reaction"` keeps the raw joint reaction.
The grip's rotational inertia (I alpha + w x I w, below 1e-3 N·m here) is left out.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from walker.core.config import LidarConfig
from walker.core.kinematics import DiffDrive
from walker.core.messages import LaserScan, Odometry, Pose2D, Wrench
from walker.errors import ConfigError
from walker.sim.lidar_caster import PrismSource, WallCaster
from walker.sim.scenario import LidarFault
from walker.sim.world import RAY_MASK_LIDAR
from walker.world.beam_model import reported_ranges

Vec3 = tuple[float, float, float]
_OBJECT = operator.itemgetter(0)
_FRACTION = operator.itemgetter(2)
FtSource = Literal["newton_euler", "reaction"]
LidarCaster = Literal["auto", "walls", "bullet"]
Side = Literal["left", "right"]

SENSOR_FROM_HANDLE: NDArray[np.float64] = np.array(
    [[0.0, -1.0, 0.0],
     [0.0, 0.0, -1.0],
     [1.0, 0.0, 0.0]]
)
"""Rotation from the handle link frame (parallel to the robot frame) to the F/T sensor frame:
rows are the sensor's X, Y, Z axes expressed in the robot frame (module docstring). A signed
permutation, which `HandleForceTorque` applies as index picks."""

# (robot axis, sign) for each sensor axis: sensor_k = sign * robot[axis].
_SENSOR_AXES: tuple[tuple[int, float], ...] = tuple(
    (int(np.argmax(np.abs(row))), float(row[np.argmax(np.abs(row))])) for row in SENSOR_FROM_HANDLE
)


@dataclass(frozen=True)
class SensorConfig:
    """Rates, noise and options of the simulated sensors (SPEC 11 hardware).

    Attributes:
        ft_rate_hz: F/T sample rate (SensONE at 100 Hz).
        ft_force_noise_std_n: white noise per force axis, N.
        ft_torque_noise_std_nm: white noise per torque axis, N·m.
        ft_source: how the joint wrench is evaluated (module docstring).
        odometry_rate_hz: encoder odometry rate (100 Hz on the i-Walk).
        odometry_speed_noise_std_mps: white noise on the reported forward speed, m/s.
        odometry_yaw_rate_noise_std_radps: white noise on the reported yaw rate, rad/s.
        lidar: beam geometry, range limits, noise and rate of the lidar (UST-20LX).
        lidar_threads: threads for PyBullet's batched ray test (0 lets Bullet decide). One
            1081-beam scan of a shipped map takes about 1 ms with 1, 2 or Bullet's choice of
            threads on a two-core machine (`benchmarks/bench_sim_engine.py`): the per-call
            overhead dominates, so the default stays single-threaded and leaves the other core
            to the controller.
    """

    ft_rate_hz: float = 100.0
    ft_force_noise_std_n: float = 0.1
    ft_torque_noise_std_nm: float = 0.005
    ft_source: FtSource = "newton_euler"
    odometry_rate_hz: float = 100.0
    odometry_speed_noise_std_mps: float = 0.002
    odometry_yaw_rate_noise_std_radps: float = 0.005
    lidar: LidarConfig = field(default_factory=LidarConfig)
    lidar_threads: int = 1

    def __post_init__(self) -> None:
        for name in ("ft_rate_hz", "odometry_rate_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"sensors.{name} must be > 0, got {v!r}")
        for name in ("ft_force_noise_std_n", "ft_torque_noise_std_nm",
                     "odometry_speed_noise_std_mps", "odometry_yaw_rate_noise_std_radps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"sensors.{name} must be >= 0, got {v!r}")
        if self.ft_source not in ("newton_euler", "reaction"):
            raise ConfigError(
                f"sensors.ft_source must be 'newton_euler' or 'reaction', got {self.ft_source!r}"
            )
        if not (isinstance(self.lidar_threads, int) and self.lidar_threads >= 0):
            raise ConfigError(f"sensors.lidar_threads must be an integer >= 0, got "
                              f"{self.lidar_threads!r}")


def _rotation(quaternion: tuple[float, float, float, float]) -> NDArray[np.float64]:
    return np.array(p.getMatrixFromQuaternion(quaternion), dtype=np.float64).reshape(3, 3)


def yaw_of(quaternion: tuple[float, float, float, float]) -> float:
    """Heading (rad, about world z) of an (x, y, z, w) quaternion."""
    x, y, z, w = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class HandleForceTorque:
    """The two handle F/T sensors of one robot.

    Args:
        client_id: PyBullet client.
        body_id: the robot.
        joints: (left, right) fixed handle joint indices (= handle link indices).
        grip_offset_m: grip centre (where forces are applied) relative to the sensor origin, in
            the handle frame, m.
        handle_mass_kg: mass of each grip.
        gravity_mps2: gravity magnitude (along world -z).
        config: noise and source settings.
        rng: noise source; None for exact readings.
    """

    def __init__(self, client_id: int, body_id: int, joints: tuple[int, int],
                 grip_offset_m: Vec3, handle_mass_kg: float, gravity_mps2: float,
                 config: SensorConfig, rng: np.random.Generator | None) -> None:
        self._cid = client_id
        self._body = body_id
        self._joints = joints
        self._offset: Vec3 = tuple(float(v) for v in grip_offset_m)  # type: ignore[assignment]
        self._mass = float(handle_mass_kg)
        self._gravity = float(gravity_mps2)
        self.config = config
        self._rng = rng
        self._noise_std = np.array([config.ft_force_noise_std_n] * 3
                                   + [config.ft_torque_noise_std_nm] * 3)
        zero: Vec3 = (0.0, 0.0, 0.0)
        self._applied: list[Vec3] = [zero, zero]
        self._sensor_offset: dict[str, tuple[Vec3, Vec3]] = {"left": (zero, zero),
                                                             "right": (zero, zero)}
        # Grip COM velocities (world) just before the latest physics step, and that step's dt.
        self._prev_vel: tuple[Vec3, Vec3] | None = None
        self._step_dt = 0.0
        for j in joints:
            p.enableJointForceTorqueSensor(body_id, j, 1, physicsClientId=client_id)

    def set_applied_forces(self, left_n: Vec3, right_n: Vec3) -> None:
        """Tell the sensors the hand forces applied at the grip centres (grip axes = robot
        axes, N)."""
        self._applied = [_as_vec3(left_n), _as_vec3(right_n)]

    def set_offset(self, side: Side, force_n: Vec3 = (0.0, 0.0, 0.0),
                   torque_nm: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """Add a constant offset to one sensor's readings (sensor frame), e.g. a grip bias.

        SPEC 2: gripping shifts a sensor's bias by a different amount each time; a scenario draws
        one per grip and sets it here. Zeros remove it.
        """
        if side not in ("left", "right"):
            raise ConfigError(f"handle side must be 'left' or 'right', got {side!r}")
        self._sensor_offset[side] = (_as_vec3(force_n), _as_vec3(torque_nm))

    @property
    def needs_step_hook(self) -> bool:
        """Whether `before_step` must run before every physics step (Newton-Euler source)."""
        return self.config.ft_source == "newton_euler"

    def before_step(self, dt: float) -> None:
        """Record the grip velocities before a physics step (for the grip acceleration)."""
        states = p.getLinkStates(self._body, self._joints, computeLinkVelocity=1,
                                 physicsClientId=self._cid)
        self._prev_vel = (states[0][6], states[1][6])
        self._step_dt = dt

    def reset(self) -> None:
        """Forget the recorded velocities (after a teleport)."""
        self._prev_vel = None

    def read(self, stamp_s: float) -> tuple[Wrench, Wrench]:
        """Sample both sensors.

        Args:
            stamp_s: simulated time of the sample, s.

        Returns:
            (left, right) wrenches in each sensor's frame (module docstring), N and N·m.
        """
        newton_euler = self.config.ft_source != "reaction"
        if newton_euler:
            # One query each for both grips' link states and the robot's contacts: PyBullet's
            # per-call cost, not the arithmetic, is what a 100 Hz read pays.
            states = p.getLinkStates(self._body, self._joints, computeLinkVelocity=1,
                                     physicsClientId=self._cid)
            contacts = p.getContactPoints(bodyA=self._body, physicsClientId=self._cid)
        noise = (None if self._rng is None
                 else self._rng.normal(0.0, 1.0, 12).reshape(2, 6) * self._noise_std)
        out = []
        for i, side in enumerate(("left", "right")):
            if newton_euler:
                joint = self._joints[i]
                force, torque = self._from_newton_euler(
                    i, states[i], [c for c in contacts if c[3] == joint])
            else:
                force, torque = self._from_reaction(self._joints[i])
            f_off, t_off = self._sensor_offset[side]
            values = ([sign * force[axis] + f_off[k]
                       for k, (axis, sign) in enumerate(_SENSOR_AXES)]
                      + [sign * torque[axis] + t_off[k]
                         for k, (axis, sign) in enumerate(_SENSOR_AXES)])
            if noise is not None:
                values = (np.asarray(values) + noise[i]).tolist()
            out.append(Wrench(stamp_s, (values[0], values[1], values[2]),
                              (values[3], values[4], values[5])))
        return out[0], out[1]

    def _from_reaction(self, joint: int) -> tuple[Vec3, Vec3]:
        # PyBullet reports the wrench the chassis exerts on the grip, in the grip's link frame,
        # about the grip's centre of mass; the sensor measures the opposite, about its origin.
        r = p.getJointState(self._body, joint, physicsClientId=self._cid)[2]
        force = (-r[0], -r[1], -r[2])
        arm = _cross(self._offset, force)
        return force, (arm[0] - r[3], arm[1] - r[4], arm[2] - r[5])

    def _from_newton_euler(self, i: int, state: Sequence[Any],
                           contacts: Sequence[Sequence[Any]]) -> tuple[Vec3, Vec3]:
        """Grip `i`'s load from its link state (with velocities) and its contact points."""
        rot = p.getMatrixFromQuaternion(state[5])  # grip frame -> world, row-major
        ax = ay = az = 0.0
        if self._prev_vel is not None and self._step_dt > 0:
            # Acceleration over the latest physics step: what the grip's inertia felt.
            v, v0 = state[6], self._prev_vel[i]
            ax, ay, az = ((v[0] - v0[0]) / self._step_dt, (v[1] - v0[1]) / self._step_dt,
                          (v[2] - v0[2]) / self._step_dt)
        # Load the grip passes to the chassis: hand force + weight - m a, all at the grip
        # centre, plus any wall contacts on the grip; in grip axes (R^T of the world vector).
        m = self._mass
        body = _rot_t(rot, (-m * ax, -m * ay, -m * (self._gravity + az)))
        hand = self._applied[i]
        force = (hand[0] + body[0], hand[1] + body[1], hand[2] + body[2])
        torque = _cross(self._offset, force)
        sensor = state[4]
        for c in contacts:
            # contactNormalOnB points from B to A: the normal force on the grip is along it.
            n, d1, d2 = c[7], c[11], c[13]
            f_w = tuple(c[9] * n[k] + c[10] * d1[k] + c[12] * d2[k] for k in range(3))
            f_c = _rot_t(rot, f_w)  # type: ignore[arg-type]
            arm = _rot_t(rot, (c[5][0] - sensor[0], c[5][1] - sensor[1], c[5][2] - sensor[2]))
            t_c = _cross(arm, f_c)
            force = (force[0] + f_c[0], force[1] + f_c[1], force[2] + f_c[2])
            torque = (torque[0] + t_c[0], torque[1] + t_c[1], torque[2] + t_c[2])
        return force, torque


def _as_vec3(v: Vec3 | NDArray[np.float64]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _cross(a: Vec3, b: Vec3) -> Vec3:
    # Plain floats: numpy's per-call overhead dominates for 3-vectors at 100 Hz.
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _rot_t(rot: tuple[float, ...], v: Vec3) -> Vec3:
    """R^T v for a row-major 3x3 rotation R (world <- link): a world vector in link axes."""
    return (rot[0] * v[0] + rot[3] * v[1] + rot[6] * v[2],
            rot[1] * v[0] + rot[4] * v[1] + rot[7] * v[2],
            rot[2] * v[0] + rot[5] * v[1] + rot[8] * v[2])


class WheelOdometry:
    """Encoder odometry from the two driven wheels (100 Hz on the i-Walk).

    Speeds come from the wheel joint velocities (what the drives report), the pose from the
    change of the wheel angles since the previous sample, integrated along an arc. A wheel that
    slips turns without moving the robot, so the odometry drifts from the ground truth exactly as
    the real one does.

    Args:
        client_id: PyBullet client.
        body_id: the robot.
        joints: (left, right) driven wheel joint indices.
        kinematics: the driven axle (wheel radius, track).
        config: noise settings.
        rng: noise source for the speeds; None for exact readings.
    """

    def __init__(self, client_id: int, body_id: int, joints: tuple[int, int],
                 kinematics: DiffDrive, config: SensorConfig,
                 rng: np.random.Generator | None) -> None:
        self._cid = client_id
        self._body = body_id
        self._joints = list(joints)
        self._kinematics = kinematics
        self.config = config
        self._rng = rng
        self._angles = (0.0, 0.0)
        self._pose = (0.0, 0.0, 0.0)

    def reset(self, pose: Pose2D) -> None:
        """Start integrating from `pose` (the odometry frame is the map frame at that instant)."""
        states = p.getJointStates(self._body, self._joints, physicsClientId=self._cid)
        self._angles = (states[0][0], states[1][0])
        self._pose = (pose.x_m, pose.y_m, pose.yaw_rad)

    def read(self, stamp_s: float) -> Odometry:
        """Sample the encoders.

        Args:
            stamp_s: simulated time of the sample, s.

        Returns:
            Odometry: v (m/s, forward) and omega (rad/s, left positive) from the wheel speeds,
            and the integrated pose in the odometry frame.
        """
        (al, wl, _, _), (ar, wr, _, _) = p.getJointStates(self._body, self._joints,
                                                          physicsClientId=self._cid)
        ds, dyaw = self._kinematics.twist(al - self._angles[0], ar - self._angles[1])
        self._angles = (al, ar)
        x, y, yaw = self._pose
        # Exact for a constant-curvature arc between samples: chord along the mean heading.
        chord = ds if abs(dyaw) < 1e-9 else 2.0 * ds / dyaw * math.sin(0.5 * dyaw)
        x += chord * math.cos(yaw + 0.5 * dyaw)
        y += chord * math.sin(yaw + 0.5 * dyaw)
        yaw = math.remainder(yaw + dyaw, 2.0 * math.pi)
        self._pose = (x, y, yaw)
        v, omega = self._kinematics.twist(wl, wr)
        if self._rng is not None:
            v += float(self._rng.normal(0.0, self.config.odometry_speed_noise_std_mps))
            omega += float(self._rng.normal(0.0, self.config.odometry_yaw_rate_noise_std_radps))
        return Odometry(stamp_s, v, omega, x, y, yaw)


class PlanarLidar:
    """A planar scanning lidar on one link (UST-20LX).

    Beams start at the lidar link origin and follow its orientation (a pitching robot tilts the
    scan plane, so beams climb or sink and may pass over or under a wall); they hit walls only
    and people (`RAY_MASK_LIDAR`). Two casters give the distance to the first hit along each
    beam:

    - ``"walls"``: `walker.sim.lidar_caster.WallCaster`, exact ray casting against the world's
      static box walls in numpy, at a cost set by the walls within range, not by the map:
      5 to 6 times less than PyBullet's per 1081-beam scan on the shipped maps and on a dense
      100 m building (`benchmarks/bench_lidar.py`). Its distances equal `rayTestBatch`'s on
      the wall mesh to 1e-12 m, grazing beams included (tests/sim/test_lidar_caster.py).
    - ``"bullet"``: PyBullet's batched ray test, which sees every body in the world.
    - ``"auto"`` (default): the wall caster while the physics client holds only bodies it
      accounts for (the floor, friction patches, the walls, this robot, and the people and
      boxes handed over by `add_people` and `add_boxes`), PyBullet otherwise (e.g. after a test
      adds a body of its own), and always without `walls`; checked at every scan.

    The hit distances become ranges by the beam model the grid ray caster uses
    (`walker.world.beam_model.reported_ranges`, REP 117): `inf`
    for no return within range_max, `-inf` for a hit closer than range_min (too close to
    measure); one noise draw per beam, whichever caster ran, returns clipped to
    [range_min, range_max]. NaN (an invalid reading) comes only from the faults.

    Faults (`walker.sim.scenario.LidarFault`) act on the scans stamped inside their windows,
    after the noise, so the noise stream is the same with and without them: "nan" makes every
    beam NaN, "blocked" every beam of its sector `-inf`, both applied in the order given;
    "dropout" withholds the scan (`delivers`), which the robot's `poll` honours.

    Args:
        client_id: PyBullet client.
        body_id: the robot.
        link: lidar link index.
        config: beam geometry and noise.
        threads: `numThreads` for `rayTestBatch`.
        rng: noise source; None for exact ranges.
        faults: lidar faults to inject, on the simulation clock of the scan stamps.
        caster: "auto", "walls" or "bullet" (above); settable later as `caster`.
        walls: the world's walls (`WallCaster.from_world`); None leaves only PyBullet's ray
            test ("walls" is then refused).

    Attributes:
        last_source: which caster gave the latest scan, "walls" or "bullet" (None before the
            first).
    """

    def __init__(self, client_id: int, body_id: int, link: int, config: LidarConfig,
                 threads: int, rng: np.random.Generator | None,
                 faults: Sequence[LidarFault] = (), *, caster: LidarCaster = "auto",
                 walls: WallCaster | None = None) -> None:
        self._cid = client_id
        self._body = body_id
        self._link = link
        self.config = config
        self._threads = threads
        self._rng = rng
        angles = config.angle_min_rad + config.angle_increment_rad * np.arange(config.n_beams)
        self._angles = angles
        # Unit beam directions in the lidar frame; rotated into the world per scan.
        self._dirs_local = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)],
                                    axis=1)
        self._ends_local = config.range_max_m * self._dirs_local
        self._from = np.empty((config.n_beams, 3))
        self.faults = tuple(faults)
        self.caster = caster
        self._walls: WallCaster | None = walls
        self._boxes: list[WallCaster] = []  # boxes that appeared (SPEC 15)
        self._people: PrismSource | None = None
        self._covers_all = False  # the casters account for every body in the client
        self._n_bodies = -1  # body count when `_walls` and `_covers_all` were last settled
        self.last_source: Literal["walls", "bullet"] | None = None

    @property
    def caster(self) -> LidarCaster:
        """"auto", "walls" or "bullet" (class docstring); settable."""
        return self._caster

    @caster.setter
    def caster(self, caster: LidarCaster) -> None:
        if caster not in ("auto", "walls", "bullet"):
            raise ConfigError(f"lidar caster must be 'auto', 'walls' or 'bullet', got {caster!r}")
        self._caster: LidarCaster = caster
        self._n_bodies = -1  # settle the wall caster again at the next scan

    def add_boxes(self, boxes: WallCaster) -> None:
        """Cast against these boxes too (a box that appeared, `walker.sim.obstacles`); their
        bodies are accounted for from now on."""
        self._boxes.append(boxes)
        self._n_bodies = -1

    def add_people(self, people: PrismSource) -> None:
        """Cast against these people too, at their places at each scan (`walker.sim.people`);
        their bodies are accounted for."""
        self._people = people
        self._n_bodies = -1

    @property
    def faults(self) -> tuple[LidarFault, ...]:
        """The injected faults (settable: a test or a scenario may change them mid-run)."""
        return self._faults

    @faults.setter
    def faults(self, faults: Sequence[LidarFault]) -> None:
        self._faults = tuple(faults)
        # Beam masks of the "blocked" faults, computed once: a scan only looks them up.
        self._sector_masks = [self._sector_mask(f) for f in self._faults]

    def _sector_mask(self, fault: LidarFault) -> NDArray[np.bool_] | None:
        """Beams a "blocked" fault covers (None: every beam, or not a "blocked" fault)."""
        if fault.kind != "blocked" or not fault.sector_rad:
            return None
        a_min, a_max = fault.sector_rad
        return (self._angles >= a_min) & (self._angles <= a_max)

    def delivers(self, stamp_s: float) -> bool:
        """Whether a scan stamped `stamp_s` reaches the driver (not inside a dropout)."""
        return not any(f.kind == "dropout" and f.active(stamp_s) for f in self._faults)

    def _inject(self, ranges: NDArray[np.float64], stamp_s: float) -> None:
        """Apply the "nan" and "blocked" faults active at `stamp_s` to a scan, in place."""
        for fault, mask in zip(self._faults, self._sector_masks, strict=True):
            if not fault.active(stamp_s) or fault.kind == "dropout":
                continue
            value = math.nan if fault.kind == "nan" else -math.inf
            if mask is None:
                ranges[:] = value
            else:
                ranges[mask] = value

    def pose(self) -> Pose2D:
        """Lidar frame in the map frame (position of the scan origin, heading)."""
        state = p.getLinkState(self._body, self._link, physicsClientId=self._cid)
        pos = state[4]
        return Pose2D(pos[0], pos[1], yaw_of(state[5]))

    def rays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The beams of a scan taken now: origin (3,) and unit directions (n_beams, 3), world
        frame (the lidar link's origin and orientation)."""
        origin, rot = self._frame()
        return origin, self._dirs_local @ rot.T

    def _frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        state = p.getLinkState(self._body, self._link, physicsClientId=self._cid)
        return np.asarray(state[4], dtype=np.float64), _rotation(state[5])

    def _wall_caster(self) -> WallCaster | None:
        """The wall caster if this scan may use it (the `caster` rules), else None."""
        if self._caster == "bullet":
            return None
        n = p.getNumBodies(physicsClientId=self._cid)
        if n != self._n_bodies and self._walls is not None:
            self._n_bodies = n
            ids = {p.getBodyUniqueId(i, physicsClientId=self._cid) for i in range(n)}
            known = self._walls.bodies | {self._body}
            for boxes in self._boxes:
                known |= boxes.bodies
            if self._people is not None:
                known |= self._people.bodies
            self._covers_all = ids <= known
        if self._caster == "auto" and not self._covers_all:
            return None
        if self._walls is None:
            raise ConfigError("lidar caster 'walls': the lidar was given no walls "
                              "(WallCaster.from_world)")
        return self._walls

    def read(self, stamp_s: float) -> LaserScan:
        """Take one scan.

        Args:
            stamp_s: simulated time of the scan, s.

        Returns:
            `LaserScan` with the `LidarConfig` geometry, ranges in metres (REP 117 values
            for no return, too close and invalid), with the faults active at `stamp_s`
            applied; a dropout does not stop this on-demand read (see `delivers`).
        """
        cfg = self.config
        origin, rot = self._frame()
        walls = self._wall_caster()
        distance = None
        if walls is not None:
            dirs = self._dirs_local @ rot.T
            people = None if self._people is None else self._people.prisms()
            distance = walls.cast(origin, dirs, cfg.range_max_m, prisms=people)
            for boxes in self._boxes:
                more = None if distance is None else boxes.cast(origin, dirs, cfg.range_max_m)
                distance = None if more is None else np.minimum(distance, more)
        if distance is not None:
            self.last_source = "walls"
        else:
            # Other bodies in the world, or a fan the wall caster declines (tipped over).
            self.last_source = "bullet"
            self._from[:] = origin
            hits = p.rayTestBatch(self._from, origin + self._ends_local @ rot.T,
                                  numThreads=self._threads, collisionFilterMask=RAY_MASK_LIDAR,
                                  physicsClientId=self._cid)
            n = cfg.n_beams
            # itemgetter keeps the per-beam unpacking in C (a generator costs 3x more here).
            fraction = np.fromiter(map(_FRACTION, hits), dtype=np.float64, count=n)
            hit = np.fromiter(map(_OBJECT, hits), dtype=np.int64, count=n) >= 0
            distance = np.where(hit, fraction * cfg.range_max_m, np.inf)
        ranges = reported_ranges(distance, cfg, self._rng)
        if self._faults:
            self._inject(ranges, stamp_s)
        return LaserScan(stamp_s=stamp_s, angle_min=cfg.angle_min_rad,
                         angle_increment=cfg.angle_increment_rad, range_min=cfg.range_min_m,
                         range_max=cfg.range_max_m, ranges=ranges)
