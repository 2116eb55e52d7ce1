"""Learning the admittance parameters from demonstrations (SPEC 4; thesis 3.4, 5.4, T-13..T-19).

The decoupled mass-damper model of SPEC 3 (T-3, T-4), `m du/dt + b_l u = F_h` and
`J dw/dt + b_a w = tau_h`, is fitted to demonstrations of the unmotorised rollator:

1. Bias removal. When a recording starts at rest (the smoothed velocity below `rest_speed_mps`,
   the smoothed yaw rate below `rest_rate_radps`, and each smoothed handle force within
   `rest_force_n` of its initial level, for at least `bias_min_samples` samples), the mean push
   force of each handle over those leading rest samples, less the last half window, is the
   sensor's bias and is subtracted (the static bias of T-32, per recording because the grip bias
   changes every time the handles are gripped, SPEC 2). A recording that starts in motion keeps
   its forces as recorded. The force condition matters: a push starts before the speed crosses
   any threshold (a mass accelerates from zero speed; a real rollator also has static friction),
   so a rest detected from the velocity alone would average the start of the push into the bias;
   the last half window goes for the same reason (a centred filter crosses a threshold only once
   the push is under way).
2. Combined inputs (T-5, T-6): `F_h = F_L + F_R`, `tau_h = (F_R - F_L) * d` with d the handle
   offset (0.243 m).
3. Savitzky-Golay smoothing of forces and velocities and the S-G first derivative for the
   accelerations (`scipy.signal.savgol_filter`). Defaults: 51 samples, cubic, i.e. 0.51 s at
   100 Hz (about 5 Hz bandwidth, far above a walking push, well below the encoder noise). The
   same filter is applied to force and velocity, so the model relation survives filtering. The
   first and last half windows, where the filter extrapolates a polynomial instead of filtering,
   are left out of the fit (`trim_edges`). Recordings with irregular stamps (more than 1 %
   jitter) are first resampled linearly on a uniform grid at their median period.
   Gaps: a step in time longer than `gap_periods` (5) median periods, 50 ms at 100 Hz, is a gap
   (logging paused, a lost stretch of a bag). Up to four missing samples in a row are bridged by
   that linear resampling, which the 51-sample filter smooths over; a longer hole would put an
   invented straight line, and its false acceleration, into the fit. So a recording is split at
   its gaps into stretches that are filtered, differentiated, trimmed and validated separately
   (nothing is filtered or differentiated across a gap) and then stacked again as one
   demonstration. A stretch shorter than the filter window is left out, with a note. The bias of
   step 1 comes from the start of the first stretch and applies to all (one grip per recording).
4. Equalising lengths (thesis 5.4.1) so every demonstration weighs the same: `interpolate`
   stretches each to the longest (the thesis' choice), `sample` picks evenly spaced samples of
   each down to the shortest. Per movement, the demonstrations of that movement are equalised;
   for the final (stacked) fit, all demonstrations of the model are equalised together.
5. Least squares (T-13..T-19, SPEC 4 Resolution): the residual `e = u - (F - m du)/b` is linear
   in theta = (1/b, m/b), so the minimiser is the ordinary least-squares solution of
   `u ~ theta1 F - theta2 du`; b = 1/theta1, m = theta2/theta1. Standard errors come from the
   residual variance and (A^T A)^-1, propagated to (m, b) by the delta method. They assume
   independent residuals; smoothed residuals are correlated, so treat them as lower bounds.
   A design with a zero column (no force, or no acceleration), a condition number (of the
   column-normalised design) above `max_condition`, a relative standard error above
   `max_relative_stderr`, or b <= 0 or m <= 0 is refused.
6. Validation (thesis 5.4.2): the identified model, integrated exactly with a zero-order hold
   (SPEC 3), is driven by the recorded smoothed force/torque from the recorded initial velocity
   (its S-G estimate, again at the start of every stretch between gaps) and compared with the
   recorded velocity: RMSE, NRMSE (by the recorded range) and R^2.

Linear model from forward, backward, back_forth; angular from turn360_left, turn360_right,
left_right; L and S curves only validate.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from walker.core.config import WrenchConfig
from walker.errors import ConfigError, IdentificationError, InputError, RecordingError
from walker.learn.recordings import MOVEMENTS, Recording

Model = Literal["linear", "angular"]
Equalize = Literal["interpolate", "sample"]

EQUALIZE_MODES: tuple[Equalize, ...] = ("interpolate", "sample")
LINEAR_MOVEMENTS: tuple[str, ...] = ("forward", "backward", "back_forth")
ANGULAR_MOVEMENTS: tuple[str, ...] = ("turn360_left", "turn360_right", "left_right")
VALIDATION_MOVEMENTS: tuple[str, ...] = tuple(
    m for m in MOVEMENTS if m not in LINEAR_MOVEMENTS + ANGULAR_MOVEMENTS
)
MODEL_MOVEMENTS: dict[Model, tuple[str, ...]] = {
    "linear": LINEAR_MOVEMENTS, "angular": ANGULAR_MOVEMENTS,
}

# Irregular stamps above this fraction of the median period are resampled before filtering.
_JITTER_TOLERANCE = 0.01


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of the identification pipeline (SPEC 4).

    Attributes:
        window: Savitzky-Golay window, samples (odd, > polyorder); 51 = 0.51 s at 100 Hz.
        polyorder: Savitzky-Golay polynomial order.
        equalize: how demonstrations are brought to one length for the final fit:
            "interpolate" (to the longest, thesis 5.4.1) or "sample" (to the shortest).
        handle_offset_m: distance d of each handle from the rotation axis, m (T-6).
        rest_speed_mps: |v| at or below this counts as rest for the bias, m/s (about four
            standard deviations of encoder speed noise after smoothing).
        rest_rate_radps: |omega| at or below this counts as rest for the bias, rad/s.
        rest_force_n: a smoothed handle force further than this from its initial level (mean of
            the first `bias_min_samples`) ends the rest, N (about seven standard deviations of
            0.3 N sensor noise after smoothing).
        bias_min_samples: fewest leading rest samples for a bias estimate (one SPEC 2 window).
        trim_edges: leave the first and last half window out of the fit.
        max_condition: largest accepted condition number of the column-normalised design.
        max_relative_stderr: largest accepted standard error of m or b relative to the value.
        gap_periods: a step in time longer than this many median sample periods is a gap that
            splits the recording (5: 50 ms at 100 Hz; module docstring, step 3).
    """

    window: int = 51
    polyorder: int = 3
    equalize: Equalize = "interpolate"
    handle_offset_m: float = WrenchConfig.handle_offset_m
    rest_speed_mps: float = 0.02
    rest_rate_radps: float = 0.05
    rest_force_n: float = 0.5
    bias_min_samples: int = 20
    trim_edges: bool = True
    max_condition: float = 1e3
    max_relative_stderr: float = 0.5
    gap_periods: float = 5.0

    def __post_init__(self) -> None:
        if not (isinstance(self.window, int) and self.window >= 3 and self.window % 2 == 1):
            raise ConfigError(f"identify.window must be an odd integer >= 3, got {self.window!r}")
        if not (isinstance(self.polyorder, int) and 1 <= self.polyorder < self.window):
            raise ConfigError("identify.polyorder must be an integer in [1, window), got "
                              f"{self.polyorder!r} (window {self.window})")
        if self.equalize not in EQUALIZE_MODES:
            raise ConfigError("identify.equalize must be 'interpolate' or 'sample', got "
                              f"{self.equalize!r}")
        if not (isinstance(self.bias_min_samples, int) and self.bias_min_samples >= 1):
            raise ConfigError("identify.bias_min_samples must be an integer >= 1, got "
                              f"{self.bias_min_samples!r}")
        for name in ("handle_offset_m", "rest_speed_mps", "rest_rate_radps", "rest_force_n",
                     "max_condition",
                     "max_relative_stderr"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and not math.isnan(value)):
                raise ConfigError(f"identify.{name} must be a positive number, got {value!r}")
        if not (isinstance(self.gap_periods, (int, float)) and self.gap_periods > 1):
            raise ConfigError("identify.gap_periods must be a number > 1 (sample periods), got "
                              f"{self.gap_periods!r}")


