"""Geometry and physical parameters of the simulated rollator, its passive dynamics (SPEC 10-11).

Everything the simulator knows about the i-Walk-like rollator lives in `RollatorParams`: the URDF
(`walker.sim.rollator_urdf`), the drive model and the sensor mounts (`walker.sim.rollator`) are all
derived from it, so they cannot disagree.

Frames: the robot frame has its origin at the midpoint of the rear (driven) axle, x forward, y
left, z up (CONTRACTS.md). Heights called `*_height_m` are measured from the floor; the URDF base
frame sits on the axle, i.e. `rear_wheel_radius_m` above the floor, so a link at floor height h has
base-frame z = h - rear_wheel_radius_m. All URDF link frames are parallel to the robot frame when
the joints are at zero (casters trailing straight back).

Passive dynamics in closed form (`passive_dynamics`), for a robot pushed with its motors off on a
level floor without slip, and casters trailing:

- Translation along x: `m_eq du/dt + b_l u = F - F_c sign(u)` with
  `m_eq = M + 2 I_rw / r^2 + 2 I_cw / r_c^2` (M the sum of all link masses, I_rw and I_cw the spin
  inertias of a rear and a caster wheel, r and r_c their radii),
  `b_l = 2 c_r / r^2 + 2 c_c / r_c^2` (c_r, c_c the viscous joint damping of a rear and a caster
  wheel, N·m·s/rad: a wheel turning at u/r resists with c u / r, i.e. a force c u / r^2 at the
  floor) and `F_c = 2 tau_b / r` (tau_b the Coulomb bearing/gear friction held by each idle motor).
  Steady speed under a constant push F > F_c: `u_inf = (F - F_c) / b_l`, reached with time
  constant `m_eq / b_l`.
- Rotation about the rear-axle midpoint: `J_eq dw/dt + b_a w = tau - tau_c sign(w)` with
  `J_eq = J + 2 I_rw (T/2)^2 / r^2 + 2 I_cw rho_c^2 / r_c^2` (J the rigid yaw inertia of all links
  about the axle midpoint, T the track, rho_c the distance of a trailing caster's wheel centre from
  the axle midpoint), `b_a = 2 c_r (T/2)^2 / r^2 + 2 c_c rho_c^2 / r_c^2` and
  `tau_c = 2 tau_b (T/2) / r`.

The defaults put these in the ballpark of the thesis' identified i-Walk model (T-35, T-36: 24.03 kg,
33.33 N·s/m, 4.15 kg·m², 9.34 N·m·s): about 25.5 kg, 33 N·s/m, 4.0 kg·m² and 6.6 N·m·s. The angular
damping stays lower than the thesis' because a viscous wheel model cannot also produce the
human's own arm damping that an identification from demonstrations folds in.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

from walker.core.config import WalkerConfig
from walker.errors import ConfigError

Vec3 = tuple[float, float, float]

# Coordinates may take any sign; damping and friction may be zero; everything else is a size or a
# mass and must be positive.
_SIGNED = frozenset({"chassis_com_m", "frame_center_m", "seat_center_m", "handle_x_m",
                     "lidar_y_m", "lidar_yaw_rad"})
_NON_NEGATIVE = frozenset({"caster_trail_m", "rear_wheel_damping_nms", "caster_wheel_damping_nms",
                           "swivel_damping_nms", "bearing_friction_nm", "body_friction"})


@dataclass(frozen=True)
class RollatorParams:
    """All geometry, mass, drive and friction parameters of the simulated rollator.

    Positions are in the robot frame (origin at the rear-axle midpoint, x forward, y left); heights
    (`*_height_m`, `*_center_m[2]`) are above the floor. Masses kg, lengths m, inertias kg·m².

    Attributes:
        chassis_mass_kg: frame, seat, batteries, motors and electronics as one rigid body.
        chassis_com_m: chassis centre of mass (x ahead of the axle, y, height above the floor).
            The batteries under the seat put it well ahead of the axle.
        chassis_inertia_box_m: edge lengths (x, y, z) of the uniform box whose inertia tensor
            stands for the chassis' (about its COM).
        frame_size_m, frame_center_m: collision box of the lower frame (side tubes, front bar).
            Its footprint also covers the wheels and casters, whose own (spherical) collision
            shapes touch only the floor: a sphere as wide as the wheel is tall would make the
            robot look 15 cm wider to the walls than it is.
        seat_size_m, seat_center_m: collision box of the seat.
        post_size_m: cross-section (x, y) of the two handle posts (collision boxes from the frame
            top up to the handle sensors).
        rear_wheel_radius_m: driven wheel radius r.
        rear_wheel_width_m: tyre width (visual and inertia only; the contact is a sphere).
        rear_wheel_mass_kg: one driven wheel (rim and tyre; the motor is in the chassis).
        track_m: distance T between the two driven wheels' contact points.
        caster_x_m, caster_y_m: swivel axis position of the front casters (y of the left one).
        caster_swivel_height_m: height of the swivel bearing above the floor.
        caster_trail_m: horizontal distance from the swivel axis back to the caster wheel axle.
        caster_wheel_radius_m, caster_wheel_width_m, caster_wheel_mass_kg: caster wheel.
        caster_fork_mass_kg: swivel fork of one caster.
        handle_x_m: x of the handle F/T sensors (behind the axle: the user stands there).
        handle_offset_m: lateral distance d of each handle sensor from the robot's rotation axis
            (SPEC 2, thesis: 0.243 m).
        handle_height_m: height of the handle sensors above the floor.
        handle_mass_kg: the grip beyond the sensor (its weight is the sensor's static bias).
        grip_length_m, grip_radius_m: the grip cylinder (thesis 5.1.1: 8 cm long, 3 cm thick); it
            runs from the sensor backwards along -x, so its centre is grip_length/2 behind it.
        lidar_x_m, lidar_y_m, lidar_yaw_rad: lidar mount in the robot frame; the controller's
            `GridConfig.lidar_*` in the simulator (`controller_config`).
        lidar_height_m: height of the scan plane above the floor.
        lidar_mass_kg: UST-20LX with bracket.
        lidar_size_m: collision/visual box of the lidar.
        motor_torque_limit_nm: peak torque of one drive (wheel side, after the gearbox).
        velocity_loop_time_constant_s: first-order lag standing for the drives' low-level velocity
            loop between a commanded and the realised wheel-speed target (thesis: too slow for
            fast, abrupt motion).
        max_wheel_speed_radps: wheel speed saturation of the drives.
        rear_wheel_damping_nms: viscous damping c_r of a driven wheel joint, N·m·s/rad (rolling
            resistance plus the back-driven gearbox), active in both modes.
        caster_wheel_damping_nms: viscous damping c_c of a caster wheel joint, N·m·s/rad.
        swivel_damping_nms: viscous damping of a caster swivel joint, N·m·s/rad (keeps the caster
            from fluttering; no effect once it trails).
        bearing_friction_nm: Coulomb friction tau_b held by each idle drive in unmotorised mode
            (velocity control to zero with this torque limit).
        wheel_friction: lateral friction coefficient of all wheels. PyBullet multiplies the two
            coefficients of a contact, so with 1.0 the floor's coefficient is the effective one.
        body_friction: lateral friction of the chassis, handles and lidar (wall contacts).
    """

    chassis_mass_kg: float = 19.0
    chassis_com_m: Vec3 = (0.32, 0.0, 0.32)
    chassis_inertia_box_m: Vec3 = (0.70, 0.56, 0.50)
    frame_size_m: Vec3 = (0.80, 0.56, 0.06)
    frame_center_m: Vec3 = (0.32, 0.0, 0.22)
    seat_size_m: Vec3 = (0.36, 0.44, 0.06)
    seat_center_m: Vec3 = (0.28, 0.0, 0.55)
    post_size_m: tuple[float, float] = (0.04, 0.04)

    rear_wheel_radius_m: float = 0.10
    rear_wheel_width_m: float = 0.04
    rear_wheel_mass_kg: float = 1.5
    track_m: float = 0.50

    caster_x_m: float = 0.60
    caster_y_m: float = 0.22
    caster_swivel_height_m: float = 0.20
    caster_trail_m: float = 0.04
    caster_wheel_radius_m: float = 0.075
    caster_wheel_width_m: float = 0.03
    caster_wheel_mass_kg: float = 0.25
    caster_fork_mass_kg: float = 0.15

    handle_x_m: float = -0.05
    handle_offset_m: float = 0.243
    handle_height_m: float = 0.90
    handle_mass_kg: float = 0.40
    grip_length_m: float = 0.08
    grip_radius_m: float = 0.015

    lidar_x_m: float = 0.40
    lidar_y_m: float = 0.0
    lidar_yaw_rad: float = 0.0
    lidar_height_m: float = 0.30
    lidar_mass_kg: float = 0.16
    lidar_size_m: Vec3 = (0.05, 0.05, 0.07)

    motor_torque_limit_nm: float = 10.0
    velocity_loop_time_constant_s: float = 0.10
    max_wheel_speed_radps: float = 15.0

    rear_wheel_damping_nms: float = 0.10
    caster_wheel_damping_nms: float = 0.0366
    swivel_damping_nms: float = 0.002
    bearing_friction_nm: float = 0.05

    wheel_friction: float = 1.0
    body_friction: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            items = value if isinstance(value, tuple) else (value,)
            if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in items):
                raise ConfigError(f"rollator.{f.name} must be finite numbers, got {value!r}")
            if f.name in _SIGNED:
                continue
            if f.name in _NON_NEGATIVE:
                if min(items) < 0:
                    raise ConfigError(f"rollator.{f.name} must be >= 0, got {value!r}")
            elif min(items) <= 0:
                raise ConfigError(f"rollator.{f.name} must be > 0, got {value!r}")
        if self.caster_swivel_height_m <= self.caster_wheel_radius_m:
            raise ConfigError(
                "rollator.caster_swivel_height_m must be above the caster wheel axle "
                f"({self.caster_wheel_radius_m} m), got {self.caster_swivel_height_m!r}"
            )

    @property
    def axle_height_m(self) -> float:
        """Height of the robot-frame origin (rear axle) above the floor, m."""
        return self.rear_wheel_radius_m


@dataclass(frozen=True)
class LinkInertia:
    """Mass properties of one URDF link at zero joint angles, in the robot frame.

    Attributes:
        name: URDF link name.
        mass_kg: link mass.
        com_m: centre of mass in the robot frame (origin at the rear-axle midpoint, z from the
            axle, not the floor).
        inertia_kgm2: principal moments (ixx, iyy, izz) about the COM, axes parallel to the robot
            frame (every link's principal axes are, at zero joint angles).
    """

    name: str
    mass_kg: float
    com_m: Vec3
    inertia_kgm2: Vec3


def box_inertia(mass_kg: float, size_m: Vec3) -> Vec3:
    """Principal inertia (ixx, iyy, izz) of a uniform box with edges (lx, ly, lz), kg·m²."""
    lx, ly, lz = size_m
    k = mass_kg / 12.0
    return (k * (ly * ly + lz * lz), k * (lx * lx + lz * lz), k * (lx * lx + ly * ly))


def wheel_inertia(mass_kg: float, radius_m: float, width_m: float) -> Vec3:
    """Principal inertia of a solid disc wheel spinning about y (ixx, iyy=spin, izz), kg·m²."""
    spin = 0.5 * mass_kg * radius_m * radius_m
    across = mass_kg * (3.0 * radius_m * radius_m + width_m * width_m) / 12.0
    return (across, spin, across)


def grip_inertia(mass_kg: float, radius_m: float, length_m: float) -> Vec3:
    """Principal inertia of a solid cylinder lying along x (ixx=axial, iyy, izz), kg·m²."""
    axial = 0.5 * mass_kg * radius_m * radius_m
    across = mass_kg * (3.0 * radius_m * radius_m + length_m * length_m) / 12.0
    return (axial, across, across)


def fork_inertia(mass_kg: float, params: RollatorParams) -> Vec3:
    """Inertia of a caster fork modelled as a slender box from the swivel to the wheel axle."""
    drop = params.caster_swivel_height_m - params.caster_wheel_radius_m
    return box_inertia(mass_kg, (max(params.caster_trail_m, 0.02), 0.06, max(drop, 0.02)))


def link_inertias(params: RollatorParams) -> tuple[LinkInertia, ...]:
    """Every link of the rollator with its mass properties, in URDF order.

    This is the one list both the URDF generator and `passive_dynamics` read, so the closed-form
    model and the simulated body cannot drift apart.

    Args:
        params: the rollator parameters.

    Returns:
        One `LinkInertia` per URDF link (chassis first), casters trailing straight back.
    """
    p = params
    z0 = p.axle_height_m
    links = [
        LinkInertia("base_link", p.chassis_mass_kg,
                    (p.chassis_com_m[0], p.chassis_com_m[1], p.chassis_com_m[2] - z0),
                    box_inertia(p.chassis_mass_kg, p.chassis_inertia_box_m)),
    ]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        links.append(LinkInertia(f"{side}_wheel", p.rear_wheel_mass_kg,
                                 (0.0, sign * p.track_m / 2, 0.0),
                                 wheel_inertia(p.rear_wheel_mass_kg, p.rear_wheel_radius_m,
                                               p.rear_wheel_width_m)))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        swivel_z = p.caster_swivel_height_m - z0
        wheel_z = p.caster_wheel_radius_m - z0
        links.append(LinkInertia(f"{side}_caster_fork", p.caster_fork_mass_kg,
                                 (p.caster_x_m - p.caster_trail_m / 2, sign * p.caster_y_m,
                                  (swivel_z + wheel_z) / 2),
                                 fork_inertia(p.caster_fork_mass_kg, p)))
        links.append(LinkInertia(f"{side}_caster_wheel", p.caster_wheel_mass_kg,
                                 (p.caster_x_m - p.caster_trail_m, sign * p.caster_y_m, wheel_z),
                                 wheel_inertia(p.caster_wheel_mass_kg, p.caster_wheel_radius_m,
                                               p.caster_wheel_width_m)))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        links.append(LinkInertia(f"{side}_handle", p.handle_mass_kg,
                                 (p.handle_x_m - p.grip_length_m / 2, sign * p.handle_offset_m,
                                  p.handle_height_m - z0),
                                 grip_inertia(p.handle_mass_kg, p.grip_radius_m, p.grip_length_m)))
    links.append(LinkInertia("lidar_link", p.lidar_mass_kg,
                             (p.lidar_x_m, p.lidar_y_m, p.lidar_height_m - z0),
                             box_inertia(p.lidar_mass_kg, p.lidar_size_m)))
    return tuple(links)


@dataclass(frozen=True)
class PassiveDynamics:
    """Closed-form passive dynamics of the rollator (module docstring gives the equations).

    Attributes:
        mass_kg: M, the sum of all link masses (incl. wheels, casters, handles, lidar).
        yaw_inertia_kgm2: J, rigid yaw inertia of all links about the vertical axis through the
            rear-axle midpoint (parallel-axis theorem over the link list), casters trailing.
        equivalent_mass_kg: m_eq, M plus the wheels' spin inertia reflected to translation.
        equivalent_yaw_inertia_kgm2: J_eq, J plus the wheels' spin inertia reflected to yaw.
        linear_damping_ns_per_m: b_l, wheel joint damping as an equivalent linear damping.
        angular_damping_nms: b_a, the same for yaw about the axle midpoint.
        coulomb_force_n: F_c, idle drives' bearing friction as a force at the floor.
        coulomb_torque_nm: tau_c, the same as a yaw torque.
        com_x_m: x of the whole robot's centre of mass (ahead of the axle).
    """

    mass_kg: float
    yaw_inertia_kgm2: float
    equivalent_mass_kg: float
    equivalent_yaw_inertia_kgm2: float
    linear_damping_ns_per_m: float
    angular_damping_nms: float
    coulomb_force_n: float
    coulomb_torque_nm: float
    com_x_m: float

    @property
    def linear_time_constant_s(self) -> float:
        """m_eq / b_l: time constant of the speed response to a constant push, s."""
        return self.equivalent_mass_kg / self.linear_damping_ns_per_m

    @property
    def angular_time_constant_s(self) -> float:
        """J_eq / b_a: time constant of the yaw-rate response to a constant torque, s."""
        return self.equivalent_yaw_inertia_kgm2 / self.angular_damping_nms

    def terminal_speed_mps(self, force_n: float) -> float:
        """Steady forward speed under a constant push `force_n` (N along +x), m/s."""
        excess = max(abs(force_n) - self.coulomb_force_n, 0.0)
        return math.copysign(excess / self.linear_damping_ns_per_m, force_n)

    def terminal_yaw_rate_radps(self, torque_nm: float) -> float:
        """Steady yaw rate under a constant yaw torque `torque_nm` (N·m, +z), rad/s."""
        excess = max(abs(torque_nm) - self.coulomb_torque_nm, 0.0)
        return math.copysign(excess / self.angular_damping_nms, torque_nm)


def passive_dynamics(params: RollatorParams) -> PassiveDynamics:
    """Mass, inertia and damping of the unmotorised rollator, computed from its link list.

    Args:
        params: the rollator parameters.

    Returns:
        The closed-form model; `mass_kg` and `yaw_inertia_kgm2` are the sums over
        `link_inertias(params)`, the rest follows the module docstring.
    """
    p = params
    links = link_inertias(p)
    mass = sum(link.mass_kg for link in links)
    yaw = sum(link.inertia_kgm2[2] + link.mass_kg * (link.com_m[0] ** 2 + link.com_m[1] ** 2)
              for link in links)
    com_x = sum(link.mass_kg * link.com_m[0] for link in links) / mass
    i_rw = wheel_inertia(p.rear_wheel_mass_kg, p.rear_wheel_radius_m, p.rear_wheel_width_m)[1]
    i_cw = wheel_inertia(p.caster_wheel_mass_kg, p.caster_wheel_radius_m,
                         p.caster_wheel_width_m)[1]
    r, rc, half_t = p.rear_wheel_radius_m, p.caster_wheel_radius_m, p.track_m / 2
    # A caster trailing in a turn about the axle midpoint has its wheel centre where its velocity
    # is along the wheel heading: |s - t h| with (s - t h) . h = 0, hence rho^2 = |s|^2 - t^2.
    rho_c2 = p.caster_x_m ** 2 + p.caster_y_m ** 2 - p.caster_trail_m ** 2
    return PassiveDynamics(
        mass_kg=mass,
        yaw_inertia_kgm2=yaw,
        equivalent_mass_kg=mass + 2 * i_rw / r ** 2 + 2 * i_cw / rc ** 2,
        equivalent_yaw_inertia_kgm2=yaw + 2 * i_rw * half_t ** 2 / r ** 2
        + 2 * i_cw * rho_c2 / rc ** 2,
        linear_damping_ns_per_m=2 * p.rear_wheel_damping_nms / r ** 2
        + 2 * p.caster_wheel_damping_nms / rc ** 2,
        angular_damping_nms=2 * p.rear_wheel_damping_nms * half_t ** 2 / r ** 2
        + 2 * p.caster_wheel_damping_nms * rho_c2 / rc ** 2,
        coulomb_force_n=2 * p.bearing_friction_nm / r,
        coulomb_torque_nm=2 * p.bearing_friction_nm * half_t / r,
        com_x_m=com_x,
    )


def controller_config(params: RollatorParams, base: WalkerConfig) -> WalkerConfig:
    """The controller configuration for this simulated rollator (SPEC 14: one source of truth
    per robot fact): the handle offset d (T-6) and the lidar mount come from the rollator, and
    the shield's footprint is widened, if it must be, to enclose the frame and the grips, so
    the controller never plans with a smaller robot than the one simulated."""
    (cx, cy, _), (sx, sy, _) = params.frame_center_m, params.frame_size_m
    grip_rear = params.handle_x_m - params.grip_length_m / 2
    shield = base.shield
    shield = dataclasses.replace(
        shield,
        footprint_front_m=max(shield.footprint_front_m, cx + sx / 2),
        footprint_rear_m=min(shield.footprint_rear_m, cx - sx / 2, grip_rear),
        footprint_half_width_m=max(shield.footprint_half_width_m, abs(cy) + sy / 2,
                                   params.handle_offset_m + params.post_size_m[1] / 2))
    return dataclasses.replace(
        base,
        wrench=dataclasses.replace(base.wrench, handle_offset_m=params.handle_offset_m),
        grid=dataclasses.replace(base.grid, lidar_x_m=params.lidar_x_m,
                                 lidar_y_m=params.lidar_y_m, lidar_yaw_rad=params.lidar_yaw_rad),
        shield=shield)
