"""Mass-damper admittance model: handle force and torque to desired velocities (SPEC 3).

The model is decoupled, as in thesis 3.1-3.3 (T-3, T-4): `m du/dt + b_l u = F_h` and
`J dw/dt + b_a w = tau_h`. The thesis integrates it with forward Euler (T-9..T-12):
`du = (F_h - b_l u_d) / m`, then `u_d <- u_d + du dt`. Euler is unstable when b dt / m > 2, which
happens with the Idle damping (T-37) and a slow loop. Following the SPEC 3 Resolution, the default
is therefore the exact zero-order-hold solution for a force held constant over the step,
`u <- F/b + (u - F/b) exp(-b dt / m)`. It is stable for every dt, and forward Euler stays
available as `method="euler"`.

`admittance_step` is the pure one-axis step. `Admittance` holds (u_d, omega_d). It takes the
linear damping b_l at every step, because the shared controller adapts it per state (SPEC 9,
T-37), and it saturates its outputs to the speed limits of SPEC 3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from walker.core.config import AdmittanceConfig
from walker.errors import ConfigError, InputError

Integrator = Literal["zoh", "euler"]


def admittance_step(
    velocity: float,
    force: float,
    mass: float,
    damping: float,
    dt: float,
    method: Integrator = "zoh",
) -> float:
    """One step of `mass dv/dt + damping v = force`, with the force held over the step.

    Units are consistent SI: linear (m/s, N, kg, N·s/m) or angular (rad/s, N·m, kg·m², N·m·s).

    Args:
        velocity: velocity at the start of the step.
        force: force (or torque) applied during the step.
        mass: mass (or moment of inertia), > 0.
        damping: damping coefficient, > 0.
        dt: step length, s, > 0.
        method: "zoh" for the exact solution (default), "euler" for forward Euler (T-11, T-12).

    Returns:
        Velocity at the end of the step.

    Raises:
        InputError: dt <= 0, or a non-finite velocity, force or dt.
        ConfigError: mass or damping not a positive finite number, or an unknown method.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise InputError(f"admittance step needs dt > 0 s, got {dt!r}")
    if not math.isfinite(velocity):
        raise InputError(f"admittance step got a non-finite velocity {velocity!r}")
    if not math.isfinite(force):
        raise InputError(f"admittance step got a non-finite force {force!r}")
    if not (math.isfinite(mass) and mass > 0):
        raise ConfigError(f"admittance mass (or inertia) must be a positive number, got {mass!r}")
    if not (math.isfinite(damping) and damping > 0):
        raise ConfigError(f"admittance damping must be a positive number, got {damping!r}")
    if method == "zoh":
        steady = force / damping
        # Written as a step from the steady state: when v == F/b the result is exactly F/b.
        return steady + (velocity - steady) * math.exp(-damping * dt / mass)
    if method == "euler":
        return velocity + dt * (force - damping * velocity) / mass
    raise ConfigError(f"admittance integrator must be 'zoh' or 'euler', got {method!r}")


@dataclass(frozen=True, slots=True)
class AdmittanceState:
    """Desired velocities produced by the admittance model.

    Attributes:
        u_d: desired forward speed, m/s (negative backwards).
        omega_d: desired yaw rate, rad/s (positive turns left).
    """

    u_d: float
    omega_d: float


class Admittance:
    """The linear and angular admittance with output saturation (SPEC 3).

    Mass, inertia, angular damping, integrator and limits come from `AdmittanceConfig`. The
    linear damping is given at every step (SPEC 9 adaptive damping). Saturation is applied to the
    stored state itself, not only to the output. An integrator held at the limit therefore has
    no wind-up, and it slows down as soon as the push drops.

    Args:
        config: admittance parameters; SPEC defaults if None.
    """

    def __init__(self, config: AdmittanceConfig | None = None) -> None:
        self.config = config if config is not None else AdmittanceConfig()
        self._u = 0.0
        self._omega = 0.0

    @property
    def state(self) -> AdmittanceState:
        return AdmittanceState(self._u, self._omega)

    @property
    def u_d(self) -> float:
        """Current desired forward speed, m/s."""
        return self._u

    @property
    def omega_d(self) -> float:
        """Current desired yaw rate, rad/s."""
        return self._omega

    def reset(self) -> None:
        """Both velocities back to zero."""
        self._u = 0.0
        self._omega = 0.0

    def set_state(self, u_d: float, omega_d: float) -> AdmittanceState:
        """Set the velocities (m/s, rad/s), e.g. from odometry; they are saturated to the limits.

        Raises:
            InputError: a non-finite value.
        """
        if not (math.isfinite(u_d) and math.isfinite(omega_d)):
            raise InputError(
                f"admittance state must be finite, got u_d={u_d!r}, omega_d={omega_d!r}"
            )
        self._u, self._omega = self._saturate(u_d, omega_d)
        return self.state

    def step(
        self,
        force_n: float,
        torque_nm: float,
        linear_damping_ns_per_m: float | None,
        dt: float,
    ) -> AdmittanceState:
        """Advance both axes by dt under F_h and tau_h (T-9..T-12, or their exact ZOH form).

        Args:
            force_n: F_h, N (positive forward).
            torque_nm: tau_h, N·m (positive turns left).
            linear_damping_ns_per_m: b_l for this step, N·s/m; None uses the configured
                (identified) value.
            dt: step length, s.

        Returns:
            The saturated desired velocities after the step.

        Raises:
            InputError: dt <= 0 or non-finite inputs.
            ConfigError: a non-positive damping.
        """
        cfg = self.config
        b_l = linear_damping_ns_per_m
        if b_l is None:
            b_l = cfg.linear_damping_ns_per_m
        if not (math.isfinite(b_l) and b_l > 0):
            raise ConfigError(f"linear_damping_ns_per_m must be a positive number, got {b_l!r}")
        u = admittance_step(self._u, force_n, cfg.mass_kg, b_l, dt, cfg.integrator)
        omega = admittance_step(
            self._omega, torque_nm, cfg.inertia_kgm2, cfg.angular_damping_nms, dt, cfg.integrator
        )
        self._u, self._omega = self._saturate(u, omega)
        return AdmittanceState(self._u, self._omega)

    def _saturate(self, u: float, omega: float) -> tuple[float, float]:
        cfg = self.config
        u = min(max(u, -cfg.v_max_backward_mps), cfg.v_max_forward_mps)
        omega = min(max(omega, -cfg.omega_max_radps), cfg.omega_max_radps)
        return u, omega
