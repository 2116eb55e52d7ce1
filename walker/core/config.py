"""Controller configuration: frozen dataclasses with every default from SPEC, and one YAML loader.

Each section mirrors a SPEC section (2 wrench, 3 admittance, 5 grid/bundle, 6 clustering,
8 voting, 9 shared control and damping). YAML exists only at the edge: `load_config` reads a
file, `config_from_dict` rejects unknown keys with a "did you mean ...?" and wrong types with the
key path, and `__post_init__` of each section rejects bad values naming the field.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from walker.core.messages import WRENCH_AXES
from walker.errors import ConfigError, WalkerError


def _positive(section: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{section}.{name} must be a positive number, got {value!r}")


def _non_negative(section: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ConfigError(f"{section}.{name} must be a number >= 0, got {value!r}")


@dataclass(frozen=True)
class WrenchConfig:
    """Handle wrench processing (SPEC 2, thesis 5.1.2 and 6.1)."""

    push_axis: str = "fz"
    grip_axis: str = "fy"
    push_sign: float = 1.0
    handle_offset_m: float = 0.243
    window_samples: int = 20
    sample_rate_hz: float = 100.0
    n_means: int = 4
    n_deviations: int = 80
    rest_mean_sigma: float = 6.0
    rest_dev_sigma: float = 5.0
    rest_floor_n: float = 0.3
    deadband_handle_n: float = 1.25
    deadband_force_n: float = 2.5
    deadband_torque_nm: float = 2.5
    hands_on_mode: Literal["both", "either"] = "both"

    def __post_init__(self) -> None:
        for name in ("push_axis", "grip_axis"):
            if getattr(self, name) not in WRENCH_AXES:
                raise ConfigError(f"wrench.{name} must be one of {', '.join(WRENCH_AXES)}, got "
                                  f"{getattr(self, name)!r}")
        if self.push_sign not in (1.0, -1.0):
            raise ConfigError(f"wrench.push_sign must be 1 or -1, got {self.push_sign!r}")
        if self.hands_on_mode not in ("both", "either"):
            raise ConfigError(
                f"wrench.hands_on_mode must be 'both' or 'either', got {self.hands_on_mode!r}"
            )
        for name in ("window_samples", "n_means", "n_deviations"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 2):
                raise ConfigError(f"wrench.{name} must be an integer >= 2, got {v!r}")
        _positive("wrench", handle_offset_m=self.handle_offset_m,
                  sample_rate_hz=self.sample_rate_hz,
                  rest_mean_sigma=self.rest_mean_sigma, rest_dev_sigma=self.rest_dev_sigma)
        _non_negative("wrench", rest_floor_n=self.rest_floor_n,
                      deadband_handle_n=self.deadband_handle_n,
                      deadband_force_n=self.deadband_force_n,
                      deadband_torque_nm=self.deadband_torque_nm)


@dataclass(frozen=True)
class AdmittanceConfig:
    """Mass-damper admittance (SPEC 3). Field names match CONTRACTS.md `params.yaml`.

    `linear_damping_ns_per_m` is the identified damping, used when no scan is available (pure
    admittance, free-space experiments); with the planner running, `DampingConfig` sets b_l.
    """

    mass_kg: float = 24.03
    linear_damping_ns_per_m: float = 33.33
    inertia_kgm2: float = 4.15
    angular_damping_nms: float = 9.34
    integrator: Literal["zoh", "euler"] = "zoh"
    v_max_forward_mps: float = 1.0
    v_max_backward_mps: float = 0.5
    omega_max_radps: float = 1.0

    def __post_init__(self) -> None:
        _positive("admittance", mass_kg=self.mass_kg,
                  linear_damping_ns_per_m=self.linear_damping_ns_per_m,
                  inertia_kgm2=self.inertia_kgm2, angular_damping_nms=self.angular_damping_nms,
                  v_max_forward_mps=self.v_max_forward_mps,
                  v_max_backward_mps=self.v_max_backward_mps,
                  omega_max_radps=self.omega_max_radps)
        if self.integrator not in ("zoh", "euler"):
            raise ConfigError(
                f"admittance.integrator must be 'zoh' or 'euler', got {self.integrator!r}"
            )


@dataclass(frozen=True)
class GridConfig:
    """Robot-centric local occupancy grid (SPEC 5). Lidar mount is in the robot frame."""

    resolution_m: float = 0.05
    footprint_radius_m: float = 0.35
    unknown_is_obstacle: bool = False
    lidar_x_m: float = 0.40
    lidar_y_m: float = 0.0
    lidar_yaw_rad: float = 0.0
    rear_extent_m: float = 0.8

    def __post_init__(self) -> None:
        _positive("grid", resolution_m=self.resolution_m,
                  footprint_radius_m=self.footprint_radius_m)
        _non_negative("grid", rear_extent_m=self.rear_extent_m)


MAX_BUNDLE_SAMPLES = 500_000  # 50 times the defaults' path samples (BundleConfig)


@dataclass(frozen=True)
class BundleConfig:
    """Arc-line path bundles (SPEC 5): one level per radius."""

    radii_m: tuple[float, ...] = (2.0, 4.0)
    phi_max_rad: float = 1.2
    endpoint_spacing_m: float = 0.1
    sample_step_m: float = 0.05

    def __post_init__(self) -> None:
        if not self.radii_m:
            raise ConfigError("bundle.radii_m must list at least one radius")
        for r in self.radii_m:
            _positive("bundle", radii_m=r)
        if not (0 < self.phi_max_rad < math.pi / 2):
            raise ConfigError(f"bundle.phi_max_rad must be in (0, pi/2), got {self.phi_max_rad!r}")
        _positive("bundle", endpoint_spacing_m=self.endpoint_spacing_m,
                  sample_step_m=self.sample_step_m)
        # The planner precomputes every path's samples and their grid cells (SPEC 5): about
        # 2 phi_max R / spacing paths per level, each about 1.5 R / step samples long. The
        # defaults make about 10,000; far beyond, the tables take minutes and gigabytes.
        samples = sum((2 * self.phi_max_rad * r / self.endpoint_spacing_m + 1)
                      * (1.5 * r / self.sample_step_m + 1) for r in self.radii_m)
        if samples > MAX_BUNDLE_SAMPLES:
            raise ConfigError(
                f"bundle: radii_m {list(self.radii_m)}, endpoint_spacing_m "
                f"{self.endpoint_spacing_m:g} and sample_step_m {self.sample_step_m:g} make "
                f"about {samples:,.0f} path samples, beyond the bound {MAX_BUNDLE_SAMPLES:,}; "
                "use a coarser spacing or step")


@dataclass(frozen=True)
class ClusterConfig:
    """Clustering of free paths (SPEC 6)."""

    c_sep: int = 2
    w_span_m: float = 0.8

    def __post_init__(self) -> None:
        if not (isinstance(self.c_sep, int) and self.c_sep >= 1):
            raise ConfigError(f"clusters.c_sep must be an integer >= 1, got {self.c_sep!r}")
        _non_negative("clusters", w_span_m=self.w_span_m)


@dataclass(frozen=True)
class TightConfig:
    """The tight-space level (SPEC 6.1): narrow openings ahead when the levels see none.

    `radius_m`, `phi_max_rad`, `endpoint_spacing_m`, `sample_step_m`: its bundle, a forward
    cone of fine paths. A path is free while the footprint rectangle (`ShieldConfig`) grown by
    `margin_m`, swept along it, holds no obstacle cell; free paths `c_sep` apart form one
    cluster, with no minimum span. A cluster is a passage (not open floor) only if blocked paths
    flank it on both sides in the cone and the lidar sees through it at least `see_through_m`, and
    `see_beyond_m` beyond the nearest return beside it in the cone. It is followed when the
    levels see no cluster, or when no cluster of the levels lies within `intent_window_rad` of
    the intention and the passage does; the robot then guides the
    user through it at most at `max_speed_mps`. Where no path is free to its end (a galley's
    end wall, a WC ahead), paths clear for at least `approach_reach_m` and flanked on both sides
    are an approach, followed the same way up to where the shield stops.
    """

    enabled: bool = True
    radius_m: float = 2.0
    phi_max_rad: float = 0.6
    endpoint_spacing_m: float = 0.025
    sample_step_m: float = 0.05
    margin_m: float = 0.05
    c_sep: int = 2
    see_through_m: float = 2.5
    see_beyond_m: float = 0.5
    approach_reach_m: float = 0.6
    intent_window_rad: float = 0.35
    max_speed_mps: float = 0.3

    def __post_init__(self) -> None:
        _positive("tight", radius_m=self.radius_m, endpoint_spacing_m=self.endpoint_spacing_m,
                  sample_step_m=self.sample_step_m, max_speed_mps=self.max_speed_mps)
        _non_negative("tight", margin_m=self.margin_m, see_through_m=self.see_through_m,
                      see_beyond_m=self.see_beyond_m, approach_reach_m=self.approach_reach_m,
                      intent_window_rad=self.intent_window_rad)
        if not (0 < self.phi_max_rad < math.pi / 2):
            raise ConfigError(f"tight.phi_max_rad must be in (0, pi/2), got {self.phi_max_rad!r}")
        if not (isinstance(self.c_sep, int) and self.c_sep >= 1):
            raise ConfigError(f"tight.c_sep must be an integer >= 1, got {self.c_sep!r}")


@dataclass(frozen=True)
class VotingConfig:
    """Cluster voting in Observing (SPEC 8, T-24, and the stop-rule resolution)."""

    a_frac: float = 0.1
    b_frac: float = 0.8
    min_votes: float = 10.0
    lead_ratio: float = 1.5
    timeout_s: float = 5.0
    track_tolerance_rad: float = 0.2
    track_hold_cycles: int = 8
    vote_single_cluster_groups: bool = False
    vote_phi_min_rad: float = 1e-3

    def __post_init__(self) -> None:
        if not (isinstance(self.track_hold_cycles, int) and self.track_hold_cycles >= 0):
            raise ConfigError(
                f"voting.track_hold_cycles must be an integer >= 0, got {self.track_hold_cycles!r}"
            )
        if not (0 <= self.a_frac < self.b_frac <= 1):
            raise ConfigError(
                f"voting needs 0 <= a_frac < b_frac <= 1, got {self.a_frac!r}, {self.b_frac!r}"
            )
        _non_negative("voting", vote_phi_min_rad=self.vote_phi_min_rad)
        _positive("voting", min_votes=self.min_votes, timeout_s=self.timeout_s,
                  track_tolerance_rad=self.track_tolerance_rad)
        if self.lead_ratio < 1:
            raise ConfigError(f"voting.lead_ratio must be >= 1, got {self.lead_ratio!r}")


@dataclass(frozen=True)
class SharedControlConfig:
    """Shared controller and states (SPEC 8-9, T-25..T-31, T-38)."""

    phi_assist_frac: float = 0.1
    alpha_span_low_m: float = 2.0
    alpha_span_high_m: float = 4.0
    beta_span_m: float = 4.0
    idle_omega_gain: float = 0.6
    turn_in_place_speed_mps: float = 0.05
    turn_sweep_radius_m: float = 0.55
    backward_speed_limit_mps: float = 0.3

    def __post_init__(self) -> None:
        _non_negative("shared", phi_assist_frac=self.phi_assist_frac,
                      idle_omega_gain=self.idle_omega_gain,
                      turn_in_place_speed_mps=self.turn_in_place_speed_mps,
                      turn_sweep_radius_m=self.turn_sweep_radius_m)
        _positive("shared", beta_span_m=self.beta_span_m,
                  backward_speed_limit_mps=self.backward_speed_limit_mps)
        if not (0 <= self.alpha_span_low_m < self.alpha_span_high_m):
            raise ConfigError(
                "shared needs 0 <= alpha_span_low_m < alpha_span_high_m, got "
                f"{self.alpha_span_low_m!r}, {self.alpha_span_high_m!r}"
            )


@dataclass(frozen=True)
class DampingConfig:
    """Adaptive linear damping per state (T-37), N·s/m."""

    normal_ns_per_m: float = 26.33
    assistive_ns_per_m: float = 26.33
    observing_ns_per_m: float = 56.33
    idle_ns_per_m: float = 1033.33

    def __post_init__(self) -> None:
        _positive("damping", normal_ns_per_m=self.normal_ns_per_m,
                  assistive_ns_per_m=self.assistive_ns_per_m,
                  observing_ns_per_m=self.observing_ns_per_m,
                  idle_ns_per_m=self.idle_ns_per_m)

    def for_state(self, state: str) -> float:
        return float(getattr(self, f"{state}_ns_per_m"))


@dataclass(frozen=True)
class LimitsConfig:
    """Base command limits, applied last (SPEC 9)."""

    u_max_mps: float = 1.0
    omega_max_radps: float = 1.0
    accel_max_mps2: float = 1.5
    alpha_max_radps2: float = 3.0

    def __post_init__(self) -> None:
        _positive("limits", u_max_mps=self.u_max_mps, omega_max_radps=self.omega_max_radps,
                  accel_max_mps2=self.accel_max_mps2, alpha_max_radps2=self.alpha_max_radps2)


@dataclass(frozen=True)
class ShieldConfig:
    """Motion shield and scan validity (SPEC 12): the safety layer after the shared controller.

    Footprint: the rollator's rectangle in the robot frame (origin on the rear axle), x from
    `footprint_rear_m` to `footprint_front_m`, y within +-`footprint_half_width_m`; the
    defaults enclose the simulated i-Walk frame, handles and grips (`walker.sim.rollator_params`).
    Braking model: after `latency_s` (sensing to command) and `drive_lag_s` (the drives'
    velocity loop) the base slows at `brake_decel_mps2` and `brake_alpha_radps2`.
    Margins: `clearance_margin_m` for motion that translates, `turn_margin_m` for turning in
    place, `narrow_margin_m` for translating through a tight-space passage (SPEC 6.1), which the
    controller does at most at `TightConfig.max_speed_mps`.
    """

    enabled: bool = True
    footprint_front_m: float = 0.72
    footprint_rear_m: float = -0.13
    footprint_half_width_m: float = 0.28
    clearance_margin_m: float = 0.10
    turn_margin_m: float = 0.04
    narrow_margin_m: float = 0.05
    brake_decel_mps2: float = 1.0
    brake_alpha_radps2: float = 2.0
    latency_s: float = 0.05
    drive_lag_s: float = 0.10
    sample_step_m: float = 0.02
    horizon_extra_s: float = 0.2
    backing_max_m: float = 2.5
    sector_half_angle_rad: float = 1.5708
    min_valid_fraction: float = 0.5
    max_too_close_fraction: float = 0.02
    blind_clear_s: float = 0.25
    unseen_range_m: float = 1.5
    unseen_fill_beams: int = 2

    def __post_init__(self) -> None:
        _positive("shield", footprint_front_m=self.footprint_front_m,
                  footprint_half_width_m=self.footprint_half_width_m,
                  brake_decel_mps2=self.brake_decel_mps2,
                  brake_alpha_radps2=self.brake_alpha_radps2, sample_step_m=self.sample_step_m,
                  sector_half_angle_rad=self.sector_half_angle_rad)
        _non_negative("shield", clearance_margin_m=self.clearance_margin_m,
                      turn_margin_m=self.turn_margin_m, latency_s=self.latency_s,
                      drive_lag_s=self.drive_lag_s, horizon_extra_s=self.horizon_extra_s,
                      backing_max_m=self.backing_max_m, blind_clear_s=self.blind_clear_s,
                      unseen_range_m=self.unseen_range_m)
        if not self.footprint_rear_m < 0 < self.footprint_front_m:
            raise ConfigError(
                "shield needs footprint_rear_m < 0 < footprint_front_m (the rear axle is "
                f"inside the footprint), got {self.footprint_rear_m!r}, {self.footprint_front_m!r}"
            )
        if self.turn_margin_m > self.clearance_margin_m:
            raise ConfigError(
                f"shield.turn_margin_m ({self.turn_margin_m!r}) must not exceed "
                f"shield.clearance_margin_m ({self.clearance_margin_m!r})"
            )
        for name in ("min_valid_fraction", "max_too_close_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise ConfigError(f"shield.{name} must be in [0, 1], got {v!r}")
        if not (isinstance(self.unseen_fill_beams, int) and self.unseen_fill_beams >= 0):
            raise ConfigError(
                f"shield.unseen_fill_beams must be an integer >= 0, got {self.unseen_fill_beams!r}"
            )


@dataclass(frozen=True)
class StatesConfig:
    """State hysteresis and user authority (SPEC 13).

    `min_dwell_s`: a state is kept at least this long; `confirm_s`: a new state must be seen
    by the planner this long before it is taken. Normal <-> Assistive uses two thresholds:
    Assistive is entered above `phi_assist_frac` (SPEC 8, T-38) and left below
    `assist_exit_frac` (fractions of phi_max). Assistive engages only when the path of the
    user's intention is blocked within `assist_horizon_m`. Damping moves between state values
    in log space, a full change taking at most `damping_ramp_s`. In Idle the forward command is
    capped at `idle_speed_cap_mps` (T-37 alone gives F / 1033 N·s/m, which a hard push raises).
    While the user's arc is still blocked, Assistive hands back to Normal only after the planner
    has seen Normal for `assist_release_s`, so one guidance episode covers a run of obstacles a
    second apart.
    """

    min_dwell_s: float = 1.0
    confirm_s: float = 0.3
    assist_exit_frac: float = 0.07
    assist_horizon_m: float = 4.0
    damping_ramp_s: float = 0.5
    idle_speed_cap_mps: float = 0.02
    assist_release_s: float = 2.0

    def __post_init__(self) -> None:
        _non_negative("states", min_dwell_s=self.min_dwell_s, confirm_s=self.confirm_s,
                      assist_release_s=self.assist_release_s,
                      idle_speed_cap_mps=self.idle_speed_cap_mps,
                      assist_exit_frac=self.assist_exit_frac,
                      assist_horizon_m=self.assist_horizon_m,
                      damping_ramp_s=self.damping_ramp_s)


@dataclass(frozen=True)
class LidarConfig:
    """Lidar geometry, Hokuyo UST-20LX by default (SPEC 11)."""

    angle_min_rad: float = -math.radians(135.0)
    angle_increment_rad: float = math.radians(0.25)
    n_beams: int = 1081
    range_min_m: float = 0.06
    range_max_m: float = 20.0
    rate_hz: float = 40.0
    noise_std_m: float = 0.01

    def __post_init__(self) -> None:
        _positive("lidar", angle_increment_rad=self.angle_increment_rad,
                  range_max_m=self.range_max_m, rate_hz=self.rate_hz)
        _non_negative("lidar", range_min_m=self.range_min_m, noise_std_m=self.noise_std_m)
        if not (isinstance(self.n_beams, int) and self.n_beams >= 2):
            raise ConfigError(f"lidar.n_beams must be an integer >= 2, got {self.n_beams!r}")


@dataclass(frozen=True)
class WalkerConfig:
    """The complete controller configuration."""

    wrench: WrenchConfig = field(default_factory=WrenchConfig)
    admittance: AdmittanceConfig = field(default_factory=AdmittanceConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    bundle: BundleConfig = field(default_factory=BundleConfig)
    clusters: ClusterConfig = field(default_factory=ClusterConfig)
    tight: TightConfig = field(default_factory=TightConfig)
    voting: VotingConfig = field(default_factory=VotingConfig)
    shared: SharedControlConfig = field(default_factory=SharedControlConfig)
    damping: DampingConfig = field(default_factory=DampingConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    shield: ShieldConfig = field(default_factory=ShieldConfig)
    states: StatesConfig = field(default_factory=StatesConfig)

    def __post_init__(self) -> None:
        if self.states.assist_exit_frac > self.shared.phi_assist_frac:
            raise ConfigError(
                f"states.assist_exit_frac ({self.states.assist_exit_frac!r}) must not exceed "
                f"shared.phi_assist_frac ({self.shared.phi_assist_frac!r}): it is the lower "
                "threshold of the hysteresis"
            )

    @property
    def k_max(self) -> float:
        """K_max = phi_max / w_max (SPEC 5 resolution, T-23)."""
        return self.bundle.phi_max_rad / self.admittance.omega_max_radps


def _type_ok(value: Any, annotation: Any) -> tuple[bool, Any]:
    """Check (and gently coerce) a YAML value against a field annotation."""
    origin = typing.get_origin(annotation)
    if annotation is float:
        # NaN and inf are refused: no setting of walker means "not a number" or "infinite",
        # and one of them would only surface at run time, as a crash or a nonsense run.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False, value
        return math.isfinite(value), float(value)
    if annotation is int:
        return (isinstance(value, int) and not isinstance(value, bool)), value
    if annotation is bool:
        return isinstance(value, bool), value
    if annotation is str:
        return isinstance(value, str), value
    if origin is Literal:
        return value in typing.get_args(annotation), value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            return False, value
        (item,) = typing.get_args(annotation)[:1]
        out = []
        for v in value:
            ok, cv = _type_ok(v, item)
            if not ok:
                return False, value
            out.append(cv)
        return True, tuple(out)
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(annotation):
            ok, cv = _type_ok(value, arg)
            if ok:
                return True, cv
        return False, value
    return True, value


def _describe(annotation: Any) -> str:
    if typing.get_origin(annotation) is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(annotation))
    if typing.get_origin(annotation) is tuple:
        return "a list of finite numbers"
    if annotation is float:
        return "a finite number"
    return getattr(annotation, "__name__", str(annotation))


def _join(where: str, key: str) -> str:
    return f"{where} {key}" if where.endswith(":") else f"{where}.{key}"


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """The resolved field annotations of a dataclass, once per class (resolving string
    annotations compiles each of them: most of the time of reading 72 scenarios)."""
    return typing.get_type_hints(cls)


def build_dataclass(cls: type, data: Any, where: str) -> Any:
    """Build dataclass `cls` from a mapping, rejecting unknown keys and wrong types.

    Args:
        cls: a dataclass type whose fields are scalars, tuples or nested dataclasses.
        data: the mapping read from YAML.
        where: key path for messages, e.g. "walker.yaml: grid".
    """
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where.rstrip(':')}: expected a mapping, got {type(data).__name__}")
    hints = _type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(
                f"{where.rstrip(':')}: unknown key {key!r}{hint} (known: {', '.join(fields)})"
            )
        annotation = hints[key]
        if dataclasses.is_dataclass(annotation):
            kwargs[key] = build_dataclass(annotation, value, _join(where, key))
            continue
        ok, coerced = _type_ok(value, annotation)
        if not ok:
            raise ConfigError(
                f"{_join(where, key)}: expected {_describe(annotation)}, got {value!r}"
            )
        kwargs[key] = coerced
    missing = [f.name for f in fields.values() if f.init and f.name not in kwargs
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ConfigError(f"{where.rstrip(':')}: missing key {missing[0]!r}")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{where.rstrip(':')}: {exc}") from None


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """PyYAML's safe loader (libyaml's parser where PyYAML has it: several times faster, and
    72 shipped scenarios are read for `walker sim --list`), reading `1e6` and `2.5E-3` as
    floats.

    PyYAML follows YAML 1.1, where a float needs a dot (`1.0e6`), so `1e6` would be the string
    "1e6" and a setting written that way refused. YAML 1.2, and every other parser a user
    meets, read it as a number.
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                   |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                   |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                   |[-+]?\.(?:inf|Inf|INF)
                   |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def read_yaml(path: Any, error: type[WalkerError] = ConfigError, what: str = "") -> Any:
    """Read a YAML file, turning every failure into `error` naming the file (and line).

    Args:
        path: a path, or a resource with `read_text` (importlib.resources).
        error: the WalkerError subclass to raise (ConfigError, MapError, ScenarioError ...).
        what: what the file is, for messages ("map YAML").
    """
    p = path if hasattr(path, "read_text") else Path(path)
    label = f" {what}" if what else ""
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{p}: cannot read{label} ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise error(f"{p}:{label or ' file'} is not UTF-8 text") from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{p}: malformed YAML{at}: {problem}") from None