# ---------------------------------------------------------------------------------------------
# Pre-processing


@dataclass(frozen=True, eq=False)
class PreparedRecording:
    """A recording after bias removal, smoothing and differentiation, on a uniform grid.

    A recording with time gaps is kept as its stretches between the gaps, one after the other
    in every array (`t` jumps at a gap); `segments` says where each lies.

    Attributes:
        recording: the source recording.
        dt_s: sample period of the grid, s.
        t: grid times, s, shape (n,).
        left_bias_n, right_bias_n: bias removed from each handle's push force, N (0 if the
            recording does not start at rest).
        rest_samples: leading samples at rest (those the bias was averaged over if at least
            `bias_min_samples`).
        force_n: smoothed F_h, N, shape (n,).
        torque_nm: smoothed tau_h, N·m, shape (n,).
        v, dv: smoothed speed (m/s) and its S-G derivative (m/s²), shape (n,).
        omega, domega: smoothed yaw rate (rad/s) and its S-G derivative (rad/s²), shape (n,).
        v_recorded, omega_recorded: the recorded velocities on the grid, shape (n,).
        segments: the samples of each stretch between time gaps (one slice without gaps).
        fit_slices: samples used by the least squares, per stretch (edges trimmed).
        notes: what was done about gaps and what was left out, for the user.
    """

    recording: Recording
    dt_s: float
    t: NDArray[np.float64] = field(repr=False)
    left_bias_n: float
    right_bias_n: float
    rest_samples: int
    force_n: NDArray[np.float64] = field(repr=False)
    torque_nm: NDArray[np.float64] = field(repr=False)
    v: NDArray[np.float64] = field(repr=False)
    dv: NDArray[np.float64] = field(repr=False)
    omega: NDArray[np.float64] = field(repr=False)
    domega: NDArray[np.float64] = field(repr=False)
    v_recorded: NDArray[np.float64] = field(repr=False)
    omega_recorded: NDArray[np.float64] = field(repr=False)
    segments: tuple[slice, ...]
    fit_slices: tuple[slice, ...]
    notes: tuple[str, ...] = ()

    @property
    def movement(self) -> str:
        return self.recording.movement

    def design(self, model: Model) -> NDArray[np.float64]:
        """Fit columns (velocity, acceleration, effort) of one model, shape (n_fit, 3)."""
        if model == "linear":
            cols = (self.v, self.dv, self.force_n)
        else:
            cols = (self.omega, self.domega, self.torque_nm)
        data = np.column_stack(cols)
        return np.vstack([data[s] for s in self.fit_slices])


