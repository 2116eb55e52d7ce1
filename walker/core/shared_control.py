"""Shared controller and adaptive damping (SPEC 9, thesis 4.6, T-25..T-31, T-37).

Pure functions: given the state, the chosen cluster and the human's desired velocities they
return the angular command and the weights that made it, so the record can show them.
"""

from __future__ import annotations

from dataclasses import dataclass

from walker.core.bundle import curvature
from walker.core.config import DampingConfig, SharedControlConfig
from walker.core.record import Cluster, State


def alpha_from_span(span_m: float, low_m: float = 2.0, high_m: float = 4.0) -> float:
    """T-27: 0 below `low_m`, 1 above `high_m`, linear in between (W/2 - 1 for 2..4 m)."""
    if span_m < low_m:
        return 0.0
    if span_m > high_m:
        return 1.0
    return (span_m - low_m) / (high_m - low_m)


def beta_from_span(span_m: float, threshold_m: float = 4.0) -> float:
    """T-30: 0 if the cluster is narrower than `threshold_m`, else 1."""
    return 0.0 if span_m < threshold_m else 1.0


def shared_angle(alpha: float, phi_h: float, phi_c: float) -> float:
    """T-25: phi_shared = alpha phi_h + (1 - alpha) phi_C."""
    return alpha * phi_h + (1.0 - alpha) * phi_c


@dataclass(frozen=True)
class AngularCommand:
    """The angular command and how it was made (T-26..T-31).

    Attributes:
        omega_radps: commanded yaw rate.
        alpha, beta: the weights used (alpha 0 = robot, 1 = human; beta only in S1).
        phi_shared, kappa_shared: T-25 angle and its curvature (S1 only, else the cluster's).
        branch: which T-29 case applied, for logs and tests.
    """

    omega_radps: float
    alpha: float
    beta: float
    phi_shared: float
    kappa_shared: float
    branch: str


def angular_command(
    state: State,
    chosen: Cluster | None,
    u_d: float,
    omega_d: float,
    phi_h: float,
    config: SharedControlConfig,
    turn_in_place_free: bool = True,
) -> AngularCommand:
    """T-29 angular command for a state and chosen cluster.

    Args:
        state: S1..S4.
        chosen: the chosen (S1, S3) or selected (S2) cluster; None in S4.
        u_d, omega_d: desired velocities from the admittance model (m/s, rad/s).
        phi_h: intention angle (T-23), rad.
        config: shared-control parameters.
        turn_in_place_free: whether the footprint's turning circle is free (S1 at rest).
    """
    if state == "idle" or chosen is None:
        return AngularCommand(config.idle_omega_gain * omega_d, 1.0, 0.0, phi_h, 0.0, "idle")
    if state in ("observing", "assistive"):
        return AngularCommand(u_d * chosen.kappa, 0.0, 0.0, chosen.phi_rad, chosen.kappa, "robot")
    alpha = alpha_from_span(chosen.span_m, config.alpha_span_low_m, config.alpha_span_high_m)
    beta = beta_from_span(chosen.span_m, config.beta_span_m)
    phi_s = shared_angle(alpha, phi_h, chosen.phi_rad)
    kappa_s = curvature(phi_s, chosen.level_radius_m)
    if abs(u_d) < config.turn_in_place_speed_mps:
        # T-31 limits vanish at u_d = 0 (SPEC 9 Resolution): turn in place if there is room.
        omega = omega_d if turn_in_place_free else 0.0
        return AngularCommand(omega, alpha, beta, phi_s, kappa_s, "turn_in_place")
    w_lo, w_hi = sorted((u_d * chosen.kappa_min, u_d * chosen.kappa_max))
    if w_lo < omega_d < w_hi:
        omega = beta * omega_d + (1.0 - beta) * u_d * kappa_s
        return AngularCommand(omega, alpha, beta, phi_s, kappa_s, "shared")
    if beta == 1.0:
        omega = w_hi if omega_d >= w_hi else w_lo
        return AngularCommand(omega, alpha, beta, phi_s, kappa_s, "clamp")
    return AngularCommand(u_d * kappa_s, alpha, beta, phi_s, kappa_s, "shared_path")


def damping_for(state: State, config: DampingConfig) -> float:
    """T-37 linear damping (N·s/m) that a state sets for the next admittance step."""
    return config.for_state(state)
