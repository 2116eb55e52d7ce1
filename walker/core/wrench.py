"""Handle wrench processing: two-step bias, hands-on detection, deadband (SPEC 2).

Implements thesis 5.1.2 and 6.1: the static bias of T-32 (`F = F_measured - F_Bias`, the mean
over a rest window), the online grip bias detected from the window means M (T-33) and the squared
deviations s (T-34), and the combined inputs `F_h = F_L + F_R` (T-5) and
`tau_h = (F_R - F_L) * d` (T-6) with the deadbands of thesis 6.1.

Three layers, each usable on its own:

- `ChannelBias`: one channel (one axis of one sensor): static bias, rest-noise thresholds and the
  rest/steady detector over ring buffers.
- `HandleProcessor`: one handle sensor, i.e. its push and grip channels and the AT_REST / ENGAGED
  state machine that moves the online bias.
- `WrenchProcessor`: both handles, combined by `combine_handles` (T-5, T-6, deadbands, hands-on
  rule) into a `walker.core.record.WrenchInputs`.

Everything runs once per sensor sample (100 Hz). Per sample the work is a handful of float
operations on preallocated buffers; the vectorised checks over the deviation buffer run once per
window (every `window_samples` samples).

Tolerances (learned from the rest noise sigma at `tare`, SPEC 2 "thresholds learned from the
rest state"): the window means agree, and X_mu is near the static bias, within
`mean_tol = max(rest_floor_n, rest_mean_sigma * sigma / sqrt(window_samples))` (N); every squared
deviation is under `dev_tol = max(rest_floor_n, rest_dev_sigma * sigma) ** 2` (N²).

Resolution (where SPEC 2 and thesis 5.1.2 leave room; these are the choices implemented here):

1. Departure is detected per sample. Each new sample's squared deviation from the current X_mu
   is checked at once, because a grip shows first as single samples far from the rest level and
   waiting for the window to close would add up to 0.2 s of latency. The window means M, X_mu and
   the deviations of the buffered samples from the new X_mu are recomputed when a window closes.
2. Until the buffers fill (the first `n_deviations` samples after a reset or tare), the detector
   judges the samples it has, and X_mu is the static bias until the first window closes. In
   other words it assumes the sensor starts unloaded, which is what `tare` assumes too.
3. Timing of the online bias. "Its value is computed at the very moment the human grips the
   handles" is read as the mean of the `window_samples` raw samples that start with the first
   departing sample. Those samples are collected while the handle is already ENGAGED, and the
   bias is fixed when the last of them arrives (`window_samples - 1` samples after the
   departure). Taking the mean of the samples *before* the departure would give back the rest
   level (19 rest samples and 1 gripped sample), and the grip offset would stay in the reading.
   While the grip bias is being captured (0.2 s by default) the corrected outputs are 0 N, so
   the grip transient is never read as a push. The method cannot tell a grip from a push that
   starts at the same instant: a push inside the capture window becomes part of the bias until
   release. This limitation comes from the thesis' method and is not an artefact of the
   implementation.
3a. The capture window is `window_samples` samples *or* `window_samples / sample_rate_hz` of
   sensor time (frame stamps, 0.2 s), whichever ends first. A runner that steps the processor
   once per control cycle on the newest frame sees fewer samples when cycles are late (a busy
   computer); counted in samples alone, the window would then stretch over a push that starts
   0.3 s after the grip and take it into the bias, and the robot would roll back towards the
   user after release. The bias is the mean of the samples the window really holds.
4. A handle becomes ENGAGED when its grip channel departs from rest (SPEC 2 Resolution:
   hands-on comes from the grip axis), so a push on a handle nobody holds (a bump, a bag hung
   on it) never moves the robot. ENGAGED is the hands-on signal of the handle. It returns to
   AT_REST only when both channels are at rest *relative to the static bias*
   (unloaded), which needs a full deviation buffer of rest (`n_deviations` samples, 0.8 s by
   default). The bias then goes back to the static bias.
5. A wrench with a non-finite value in any of its six axes raises `InputError`, even in the axes
   that are not used: such a message cannot be trusted.
6. Before `tare` the static bias is 0 N and both tolerances use `rest_floor_n` alone.
   `reset()` clears the online state (buffers, engagement, online bias) but keeps the tare.
7. The per-handle deadband zeroes each handle's corrected push before T-5/T-6. The push values
   reported in `WrenchInputs` are taken before any deadband. This module does not zero F_h and
   tau_h when the hands are off: it only reports `hands_on`, and the controller decides what to
   do with it (SPEC 2: zero velocity).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from walker.core.config import WrenchConfig
from walker.core.messages import WRENCH_AXES, Wrench
from walker.core.record import WrenchInputs
from walker.errors import InputError

HandleState = Literal["at_rest", "engaged"]


class ChannelBias:
    """Two-step bias and rest detector of one channel (one axis of one sensor), in N.

    Step one (T-32) is `tare`: the static bias is the mean of a rest window, and its noise sigma
    sets the rest tolerances. Step two (T-33, T-34): `update` pushes one raw sample. Every
    `window_samples` samples the window mean joins the last `n_means` means M. X_mu is their
    mean, and the last `n_deviations` squared deviations from X_mu are checked against the
    deviation tolerance. The online bias itself is moved by the owner (`HandleProcessor`)
    through `fix_bias` and `release_bias`.

    Args:
        config: wrench configuration (window sizes, tolerance factors); SPEC defaults if None.
        name: channel name used in error messages, e.g. "left fz".
    """

    def __init__(self, config: WrenchConfig | None = None, name: str = "channel") -> None:
        cfg = config if config is not None else WrenchConfig()
        self.name = name
        self._w = cfg.window_samples
        self._k = cfg.n_means
        self._n = cfg.n_deviations
        self._floor = cfg.rest_floor_n
        self._mean_sigma = cfg.rest_mean_sigma
        self._dev_sigma = cfg.rest_dev_sigma
        # One raw ring serves both the deviation check (last n) and the bias capture (last w).
        self._size = max(self._n, self._w)
        self._raw = np.zeros(self._size, dtype=np.float64)
        self._dev2 = np.empty(self._size, dtype=np.float64)  # scratch for the window check
        self._means = [0.0] * self._k  # a few floats: a list is cheaper than an array here
        self._static = 0.0
        self._sigma: float | None = None
        self._mean_tol = self._floor
        self._dev_tol = self._floor * self._floor
        self.reset()

    # -- calibration ---------------------------------------------------------------------

    def tare(self, samples: ArrayLike) -> None:
        """Step one (T-32): set the static bias and the rest noise from an unloaded window.

        Args:
            samples: raw readings of this channel at rest, N, shape (n,), n >= 2.

        Raises:
            InputError: fewer than two samples, a non-1-D array or a non-finite value.
        """
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 1 or x.size < 2:
            raise InputError(
                f"{self.name}: tare needs a 1-D window of at least 2 samples, got shape {x.shape}"
            )
        if not np.all(np.isfinite(x)):
            raise InputError(f"{self.name}: tare window contains non-finite values")
        self._static = float(x.mean())
        # Sample (ddof=1) standard deviation: the window is a sample of the sensor noise.
        self._sigma = float(x.std(ddof=1))
        self._mean_tol = max(self._floor, self._mean_sigma * self._sigma / math.sqrt(self._w))
        self._dev_tol = max(self._floor, self._dev_sigma * self._sigma) ** 2
        self.reset()

    def reset(self) -> None:
        """Forget the online state (buffers, online bias); keep the static bias and tolerances."""
        self._count = 0
        self._window_sum = 0.0
        self._window_fill = 0
        self._n_means = 0
        self._mean_head = 0
        self._x_mu = self._static
        self._last_violation = -1
        self._means_agree = True
        self._near_static = True
        self._bias = self._static
        self._fixed = False

    # -- per sample ------------------------------------------------------------------------

    def update(self, x: float) -> None:
        """Push one raw sample (N) into the detector.

        Raises:
            InputError: x is not finite (it would poison every later window).
        """
        if not math.isfinite(x):
            raise InputError(f"{self.name}: non-finite sample {x!r}")
        i = self._count
        self._raw[i % self._size] = x
        self._count = i + 1
        d = x - self._x_mu
        if d * d > self._dev_tol:
            self._last_violation = i
        self._window_sum += x
        self._window_fill += 1
        if self._window_fill == self._w:
            self._close_window()

    def _close_window(self) -> None:
        mean = self._window_sum / self._w
        # Restart the sum each window so rounding cannot accumulate over a long run.
        self._window_sum = 0.0
        self._window_fill = 0
        self._means[self._mean_head] = mean
        self._mean_head = (self._mean_head + 1) % self._k
        self._n_means = min(self._n_means + 1, self._k)
        means = self._means if self._n_means == self._k else self._means[: self._n_means]
        lo, hi = min(means), max(means)
        self._x_mu = sum(means) / self._n_means
        self._means_agree = hi - lo <= self._mean_tol
        self._near_static = abs(self._x_mu - self._static) <= self._mean_tol
        # s (T-34) is defined against the new X_mu: re-judge the buffered samples against it.
        c = self._count
        if c >= self._size and self._size == self._n:
            # Usual case: the full ring is exactly the last n samples, in rotated order.
            dev2 = self._dev2
            np.subtract(self._raw, self._x_mu, out=dev2)
            np.multiply(dev2, dev2, out=dev2)
            if dev2.max() <= self._dev_tol:
                self._last_violation = -1
                return
            bad = np.flatnonzero(dev2 > self._dev_tol)
            # Ring slot p last held sample c - 1 - ((c - 1 - p) mod size): keep the youngest.
            self._last_violation = c - 1 - int(((c - 1 - bad) % self._size).min())
            return
        n = min(c, self._n)
        dev2 = (self._raw[np.arange(c - n, c) % self._size] - self._x_mu) ** 2
        bad = np.flatnonzero(dev2 > self._dev_tol)
        self._last_violation = c - n + int(bad[-1]) if bad.size else -1

    # -- state -------------------------------------------------------------------------------

    @property
    def steady(self) -> bool:
        """The last means agree and the last squared deviations are all within tolerance."""
        return self._means_agree and self._last_violation < max(self._count - self._n, 0)

    @property
    def at_rest(self) -> bool:
        """Steady and X_mu within the mean tolerance of the static bias (unloaded)."""
        return self._near_static and self.steady

    @property
    def static_bias(self) -> float:
        """Static bias from `tare` (T-32), N; 0 before tare."""
        return self._static

    @property
    def bias(self) -> float:
        """Bias currently subtracted from the raw readings, N (static, or the online bias)."""
        return self._bias

    @property
    def bias_fixed(self) -> bool:
        """True while an online bias replaces the static one."""
        return self._fixed

    @property
    def sigma(self) -> float | None:
        """Rest noise standard deviation from `tare`, N; None before tare."""
        return self._sigma

    @property
    def mean_tolerance_n(self) -> float:
        """Tolerance on the spread of M and on |X_mu - static bias|, N."""
        return self._mean_tol

    @property
    def deviation_tolerance_n2(self) -> float:
        """Tolerance on each squared deviation (T-34), N²."""
        return self._dev_tol

    @property
    def x_mu(self) -> float:
        """X_mu: mean of the last window means, N (the static bias before the first window)."""
        return self._x_mu

    @property
    def n_samples(self) -> int:
        """Samples pushed since the last reset or tare."""
        return self._count

    def recent_mean(self) -> float:
        """Mean of the last `window_samples` raw samples (fewer after a reset), N.

        Returns the static bias when no sample has arrived yet.
        """
        c = self._count
        n = min(c, self._w)
        if n == 0:
            return self._static
        return float(self._raw[np.arange(c - n, c) % self._size].mean())

    def fix_bias(self, n_samples: int | None = None) -> float:
        """Replace the bias by the mean of the last `n_samples` raw samples (default and at
        most `window_samples`) and keep it until `release_bias`; returns it, N."""
        if n_samples is None or n_samples >= self._w:
            self._bias = self.recent_mean()
        else:
            c = self._count
            n = max(1, min(n_samples, c))
            self._bias = float(self._raw[np.arange(c - n, c) % self._size].mean())
        self._fixed = True
        return self._bias

    def release_bias(self) -> None:
        """Return to the static bias."""
        self._bias = self._static
        self._fixed = False


@dataclass(frozen=True, slots=True)
class HandleReading:
    """Output of one handle for one sample.

    Attributes:
        push_n: bias-corrected push force, `push_sign * (raw - bias)`, N; 0 while capturing.
        grip_n: bias-corrected grip force, `raw - bias`, N; 0 while capturing.
        hands_on: the handle is ENGAGED.
        capturing: the online bias is being measured (first `window_samples` engaged samples).
    """

    push_n: float
    grip_n: float
    hands_on: bool
    capturing: bool


def _axis_slot(axis: str) -> tuple[bool, int]:
    """(is_force, index) of an axis name, resolved once so the per-sample read is a lookup."""
    if axis not in WRENCH_AXES:
        raise InputError(f"unknown wrench axis {axis!r}; expected one of "
                         f"{' '.join(WRENCH_AXES)}")
    i = WRENCH_AXES.index(axis)
    return i < 3, i % 3


class HandleProcessor:
    """One handle sensor: push and grip channels, bias state machine, hands-on (SPEC 2).

    AT_REST: readings are corrected by the static bias. When the grip channel departs from
    rest, the handle becomes ENGAGED (hands on). Each channel's online bias is the mean of the first
    `window_samples` engaged samples (Resolution 3), and it stays fixed while the handle is
    engaged. When both channels are at rest relative to the static bias, the handle goes back to
    AT_REST and the static bias.

    Args:
        config: wrench configuration (axes, push sign, windows, tolerances).
        name: handle name for messages, e.g. "left".
    """

    def __init__(self, config: WrenchConfig | None = None, name: str = "handle") -> None:
        self.config = config if config is not None else WrenchConfig()
        self.name = name
        self._push_axis = self.config.push_axis
        self._grip_axis = self.config.grip_axis
        self._push_slot = _axis_slot(self._push_axis)
        self._grip_slot = _axis_slot(self._grip_axis)
        self._sign = float(self.config.push_sign)
        self._push = ChannelBias(self.config, f"{name} {self._push_axis}")
        self._grip = ChannelBias(self.config, f"{name} {self._grip_axis}")
        self._engaged = False
        self._capture_left = 0
        self._capture_n = 0  # samples in the capture window so far
        self._capture_until = math.inf  # frame stamp that closes the capture window, s
        # Half a sample of slack, so a window of frames stamped on time closes on its last one.
        self._capture_span_s = (self.config.window_samples - 0.5) / self.config.sample_rate_hz

    @property
    def push_channel(self) -> ChannelBias:
        return self._push

    @property
    def grip_channel(self) -> ChannelBias:
        return self._grip

    @property
    def state(self) -> HandleState:
        return "engaged" if self._engaged else "at_rest"

    @property
    def hands_on(self) -> bool:
        return self._engaged

    def tare(self, wrenches: Sequence[Wrench]) -> None:
        """Static bias (T-32) of both channels from readings taken with no load.

        Args:
            wrenches: raw readings of this handle at rest, at least 2.

        Raises:
            InputError: too few readings or a non-finite value.
        """
        for w in wrenches:
            self.check(w)
        self._push.tare([self._read(w, self._push_slot) for w in wrenches])
        self._grip.tare([self._read(w, self._grip_slot) for w in wrenches])
        self._engaged = False
        self._capture_left = 0

    def reset(self) -> None:
        """Back to AT_REST with the static bias, empty buffers; the tare is kept."""
        self._push.reset()
        self._grip.reset()
        self._engaged = False
        self._capture_left = 0

    def update(self, wrench: Wrench) -> HandleReading:
        """Process one raw reading of this handle's sensor.

        Args:
            wrench: raw reading in the sensor frame (force N, torque N·m).

        Returns:
            The corrected push and grip forces (N) and the hands-on flag.

        Raises:
            InputError: a non-finite value in any axis, naming the handle and the axis.
        """
        self.check(wrench)
        return self._advance(wrench)

    def _advance(self, wrench: Wrench) -> HandleReading:
        push_raw = self._read(wrench, self._push_slot)
        grip_raw = self._read(wrench, self._grip_slot)
        push, grip = self._push, self._grip
        push.update(push_raw)
        grip.update(grip_raw)
        if self._engaged:
            if push.at_rest and grip.at_rest:
                self._engaged = False
                self._capture_left = 0
                push.release_bias()
                grip.release_bias()
            elif self._capture_left > 0:
                self._capture_left -= 1
                self._capture_n += 1
                if self._capture_left == 0 or wrench.stamp_s >= self._capture_until:
                    # Resolution 3a: the window closes on samples or on sensor time, whichever
                    # comes first, so a runner that misses frames still captures 0.2 s.
                    self._capture_left = 0
                    push.fix_bias(self._capture_n)
                    grip.fix_bias(self._capture_n)
        elif not grip.at_rest:
            self._engaged = True
            # The departing sample is the first of the capture window (Resolution 3).
            self._capture_left = self.config.window_samples - 1
            self._capture_n = 1
            self._capture_until = wrench.stamp_s + self._capture_span_s
        if self._capture_left > 0:
            return HandleReading(0.0, 0.0, True, True)
        return HandleReading(
            self._sign * (push_raw - push.bias), grip_raw - grip.bias, self._engaged, False
        )

    @staticmethod
    def _read(wrench: Wrench, slot: tuple[bool, int]) -> float:
        return float((wrench.force_n if slot[0] else wrench.torque_nm)[slot[1]])

    def check(self, wrench: Wrench) -> None:
        """Raise `InputError` naming the handle and the axis if any value is not finite."""
        values = (*wrench.force_n, *wrench.torque_nm)
        for axis, v in zip(WRENCH_AXES, values, strict=True):
            if not math.isfinite(v):
                raise InputError(
                    f"{self.name} handle wrench at t={wrench.stamp_s} s has non-finite "
                    f"{axis} = {v!r}"
                )


def combine_handles(
    push_left_n: float,
    push_right_n: float,
    hands_on_left: bool,
    hands_on_right: bool,
    config: WrenchConfig | None = None,
) -> WrenchInputs:
    """Deadbands (thesis 6.1), F_h (T-5), tau_h (T-6) and the hands-on rule.

    Args:
        push_left_n, push_right_n: bias-corrected push of each handle, N (positive forward).
        hands_on_left, hands_on_right: engagement of each handle.
        config: deadbands, handle offset d (m) and hands-on mode.

    Returns:
        The processed inputs. F_h is N, tau_h is N·m, and a positive tau_h turns left.
    """
    cfg = config if config is not None else WrenchConfig()
    db = cfg.deadband_handle_n
    f_l = push_left_n if abs(push_left_n) >= db else 0.0
    f_r = push_right_n if abs(push_right_n) >= db else 0.0
    force = f_l + f_r
    force_db = abs(force) < cfg.deadband_force_n
    if force_db:
        force = 0.0
    torque = (f_r - f_l) * cfg.handle_offset_m
    torque_db = abs(torque) < cfg.deadband_torque_nm
    if torque_db:
        torque = 0.0
    if cfg.hands_on_mode == "both":
        hands_on = hands_on_left and hands_on_right
    else:
        hands_on = hands_on_left or hands_on_right
    return WrenchInputs(
        push_left_n=push_left_n,
        push_right_n=push_right_n,
        force_n=force,
        torque_nm=torque,
        hands_on_left=hands_on_left,
        hands_on_right=hands_on_right,
        hands_on=hands_on,
        force_in_deadband=force_db,
        torque_in_deadband=torque_db,
    )


class WrenchProcessor:
    """Both handle sensors to the controller's inputs (SPEC 2).

    Args:
        config: wrench configuration; SPEC defaults if None.
    """

    def __init__(self, config: WrenchConfig | None = None) -> None:
        self.config = config if config is not None else WrenchConfig()
        self.left = HandleProcessor(self.config, "left")
        self.right = HandleProcessor(self.config, "right")

    def tare(self, left: Sequence[Wrench], right: Sequence[Wrench]) -> None:
        """Static bias (T-32) of both sensors from unloaded readings (at least 2 each)."""
        self.left.tare(left)
        self.right.tare(right)

    def reset(self) -> None:
        """Clear the online state of both handles; the tare is kept."""
        self.left.reset()
        self.right.reset()

    def process(self, left: Wrench, right: Wrench) -> WrenchInputs:
        """One sample of both sensors to F_h, tau_h and hands-on.

        Args:
            left, right: raw readings of the left and right handle sensors.

        Raises:
            InputError: a non-finite value, naming the handle and the axis.
        """
        # Check both before advancing either, so a bad message leaves the two handles in step.
        self.left.check(left)
        self.right.check(right)
        lr = self.left._advance(left)
        rr = self.right._advance(right)
        return combine_handles(lr.push_n, rr.push_n, lr.hands_on, rr.hands_on, self.config)