def split_at_gaps(t: NDArray[np.float64], dt_s: float, gap_periods: float
                  ) -> list[tuple[int, int]]:
    """The stretches between time gaps (module docstring, step 3).

    Args:
        t: strictly increasing times, s, shape (n,).
        dt_s: the median sample period, s.
        gap_periods: a step longer than this many periods is a gap.

    Returns:
        [start, stop) sample ranges covering t in order; one range when there is no gap.
    """
    cuts = (np.flatnonzero(np.diff(t) > gap_periods * dt_s) + 1).tolist()
    bounds = [0, *cuts, int(t.size)]
    return list(zip(bounds[:-1], bounds[1:], strict=True))


@dataclass(frozen=True, eq=False)
class _Stretch:
    """One stretch between gaps on a uniform grid: raw and smoothed rows (left, right, v, w)."""

    t: NDArray[np.float64]
    raw: NDArray[np.float64]
    smoothed: NDArray[np.float64]
    rates: NDArray[np.float64]  # S-G derivative of v and w, rows (dv, dw)


def _smooth_stretch(t: NDArray[np.float64], raw: NDArray[np.float64], dt: float,
                    opt: IdentifyOptions) -> _Stretch | None:
    """Resample (if jittery) and filter one stretch; None if shorter than the filter window."""
    step = np.diff(t)
    if step.size and np.max(np.abs(step - dt)) > _JITTER_TOLERANCE * dt:
        grid = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
        raw = np.vstack([np.interp(grid, t, row) for row in raw])
        t = grid
    if t.size < opt.window:
        return None
    # One call per derivative order for all channels. The filter is linear and keeps
    # constants, so the bias can be taken off the smoothed forces afterwards.
    from scipy.signal import savgol_filter  # here: importing scipy.signal takes ~0.5 s

    smoothed = savgol_filter(raw, opt.window, opt.polyorder, delta=dt, axis=1)
    rates = savgol_filter(raw[2:], opt.window, opt.polyorder, deriv=1, delta=dt, axis=1)
    return _Stretch(t, raw, smoothed, rates)


def _rest_bias(first: _Stretch, opt: IdentifyOptions) -> tuple[float, float, int]:
    """(left bias N, right bias N, leading rest samples) from the start of a recording (step 1)."""
    left, right = first.raw[0], first.raw[1]
    left_s, right_s, v, w = first.smoothed
    moving = (np.abs(v) > opt.rest_speed_mps) | (np.abs(w) > opt.rest_rate_radps)
    # The push starts before the speed crosses its threshold, so a push force leaving its
    # initial level also ends the rest; otherwise the start of the push is taken for bias.
    n0 = min(opt.bias_min_samples, left.size)
    for raw_force, smoothed in ((left, left_s), (right, right_s)):
        moving |= np.abs(smoothed - raw_force[:n0].mean()) > opt.rest_force_n
    rest = int(np.argmax(moving)) if moving.any() else int(moving.size)
    # The last half window before the detected end already holds the rising push (a centred
    # filter crosses the threshold only once the push is well under way).
    quiet = rest - opt.window // 2 if rest < moving.size else rest
    if quiet >= opt.bias_min_samples:
        return float(np.mean(left[:quiet])), float(np.mean(right[:quiet])), rest
    return 0.0, 0.0, rest


