"""Synthetic demonstrations from a known admittance model, for tests and benchmarks (SPEC 4).

Each basic movement of thesis 5.3 gets a push profile (force F_h and torque tau_h) with a
smooth start and stop, a speed-dependent amplitude and a random modulation of several
frequencies, so that mass and damping are both excited. The velocities are the exact response
of the SPEC 3 mass-damper (T-3, T-4) to the force interpolated linearly between samples
(first-order hold), then sensor noise and a per-handle bias are added. The identification
(T-13..T-19) should recover the parameters these were generated with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from walker.core.config import AdmittanceConfig, WrenchConfig
from walker.errors import ConfigError
from walker.learn.recordings import MOVEMENTS, SPEEDS, Recording

SPEED_SCALE: dict[str, float] = {"slow": 0.6, "medium": 1.0, "fast": 1.5}
"""Push amplitude and tempo per speed label."""

DEFAULT_DURATION_S: dict[str, float] = {"slow": 24.0, "medium": 18.0, "fast": 14.0}
"""Demonstrations take longer when slow, so their lengths differ as in thesis 5.4.1."""


@dataclass(frozen=True)
class SensorNoise:
    """Measurement noise and bias added to a synthetic demonstration.

    Attributes:
        force_n: standard deviation of each handle's push force, N.
        speed_mps: standard deviation of the encoder speed, m/s.
        rate_radps: standard deviation of the encoder yaw rate, rad/s.
        left_bias_n, right_bias_n: constant offset of each handle sensor, N.
    """

    force_n: float = 0.3
    speed_mps: float = 0.005
    rate_radps: float = 0.005
    left_bias_n: float = 0.0
    right_bias_n: float = 0.0

    def __post_init__(self) -> None:
        for name in ("force_n", "speed_mps", "rate_radps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"noise.{name} must be a number >= 0, got {value!r}")


NO_NOISE = SensorNoise(0.0, 0.0, 0.0)


def first_order_hold_response(
    effort: NDArray[np.float64], dt_s: float, mass_or_inertia: float, damping: float,
    x0: float = 0.0,
) -> NDArray[np.float64]:
    """Exact response of `M dx + B x = e(t)` to e linear between samples (first-order hold).

    On each step e(t) = e_k + s (t - t_k), s = (e_{k+1} - e_k) / dt, whose particular solution
    is x_p(t) = (e(t) - s M / B) / B; the homogeneous part decays by a = exp(-B dt / M).

    Args:
        effort: samples of e, N or N·m, shape (n,).
        dt_s: sample period, s.
        mass_or_inertia, damping: M and B, > 0.
        x0: x at the first sample.

    Returns:
        x at the samples, shape (n,).
    """
    e = np.asarray(effort, dtype=np.float64)
    a = math.exp(-damping * dt_s / mass_or_inertia)
    slope = np.diff(e) / dt_s
    lag = slope * mass_or_inertia / damping
    drive = (e[1:] - lag) / damping - a * (e[:-1] - lag) / damping
    x = np.empty_like(e)
    x[0] = 0.0
    x[1:] = lfilter([1.0], [1.0, -a], drive)
    return x + x0 * a ** np.arange(e.size)


def _envelope(t: NDArray[np.float64], start: float, stop: float, ramp: float
              ) -> NDArray[np.float64]:
    up = np.clip((t - start) / ramp, 0.0, 1.0)
    down = np.clip((stop - t) / ramp, 0.0, 1.0)
    # Raised-cosine ramps: the push starts and ends without a jump.
    return (0.5 - 0.5 * np.cos(np.pi * up)) * (0.5 - 0.5 * np.cos(np.pi * down))


def push_profile(
    movement: str, speed: str, t: NDArray[np.float64], rng: np.random.Generator,
    *, rest_s: float = 1.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Force F_h (N) and torque tau_h (N·m) of one demonstration, shape (n,) each.

    The push is zero for `rest_s` at both ends. Amplitudes scale with `SPEED_SCALE`.
    """
    if movement not in MOVEMENTS:
        raise ConfigError(f"unknown movement {movement!r}; expected one of {', '.join(MOVEMENTS)}")
    if speed not in SPEEDS:
        raise ConfigError(f"unknown speed {speed!r}; expected one of {', '.join(SPEEDS)}")
    s = SPEED_SCALE[speed]
    start, stop = t[0] + rest_s, t[-1] - rest_s
    span = stop - start
    env = _envelope(t, start, stop, min(1.5, span / 4))
    tau_rel = np.clip((t - start) / span, 0.0, 1.0)

    def modulation() -> NDArray[np.float64]:
        # Up to 1 Hz and up to +-90 %: a person's push varies with every step.
        freqs = rng.uniform(0.25, 1.0, 3)
        amps = rng.uniform(0.15, 0.3, 3)
        phases = rng.uniform(0.0, 2 * np.pi, 3)
        waves = zip(freqs, amps, phases, strict=True)
        return 1.0 + sum(a * np.sin(2 * np.pi * f * t + p) for f, a, p in waves)

    def alternating(periods: float) -> NDArray[np.float64]:
        return np.sin(2 * np.pi * periods * tau_rel + rng.uniform(-0.3, 0.3))

    zero = np.zeros_like(t)
    side = -1.0 if movement.endswith("_right") else 1.0
    gain = s * rng.uniform(0.85, 1.15)
    if movement == "forward":
        return 18.0 * gain * env * modulation(), zero
    if movement == "backward":
        return -12.0 * gain * env * modulation(), zero
    if movement == "back_forth":
        return 20.0 * gain * env * alternating(round(2 + 2 * s)) * modulation(), zero
    if movement.startswith("turn360"):
        return zero, side * 3.0 * gain * env * modulation()
    if movement == "left_right":
        return zero, 4.0 * gain * env * alternating(round(2 + 2 * s)) * modulation()
    force = 15.0 * gain * env * modulation()
    if movement.startswith("l_curve"):
        bump = np.exp(-0.5 * ((tau_rel - 0.5) / 0.12) ** 2)
        return force, side * 3.0 * gain * env * bump
    return force, side * 3.0 * gain * env * alternating(1.0)  # S curve


