"""Configuration of the control loop (`walker.runtime.loop`): safety thresholds and timing.

`SafetyConfig` holds the thresholds of the loop's safety rules (stale F/T frames and scans, the
device watchdog, over-range frames, the tare window, start-up); `LoopConfig` its timing (rate,
spin, thread switch interval, F/T phase alignment). Robot profiles (`walker.runtime.profile`)
fill the first from `safety:`; the simulator sets both for its simulated clock
(`walker.sim.harness`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from walker.errors import ConfigError


def _check_positive(section: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{section}.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class SafetyConfig:
    """Safety thresholds of the loop (module docstring).

    Attributes:
        ft_stale_s: F/T frames older than this give a zero command, s.
        lidar_stale_s: scans older than this forbid forward motion, s.
        watchdog_s: device-side watchdog: drives stop when commands stop this long, s.
        fault_check_s: how often `io.fault()` is asked, s (a RoboClaw answers over serial).
        max_force_n: a force axis beyond +-this is an over-range frame (dropped), N.
        max_torque_nm: a torque axis beyond +-this is an over-range frame (dropped), N·m.
        tare_s: length of the hands-off window for the tare, s.
        startup_timeout_s: wait for every stream's first sample, s.
    """

    ft_stale_s: float = 0.030
    lidar_stale_s: float = 0.150
    watchdog_s: float = 0.2
    fault_check_s: float = 0.05
    max_force_n: float = 500.0
    max_torque_nm: float = 20.0
    tare_s: float = 0.5
    startup_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        _check_positive("safety", ft_stale_s=self.ft_stale_s, lidar_stale_s=self.lidar_stale_s,
                        watchdog_s=self.watchdog_s, fault_check_s=self.fault_check_s,
                        max_force_n=self.max_force_n, max_torque_nm=self.max_torque_nm,
                        tare_s=self.tare_s, startup_timeout_s=self.startup_timeout_s)


@dataclass(frozen=True)
class LoopConfig:
    """Timing of the loop.

    Attributes:
        rate_hz: control rate, Hz (SPEC 1: 100 Hz).
        spin_s: busy-wait before each deadline, s (sleep alone overshoots).
        switch_interval_s: Python's thread switch interval during the run, s (the default 5 ms
            would let a driver or logger thread hold the interpreter past a deadline); None
            leaves it alone. Restored afterwards.
        align_margin_s: start the cycles this long after the F/T frames' arrival phase, s,
            which minimises the frame-to-command latency; None starts at once.
    """

    rate_hz: float = 100.0
    spin_s: float = 0.0005
    switch_interval_s: float | None = 0.0005
    align_margin_s: float | None = 0.001

    def __post_init__(self) -> None:
        _check_positive("loop", rate_hz=self.rate_hz)
        if not (math.isfinite(self.spin_s) and 0 <= self.spin_s < 1.0 / self.rate_hz):
            raise ConfigError(f"loop.spin_s must be in [0, period), got {self.spin_s!r}")
        if self.switch_interval_s is not None:
            _check_positive("loop", switch_interval_s=self.switch_interval_s)
        if self.align_margin_s is not None and not (
                math.isfinite(self.align_margin_s)
                and 0 <= self.align_margin_s < 1.0 / self.rate_hz):
            raise ConfigError(f"loop.align_margin_s must be in [0, period) or None, got "
                              f"{self.align_margin_s!r}")