def prepare_recording(recording: Recording, options: IdentifyOptions | None = None
                      ) -> PreparedRecording:
    """Bias removal, Savitzky-Golay smoothing and derivatives of one recording (steps 1-3).

    Raises:
        RecordingError: fewer samples than the filter window (in every stretch between gaps).
    """
    opt = options or IdentifyOptions()
    rec = recording
    n = rec.n_samples
    if n < opt.window:
        raise RecordingError(f"{rec.path}: {n} samples is too short for the filter window of "
                             f"{opt.window} samples")
    dt = float(np.median(np.diff(rec.t)))
    raw = np.vstack([rec.left_fz, rec.right_fz, rec.v, rec.omega])
    ranges = split_at_gaps(rec.t, dt, opt.gap_periods)
    stretches: list[_Stretch] = []
    notes: list[str] = []
    for a, b in ranges:
        stretch = _smooth_stretch(rec.t[a:b], raw[:, a:b], dt, opt)
        if stretch is None:
            notes.append(f"{rec.path}: {b - a} samples between time gaps (t={rec.t[a]:.6g}.."
                         f"{rec.t[b - 1]:.6g} s) are fewer than the filter window of "
                         f"{opt.window}: left out")
        else:
            stretches.append(stretch)
    if len(ranges) > 1:
        gaps = rec.t[[a for a, _ in ranges[1:]]] - rec.t[[b - 1 for _, b in ranges[:-1]]]
        notes.insert(0, f"{rec.path}: {len(gaps)} time gap(s) (longest {float(gaps.max()):.6g} "
                        f"s, more than {opt.gap_periods:g} sample periods): the stretches "
                        "between them are fitted separately")
    if not stretches:
        if len(ranges) == 1:
            raise RecordingError(f"{rec.path}: {n} samples after resampling is too short for "
                                 f"the filter window of {opt.window} samples")
        longest = max(b - a for a, b in ranges)
        raise RecordingError(f"{rec.path}: no stretch between its {len(ranges) - 1} time gap(s) "
                             f"is as long as the filter window of {opt.window} samples "
                             f"(longest: {longest})")
    left_bias, right_bias, rest = _rest_bias(stretches[0], opt)
    t = np.concatenate([s.t for s in stretches])
    raw_rows = np.concatenate([s.raw for s in stretches], axis=1)
    left_s, right_s, v, w = np.concatenate([s.smoothed for s in stretches], axis=1)
    dv, dw = np.concatenate([s.rates for s in stretches], axis=1)
    fl, fr = left_s - left_bias, right_s - right_bias
    h = opt.window // 2 if opt.trim_edges else 0
    bounds = np.cumsum([0] + [s.t.size for s in stretches]).tolist()
    segments = tuple(slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    return PreparedRecording(
        recording=rec, dt_s=dt, t=t, left_bias_n=left_bias, right_bias_n=right_bias,
        rest_samples=rest, force_n=fl + fr, torque_nm=(fr - fl) * opt.handle_offset_m, v=v,
        dv=dv, omega=w, domega=dw, v_recorded=raw_rows[2], omega_recorded=raw_rows[3],
        segments=segments, fit_slices=tuple(slice(s.start + h, s.stop - h) for s in segments),
        notes=tuple(notes),
    )


def equalize_lengths(series: Sequence[NDArray[np.float64]], mode: Equalize
                     ) -> list[NDArray[np.float64]]:
    """Bring demonstrations to one length (thesis 5.4.1).

    Args:
        series: arrays of shape (n_i, k), one per demonstration (rows are samples).
        mode: "interpolate": linear interpolation of every column to the longest n_i;
            "sample": evenly spaced rows (nearest index) down to the shortest n_i.

    Returns:
        Arrays of shape (N, k), N the longest (interpolate) or shortest (sample) n_i.
    """
    if mode not in EQUALIZE_MODES:
        raise ConfigError(f"equalize must be 'interpolate' or 'sample', got {mode!r}")
    lengths = [s.shape[0] for s in series]
    if not lengths:
        return []
    out = []
    if mode == "interpolate":
        target = max(lengths)
        for s, n in zip(series, lengths, strict=True):
            if n == target:
                out.append(s)
                continue
            x = np.linspace(0.0, n - 1.0, target)
            i0 = np.minimum(x.astype(np.int64), n - 2)
            frac = (x - i0)[:, None]
            out.append(s[i0] * (1.0 - frac) + s[i0 + 1] * frac)
    else:
        target = min(lengths)
        for s, n in zip(series, lengths, strict=True):
            idx = np.rint(np.linspace(0.0, n - 1.0, target)).astype(np.int64)
            out.append(s[idx])
    return out


# ---------------------------------------------------------------------------------------------
# Least squares (T-13..T-19)


@dataclass(frozen=True)
class FirstOrderFit:
    """Least-squares solution of `x ~ theta1 e - theta2 dx` for a mass-damper `M dx + B x = e`.

    Attributes:
        mass_or_inertia: M = theta2 / theta1: kg (linear) or kg·m² (angular).
        damping: B = 1 / theta1: N·s/m (linear) or N·m·s (angular).
        stderr_mass_or_inertia, stderr_damping: delta-method standard errors of M and B
            (NaN with fewer than three samples).
        theta1, theta2: the linear parameters 1/B (s/kg) and M/B (s).
        covariance: 2x2 covariance of (theta1, theta2), row-major.
        residual_rms: RMS of the velocity residual e_i (T-13/T-17), m/s or rad/s.
        condition_number: 2-norm condition number of the design with unit-norm columns.
        n_samples: rows of the design.
    """

    mass_or_inertia: float
    damping: float
    stderr_mass_or_inertia: float
    stderr_damping: float
    theta1: float
    theta2: float
    covariance: tuple[tuple[float, float], tuple[float, float]]
    residual_rms: float
    condition_number: float
    n_samples: int


def fit_first_order(
    velocity: NDArray[np.float64],
    acceleration: NDArray[np.float64],
    effort: NDArray[np.float64],
    *,
    what: str = "the data",
    max_condition: float = IdentifyOptions.max_condition,
    max_relative_stderr: float = IdentifyOptions.max_relative_stderr,
) -> FirstOrderFit:
    """Minimise T-14 for the error T-13 (or T-17): ordinary least squares in theta (SPEC 4).

    Args:
        velocity: u_i (m/s) or w_i (rad/s), shape (n,).
        acceleration: du_i or dw_i, same units per second, shape (n,).
        effort: F_h,i (N) or tau_h,i (N·m), shape (n,).
        what: names the data (movement, files) in error messages.
        max_condition: refuse a column-normalised design with a larger condition number.
        max_relative_stderr: refuse when the standard error of M or B exceeds this fraction.

    Raises:
        IdentificationError: rank-deficient or badly conditioned design, M <= 0 or B <= 0,
            estimates not determined by the data.
    """
    u = np.asarray(velocity, dtype=np.float64).ravel()
    du = np.asarray(acceleration, dtype=np.float64).ravel()
    e = np.asarray(effort, dtype=np.float64).ravel()
    n = u.size
    if not (du.size == n and e.size == n):
        raise IdentificationError(f"{what}: velocity, acceleration and effort differ in length "
                                  f"({n}, {du.size}, {e.size})")
    if n < 2:
        raise IdentificationError(f"{what}: {n} sample(s); the fit needs at least 2")
    if not (np.isfinite(u).all() and np.isfinite(du).all() and np.isfinite(e).all()):
        raise IdentificationError(f"{what}: non-finite values in the design")
    A = np.column_stack([e, -du])
    norms = np.linalg.norm(A, axis=0)
    for name, norm in zip(("force/torque", "acceleration"), norms, strict=True):
        if norm == 0.0:
            raise IdentificationError(
                f"{what}: rank-deficient design: the {name} is zero throughout, so the "
                "demonstrations do not excite the model")
    sv = np.linalg.svd(A / norms, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if not cond <= max_condition:
        raise IdentificationError(
            f"{what}: badly conditioned design (condition number {cond:.3g} > {max_condition:g}): "
            "force/torque and acceleration are nearly proportional, so mass and damping cannot "
            "be told apart; demonstrations need varied pushes")
    theta, *_ = np.linalg.lstsq(A, u, rcond=None)
    t1, t2 = float(theta[0]), float(theta[1])
    resid = u - A @ theta
    rss = float(resid @ resid)
    sigma2 = rss / (n - 2) if n > 2 else math.nan
    cov = sigma2 * np.linalg.inv(A.T @ A)
    if t1 <= 0:
        raise IdentificationError(
            f"{what}: damping b = 1/theta1 = {1 / t1 if t1 else math.inf:.4g} <= 0; the velocity "
            "falls where the push rises (check the sign of the velocity and the push axis)")
    mass, damping = t2 / t1, 1.0 / t1
    if mass <= 0:
        raise IdentificationError(f"{what}: mass/inertia m = theta2/theta1 = {mass:.4g} <= 0; "
                                  "the data do not follow a mass-damper model")
    g_mass = np.array([-t2 / t1**2, 1.0 / t1])
    g_damp = np.array([-1.0 / t1**2, 0.0])
    se_mass = float(math.sqrt(max(g_mass @ cov @ g_mass, 0.0))) if n > 2 else math.nan
    se_damp = float(math.sqrt(max(g_damp @ cov @ g_damp, 0.0))) if n > 2 else math.nan
    for name, value, se in (("m", mass, se_mass), ("b", damping, se_damp)):
        if se > max_relative_stderr * value:
            raise IdentificationError(
                f"{what}: {name} = {value:.4g} is not determined by the data (standard error "
                f"{se:.3g}, more than {max_relative_stderr:.0%} of it); the demonstrations do "
                "not excite the model enough")
    return FirstOrderFit(
        mass_or_inertia=mass, damping=damping, stderr_mass_or_inertia=se_mass,
        stderr_damping=se_damp, theta1=t1, theta2=t2,
        covariance=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        residual_rms=math.sqrt(rss / n), condition_number=cond, n_samples=n,
    )


@dataclass(frozen=True)
class ModelFit(FirstOrderFit):
    """A fit on a set of demonstrations: one movement (thesis tables 1-3) or stacked (T-35/36).

    Attributes:
        model: "linear" (m, b_l from F_h) or "angular" (J, b_a from tau_h).
        equalize: how the demonstrations were equalised before stacking.
        movements: the movements in the dataset.
        files: the recordings in the dataset.
    """

    model: Model = "linear"
    equalize: Equalize = "interpolate"
    movements: tuple[str, ...] = ()
    files: tuple[str, ...] = ()

    @property
    def movement(self) -> str:
        """The movement of a per-movement fit ("stacked" for several)."""
        return self.movements[0] if len(self.movements) == 1 else "stacked"

    @property
    def n_recordings(self) -> int:
        return len(self.files)


def _names(files: Sequence[str], limit: int = 4) -> str:
    shown = [Path(f).name for f in files[:limit]]
    more = f" and {len(files) - limit} more" if len(files) > limit else ""
    return ", ".join(shown) + more


def fit_model(
    model: Model, prepared: Sequence[PreparedRecording], equalize: Equalize,
    options: IdentifyOptions | None = None,
) -> ModelFit:
    """Equalise, stack and fit demonstrations of one model (steps 4-5).

    Raises:
        IdentificationError: see `fit_first_order`; the message names movements and files.
    """
    opt = options or IdentifyOptions()
    if not prepared:
        raise IdentificationError(f"no demonstrations for the {model} model")
    present = {p.movement for p in prepared}
    movements = tuple(m for m in MOVEMENTS if m in present)
    files = tuple(str(p.recording.path) for p in prepared)
    data = np.vstack(equalize_lengths([p.design(model) for p in prepared], equalize))
    label = "/".join(movements)
    fit = fit_first_order(
        data[:, 0], data[:, 1], data[:, 2],
        what=f"{model} model, {label} ({equalize}; {_names(files)})",
        max_condition=opt.max_condition, max_relative_stderr=opt.max_relative_stderr,
    )
    return ModelFit(**{f.name: getattr(fit, f.name) for f in fields(FirstOrderFit)},
                    model=model, equalize=equalize, movements=movements, files=files)


# ---------------------------------------------------------------------------------------------
# Validation (thesis 5.4.2)


def simulate_first_order(
    effort: NDArray[np.float64], dt_s: float, mass_or_inertia: float, damping: float, x0: float
) -> NDArray[np.float64]:
    """Exact zero-order-hold response of `M dx + B x = e` (SPEC 3 default integrator).

    x[k+1] = e[k]/B + (x[k] - e[k]/B) exp(-B dt / M), with x[0] = x0.

    Args:
        effort: input held over each step, N or N·m, shape (n,).
        dt_s: step, s.
        mass_or_inertia, damping: M (kg or kg·m²) and B (N·s/m or N·m·s), both > 0.
        x0: initial velocity, m/s or rad/s.

    Returns:
        x, shape (n,).
    """
    e = np.asarray(effort, dtype=np.float64)
    a = math.exp(-damping * dt_s / mass_or_inertia)
    from scipy.signal import lfilter

    # x[k+1] = a x[k] + c e[k] is a first-order IIR filter; lfilter runs it in C.
    z = lfilter([(1.0 - a) / damping], [1.0, -a], e)
    x = np.empty_like(e)
    if e.size:
        x[0] = 0.0
        x[1:] = z[:-1]
        x += x0 * a ** np.arange(e.size)
    return x


def fit_metrics(recorded: NDArray[np.float64], model: NDArray[np.float64]
                ) -> tuple[float, float, float]:
    """(RMSE, NRMSE by the recorded range, R^2) of a model trace against the recorded one.

    NRMSE and R^2 are NaN when the recorded signal is constant.
    """
    err = model - recorded
    rmse = float(math.sqrt(np.mean(err**2)))
    span = float(np.ptp(recorded))
    ss_tot = float(np.sum((recorded - recorded.mean()) ** 2))
    nrmse = rmse / span if span > 0 else math.nan
    r2 = 1.0 - float(err @ err) / ss_tot if ss_tot > 0 else math.nan
    return rmse, nrmse, r2


@dataclass(frozen=True, eq=False)
class ValidationRow:
    """The identified model run on one recording's force/torque (thesis 5.4.2, figs 14-21).

    Metrics are None for a model that was not identified.

    Attributes:
        file, movement, speed: the recording.
        rmse_v, nrmse_v, r2_v: linear speed: RMSE (m/s), RMSE / recorded range, R^2.
        rmse_omega, nrmse_omega, r2_omega: the same for the yaw rate (rad/s).
        t: time, s, shape (n,).
        v_recorded, omega_recorded: recorded velocities.
        v_model, omega_model: model velocities (None when not identified).
        force_n, torque_nm: the smoothed inputs that drove the model.
    """

    file: str
    movement: str
    speed: str
    rmse_v: float | None
    nrmse_v: float | None
    r2_v: float | None
    rmse_omega: float | None
    nrmse_omega: float | None
    r2_omega: float | None
    t: NDArray[np.float64] = field(repr=False)
    v_recorded: NDArray[np.float64] = field(repr=False)
    omega_recorded: NDArray[np.float64] = field(repr=False)
    v_model: NDArray[np.float64] | None = field(repr=False)
    omega_model: NDArray[np.float64] | None = field(repr=False)
    force_n: NDArray[np.float64] = field(repr=False)
    torque_nm: NDArray[np.float64] = field(repr=False)


def validate_recording(
    prepared: PreparedRecording, linear: ModelFit | None, angular: ModelFit | None
) -> ValidationRow:
    """Simulate the identified models on one recording and score them (step 6)."""
    p = prepared
    metrics: dict[str, float | None] = {}
    traces: dict[str, NDArray[np.float64] | None] = {}
    for key, fit, effort, smoothed, recorded in (
        ("v", linear, p.force_n, p.v, p.v_recorded),
        ("omega", angular, p.torque_nm, p.omega, p.omega_recorded),
    ):
        if fit is None:
            traces[key] = None
            metrics.update({f"rmse_{key}": None, f"nrmse_{key}": None, f"r2_{key}": None})
            continue
        # Each stretch between gaps starts again from its own (smoothed) recorded velocity.
        trace = np.concatenate([
            simulate_first_order(effort[s], p.dt_s, fit.mass_or_inertia, fit.damping,
                                 float(smoothed[s][0]))
            for s in p.segments])
        traces[key] = trace
        rmse, nrmse, r2 = fit_metrics(recorded, trace)
        metrics.update({f"rmse_{key}": rmse, f"nrmse_{key}": nrmse, f"r2_{key}": r2})
    rec = p.recording
    return ValidationRow(
        file=str(rec.path), movement=rec.movement, speed=rec.speed, **metrics,  # type: ignore[arg-type]
        t=p.t, v_recorded=p.v_recorded, omega_recorded=p.omega_recorded,
        v_model=traces["v"], omega_model=traces["omega"], force_n=p.force_n,
        torque_nm=p.torque_nm,
    )


# ---------------------------------------------------------------------------------------------
# The whole pipeline


def _json_float(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """Everything `identify` learned (thesis tables 1-3, T-35/T-36, figs 14-21).

    Attributes:
        linear: stacked fit of the linear movements with `options.equalize` (None if absent).
        angular: stacked fit of the angular movements (None if absent).
        per_movement: one fit per training movement present and per equalisation mode,
            linear first, in `EQUALIZE_MODES` then movement order.
        validation: one row per recording, in input order.
        options: the settings used.
        notes: what could not be done and why (e.g. a model without demonstrations).
    """

    linear: ModelFit | None
    angular: ModelFit | None
    per_movement: tuple[ModelFit, ...]
    validation: tuple[ValidationRow, ...]
    options: IdentifyOptions
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict with the CONTRACTS.md `walker identify` keys (and a few more)."""

        def stacked(fit: ModelFit | None, mass_key: str, damp_key: str) -> dict[str, Any] | None:
            if fit is None:
                return None
            return {
                mass_key: fit.mass_or_inertia, damp_key: fit.damping,
                "n_samples": fit.n_samples, "rmse": fit.residual_rms,
                f"stderr_{mass_key}": _json_float(fit.stderr_mass_or_inertia),
                f"stderr_{damp_key}": _json_float(fit.stderr_damping),
                "condition_number": fit.condition_number, "equalize": fit.equalize,
                "movements": list(fit.movements), "n_recordings": fit.n_recordings,
            }

        return {
            "linear": stacked(self.linear, "mass_kg", "damping_ns_per_m"),
            "angular": stacked(self.angular, "inertia_kgm2", "damping_nms"),
            "per_movement": [
                {
                    "movement": f.movement, "model": f.model, "equalize": f.equalize,
                    "mass_or_inertia": f.mass_or_inertia, "damping": f.damping,
                    "stderr_mass_or_inertia": _json_float(f.stderr_mass_or_inertia),
                    "stderr_damping": _json_float(f.stderr_damping),
                    "n_samples": f.n_samples, "n_recordings": f.n_recordings,
                    "rmse": f.residual_rms, "condition_number": f.condition_number,
                }
                for f in self.per_movement
            ],
            "validation": [
                {
                    "file": row.file, "movement": row.movement, "speed": row.speed,
                    "rmse_v": _json_float(row.rmse_v), "rmse_omega": _json_float(row.rmse_omega),
                    "nrmse_v": _json_float(row.nrmse_v),
                    "nrmse_omega": _json_float(row.nrmse_omega),
                    "r2_v": _json_float(row.r2_v), "r2_omega": _json_float(row.r2_omega),
                }
                for row in self.validation
            ],
            "notes": list(self.notes),
            "options": {f.name: getattr(self.options, f.name) for f in fields(self.options)},
        }


def identify(recordings: Sequence[Recording], options: IdentifyOptions | None = None
             ) -> IdentificationResult:
    """Learn (m, b_l) and (J, b_a) from demonstrations and validate them (SPEC 4).

    Args:
        recordings: labelled demonstrations; training movements feed the fits, all are
            validated.
        options: pipeline settings.

    Raises:
        RecordingError: a recording too short for the filter window.
        IdentificationError: no training movement at all, or a fit refused (see
            `fit_first_order`).
    """
    opt = options or IdentifyOptions()
    if not recordings:
        raise IdentificationError("no recordings to identify from")
    prepared = [prepare_recording(r, opt) for r in recordings]
    groups: dict[Model, list[PreparedRecording]] = {
        model: [p for p in prepared if p.movement in moves]
        for model, moves in MODEL_MOVEMENTS.items()
    }
    if not any(groups.values()):
        present = sorted({r.movement for r in recordings})
        raise IdentificationError(
            "none of the recordings is a training movement (linear: "
            f"{', '.join(LINEAR_MOVEMENTS)}; angular: {', '.join(ANGULAR_MOVEMENTS)}); got "
            f"{', '.join(present)}")
    per_movement: list[ModelFit] = []
    final: dict[Model, ModelFit | None] = {}
    notes: list[str] = [note for p in prepared for note in p.notes]
    for model, group in groups.items():
        if not group:
            final[model] = None
            notes.append(f"no {model} movements ({', '.join(MODEL_MOVEMENTS[model])}) among the "
                         f"recordings: the {model} model is missing")
            continue
        for mode in EQUALIZE_MODES:
            for movement in MODEL_MOVEMENTS[model]:
                members = [p for p in group if p.movement == movement]
                if members:
                    per_movement.append(fit_model(model, members, mode, opt))
        final[model] = fit_model(model, group, opt.equalize, opt)
    validation = tuple(validate_recording(p, final["linear"], final["angular"]) for p in prepared)
    return IdentificationResult(
        linear=final["linear"], angular=final["angular"], per_movement=tuple(per_movement),
        validation=validation, options=opt, notes=tuple(notes),
    )


def write_params(result: IdentificationResult, path: Path | str, *, overwrite: bool = False
                 ) -> Path:
    """Write the stacked estimates as CONTRACTS.md `params.yaml`.

    Only identified models are written (a linear-only identification writes `mass_kg` and
    `linear_damping_ns_per_m`); `walker.core.config.apply_params` lays the keys present over the
    current configuration, so the file still applies.

    The file is written beside its target under a temporary name and renamed over it, so a
    failed write never leaves a half-written params file, and an existing file is either kept
    whole or replaced whole.

    Args:
        result: the identification.
        path: the params file to write.
        overwrite: replace an existing file (a good params.yaml is never replaced silently).

    Raises:
        IdentificationError: nothing was identified.
        InputError: the file exists and `overwrite` is False.
        ConfigError: the file cannot be written.
    """
    import yaml

    section: dict[str, float] = {}
    if result.linear is not None:
        section["mass_kg"] = float(result.linear.mass_or_inertia)
        section["linear_damping_ns_per_m"] = float(result.linear.damping)
    if result.angular is not None:
        section["inertia_kgm2"] = float(result.angular.mass_or_inertia)
        section["angular_damping_nms"] = float(result.angular.damping)
    if not section:
        raise IdentificationError("nothing identified: no parameters to write")
    n = len(result.validation)
    header = (f"# walker identify (SPEC 4): admittance parameters from {n} recording(s), "
              f"equalize={result.options.equalize}\n")
    text = header + yaml.safe_dump({"admittance": section}, sort_keys=False)
    p = Path(path)
    check_params_target(p, overwrite=overwrite)
    temp: Path | None = None
    try:
        fd, name = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
        temp = Path(name)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        # mkstemp makes the file private; a params file keeps the mode of the one it replaces.
        os.chmod(temp, p.stat().st_mode & 0o777 if p.exists() else 0o644)
        os.replace(temp, p)
    except OSError as exc:
        if temp is not None:
            temp.unlink(missing_ok=True)
        raise ConfigError(f"{p}: cannot write ({exc.strerror or exc})") from None
    return p


def check_params_target(path: Path | str, *, overwrite: bool = False) -> None:
    """Refuse a params file target that exists (unless `overwrite`) or is a folder.

    Raises:
        InputError: one line naming the file and how to proceed.
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a folder; --out needs a file name such as {p / 'params.yaml'}")
    if p.exists() and not overwrite:
        raise InputError(f"{p}: already exists; pass --force to overwrite it")


__all__ = [
    "ANGULAR_MOVEMENTS", "EQUALIZE_MODES", "LINEAR_MOVEMENTS", "MODEL_MOVEMENTS",
    "VALIDATION_MOVEMENTS", "Equalize", "FirstOrderFit", "IdentificationResult",
    "IdentifyOptions", "Model", "ModelFit", "PreparedRecording", "ValidationRow",
    "check_params_target", "equalize_lengths", "fit_first_order", "fit_model", "fit_metrics",
    "identify", "prepare_recording", "simulate_first_order", "split_at_gaps",
    "validate_recording", "write_params",
]