def synthesize_recording(
    movement: str,
    speed: str,
    rng: np.random.Generator,
    *,
    params: AdmittanceConfig | None = None,
    noise: SensorNoise | None = None,
    duration_s: float | None = None,
    rate_hz: float = 100.0,
    rest_s: float = 1.0,
    handle_offset_m: float = WrenchConfig.handle_offset_m,
    path: Path | str | None = None,
    index: int = 1,
) -> Recording:
    """One synthetic demonstration of a basic movement.

    Args:
        movement, speed: labels (CONTRACTS.md).
        rng: source of the random profile and the noise (same seed, same recording).
        params: the true model (SPEC 3 defaults: the thesis' identified values).
        noise: sensor noise and bias (default `SensorNoise()`).
        duration_s: length, s (default by speed, `DEFAULT_DURATION_S`).
        rate_hz: sample rate, Hz.
        rest_s: rest without push at the start and the end, s.
        handle_offset_m: d of T-6, m, to split the torque between the handles.
        path: recorded path (default `<movement>_<speed>_<index>.csv`).
        index: repetition number used in the default path.
    """
    p = params or AdmittanceConfig()
    nz = noise or SensorNoise()
    duration = DEFAULT_DURATION_S.get(speed, 18.0) if duration_s is None else duration_s
    if not (rate_hz > 0 and duration > 2 * rest_s):
        raise ConfigError(f"need rate_hz > 0 and duration_s > 2 rest_s, got {rate_hz}, {duration}")
    dt = 1.0 / rate_hz
    t = np.arange(int(round(duration * rate_hz)) + 1, dtype=np.float64) * dt
    force, torque = push_profile(movement, speed, t, rng, rest_s=rest_s)
    v = first_order_hold_response(force, dt, p.mass_kg, p.linear_damping_ns_per_m)
    omega = first_order_hold_response(torque, dt, p.inertia_kgm2, p.angular_damping_nms)
    # Invert T-5/T-6: F_L + F_R = F_h and (F_R - F_L) d = tau_h.
    left = force / 2 - torque / (2 * handle_offset_m)
    right = force / 2 + torque / (2 * handle_offset_m)
    n = t.size
    left = left + nz.left_bias_n + rng.normal(0.0, nz.force_n, n)
    right = right + nz.right_bias_n + rng.normal(0.0, nz.force_n, n)
    v = v + rng.normal(0.0, nz.speed_mps, n)
    omega = omega + rng.normal(0.0, nz.rate_radps, n)
    where = Path(path) if path is not None else Path(f"{movement}_{speed}_{index}.csv")
    return Recording(where, movement, speed, t=t, left_fz=left, right_fz=right, v=v, omega=omega)


def synthesize_set(
    movements: tuple[str, ...],
    rng: np.random.Generator,
    *,
    speeds: tuple[str, ...] = SPEEDS,
    repetitions: int = 1,
    **kwargs: object,
) -> list[Recording]:
    """Demonstrations of each movement at each speed, `repetitions` times (thesis 5.3: 3)."""
    return [
        synthesize_recording(m, s, rng, index=i + 1, **kwargs)  # type: ignore[arg-type]
        for m in movements for s in speeds for i in range(repetitions)
    ]