def config_from_dict(data: Any, where: str = "config") -> WalkerConfig:
    """Build a WalkerConfig from a nested mapping (sections as in `WalkerConfig`)."""
    return build_dataclass(WalkerConfig, data, where)


def load_config(path: str | Path | None = None) -> WalkerConfig:
    """Load a configuration YAML file; None gives the SPEC defaults."""
    if path is None:
        return WalkerConfig()
    return config_from_dict(read_yaml(path), f"{path}:")


def apply_params(config: WalkerConfig, path: str | Path) -> WalkerConfig:
    """Apply an admittance parameters file (CONTRACTS.md `params.yaml`) to a configuration.

    The file must have an `admittance` section. Any other section of the configuration
    (`grid:`, `limits:` ...) is applied too, each key laid over the current value, as a
    configuration file would; a key that is not a section is refused.
    """
    data = read_yaml(path)
    if not isinstance(data, dict) or "admittance" not in data:
        raise ConfigError(f"{path}: expected a mapping with an 'admittance' section")
    sections = {f.name: f for f in dataclasses.fields(WalkerConfig)}
    hints = _type_hints(WalkerConfig)
    changes: dict[str, Any] = {}
    for key, section in data.items():
        if key not in sections or not dataclasses.is_dataclass(hints[key]):
            close = difflib.get_close_matches(str(key), list(sections), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{path}: unknown section {key!r}{hint} (a params file holds "
                              "'admittance' and, optionally, sections of the configuration)")
        if not isinstance(section, dict):
            raise ConfigError(f"{path}: {key}: expected a mapping, got {type(section).__name__}")
        # Validate the keys and types on their own, then lay them over the current values.
        given = build_dataclass(hints[key], section, f"{path}: {key}")
        current = getattr(config, key)
        changes[key] = dataclasses.replace(current, **{k: getattr(given, k) for k in section})
    return dataclasses.replace(config, **changes)


def config_to_dict(config: Any) -> dict[str, Any]:
    """Plain nested dict of a configuration (tuples as lists), for YAML/JSON output."""
    def plain(v: Any) -> Any:
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v
    return {k: ({kk: plain(vv) for kk, vv in v.items()} if isinstance(v, dict) else plain(v))
            for k, v in dataclasses.asdict(config).items()}
