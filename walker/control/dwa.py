"""Admittance with a dynamic-window shared controller, a baseline (SPEC 16.3).

The user's push sets what they want (the identified admittance, SPEC 3: u_d, omega_d); a
dynamic window approach (Fox, Burgard and Thrun 1997; scored as in PythonRobotics' DWA)
chooses the velocity actually sent:

1. Candidates: a fixed grid of `n_speeds` forward speeds in [0, u_max] and `n_turn_rates` yaw
   rates in [-omega_max, omega_max]. The window keeps those reachable from the current
   odometry velocity within `window_s` at the base's acceleration limits, and never faster
   than the user pushes (v <= u_d): a walker does not pull its user.
2. Each candidate is rolled out for `horizon_s` (at `rollout_step_s`) as a constant-curvature
   arc from the pose of the newest scan. The footprint's perimeter along it is looked up in a
   distance field of the scan's returns (a `cell_m` grid, Euclidean distance transform). A
   candidate whose footprint comes within `margin_m` of a return is inadmissible.
3. Score = `intent_weight` x (1 - (|v - u_d| / u_max + |w - omega_d| / omega_max) / 2)
   + `clearance_weight` x min(clearance, `clearance_cap_m`) / `clearance_cap_m`. The best
   admissible candidate is sent; with none admissible the robot stops (turning in place if a
   zero-speed candidate is admissible).

Pulling back (u_d < 0) is passed through with the user's yaw rate, as in the i-Walk controller
(SPEC 9); the shield limits backing. The distance field and the rollouts' cell indices are
computed once (indices) and per scan (field), so a cycle is a table look-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from walker.control.baselines import AdmittanceRecord, PureAdmittance
from walker.core.config import WalkerConfig
from walker.core.grid import returns_mask, scan_endpoints_of
from walker.core.messages import Command, LaserScan, Odometry, Wrench
from walker.core.shield import Footprint
from walker.errors import ConfigError


@dataclass(frozen=True)
class DwaConfig:
    """Parameters of the dynamic-window baseline (module doc)."""

    n_speeds: int = 11
    n_turn_rates: int = 21
    window_s: float = 0.5
    horizon_s: float = 1.5
    rollout_step_s: float = 0.15
    cell_m: float = 0.04
    perimeter_step_m: float = 0.15
    margin_m: float = 0.05
    intent_weight: float = 1.0
    clearance_weight: float = 0.3
    clearance_cap_m: float = 0.5

    def __post_init__(self) -> None:
        for name in ("window_s", "horizon_s", "rollout_step_s", "cell_m", "perimeter_step_m",
                     "clearance_cap_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"dwa: {name} must be > 0, got {getattr(self, name)!r}")
        if self.n_speeds < 2 or self.n_turn_rates < 3:
            raise ConfigError("dwa: n_speeds must be >= 2 and n_turn_rates >= 3")


def arc_poses(v: NDArray[np.float64], w: NDArray[np.float64],
              t: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Poses (x, y, yaw), each shaped (v.size, w.size, t.size), of constant (v, w) from the
    origin: exact arcs, straight lines where w = 0."""
    vv, ww, tt = np.meshgrid(v, w, t, indexing="ij")
    yaw = ww * tt
    straight = np.abs(ww) < 1e-9
    safe_w = np.where(straight, 1.0, ww)
    x = np.where(straight, vv * tt, vv / safe_w * np.sin(yaw))
    y = np.where(straight, 0.0, vv / safe_w * (1.0 - np.cos(yaw)))
    return x, y, yaw


def perimeter(fp: Footprint, step_m: float) -> NDArray[np.float64]:
    """Points (n, 2) around the footprint rectangle, no further apart than `step_m`."""
    xs = np.linspace(fp.rear_m, fp.front_m, max(2, math.ceil((fp.front_m - fp.rear_m) / step_m)
                                                + 1))
    ys = np.linspace(-fp.half_width_m, fp.half_width_m,
                     max(2, math.ceil(2 * fp.half_width_m / step_m) + 1))
    edges = [np.stack([xs, np.full_like(xs, y)], axis=1) for y in (ys[0], ys[-1])]
    edges += [np.stack([np.full_like(ys[1:-1], x), ys[1:-1]], axis=1) for x in (xs[0], xs[-1])]
    return np.concatenate(edges)


class DynamicWindow:
    """Admittance plus a dynamic-window shared controller (module doc).

    Args:
        config: walker's configuration (admittance, limits, footprint, lidar mounting).
        dwa: the window's parameters (`DwaConfig` defaults if None).
    """

    def __init__(self, config: WalkerConfig, dwa: DwaConfig | None = None) -> None:
        self.config = config
        self.dwa = p = dwa or DwaConfig()
        self.user = PureAdmittance(config)
        lim = config.limits
        self.speeds = np.linspace(0.0, lim.u_max_mps, p.n_speeds)
        self.turn_rates = np.linspace(-lim.omega_max_radps, lim.omega_max_radps, p.n_turn_rates)
        t = np.arange(1, int(round(p.horizon_s / p.rollout_step_s)) + 1) * p.rollout_step_s
        x, y, yaw = arc_poses(self.speeds, self.turn_rates, t)
        rim = perimeter(Footprint.of(config.shield), p.perimeter_step_m)
        c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
        px = x[..., None] + c * rim[:, 0] - s * rim[:, 1]
        py = y[..., None] + s * rim[:, 0] + c * rim[:, 1]
        # The field covers every rollout with room for the clearance cap around it.
        self._half = float(max(np.abs(px).max(), np.abs(py).max())) + p.clearance_cap_m
        self._n = int(math.ceil(2 * self._half / p.cell_m))
        # Flat cell indices of every rollout's perimeter: a scan's update is one gather.
        self._cells = (self._cell(px) * self._n + self._cell(py)).astype(np.int32)
        self._clearance = np.full(x.shape[:2], p.clearance_cap_m)
        self._admissible = np.ones(x.shape[:2], dtype=bool)
        self._last_stamp: float | None = None

    def _cell(self, coord: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.clip(((coord + self._half) / self.dwa.cell_m).astype(np.intp), 0, self._n - 1)

    def tare(self, left: list[Wrench], right: list[Wrench]) -> None:
        self.user.tare(left, right)

    def reset(self) -> None:
        self.user.reset()

    def update_scan(self, scan: LaserScan) -> None:
        """Clearance and admissibility of every candidate from a new scan (module doc, 2)."""
        p = self.dwa
        points = scan_endpoints_of(scan, self.config.grid, returns_mask(scan))
        inside = (np.abs(points) < self._half).all(axis=1)
        occupied = np.zeros((self._n, self._n), dtype=bool)
        occupied[self._cell(points[inside, 0]), self._cell(points[inside, 1])] = True
        if occupied.any():
            field = distance_transform_edt(~occupied) * p.cell_m
        else:
            field = np.full(occupied.shape, np.inf)
        along = field.ravel().take(self._cells).min(axis=-1)  # (speeds, turn rates, steps)
        self._clearance = np.minimum(along.min(axis=-1), p.clearance_cap_m)
        self._admissible = along.min(axis=-1) > p.margin_m

    def choose(self, u_d: float, omega_d: float, v_now: float, w_now: float) -> Command:
        """The best admissible candidate in the window for the user's (u_d, omega_d)."""
        p, lim = self.dwa, self.config.limits
        dv, dw = lim.accel_max_mps2 * p.window_s, lim.alpha_max_radps2 * p.window_s
        v, w = self.speeds[:, None], self.turn_rates[None, :]
        window = ((np.abs(v - v_now) <= dv) & (np.abs(w - w_now) <= dw) & (v <= u_d + 1e-9))
        ok = window & self._admissible
        if not ok.any():
            ok = self._admissible & (v == 0.0) & (np.abs(w - w_now) <= dw)
            if not ok.any():
                return Command(0.0, 0.0)
        intent = 1.0 - 0.5 * (np.abs(v - u_d) / lim.u_max_mps
                              + np.abs(w - omega_d) / lim.omega_max_radps)
        score = (p.intent_weight * intent
                 + p.clearance_weight * self._clearance / p.clearance_cap_m)
        i, j = np.unravel_index(np.argmax(np.where(ok, score, -np.inf)), score.shape)
        v_out = float(self.speeds[i])
        if i + 1 < self.speeds.size and self._admissible[i + 1, j]:
            # Between two grid speeds whose arcs are both clear: as fast as the user asks.
            v_out = min(max(u_d, v_out), float(self.speeds[i + 1]))
        return Command(v_out, float(self.turn_rates[j]))

    def step(self, left: Wrench, right: Wrench, scan: LaserScan | None, odometry: Odometry,
             dt: float) -> AdmittanceRecord:
        u_d, omega_d = self.user.desired(left, right, dt)
        if scan is not None and scan.stamp_s != self._last_stamp:
            self.update_scan(scan)
            self._last_stamp = scan.stamp_s
        if u_d <= 0.0:
            back = max(u_d, -self.config.shared.backward_speed_limit_mps)
            return AdmittanceRecord(Command(back, omega_d), u_d, omega_d)
        if scan is None:
            return AdmittanceRecord(Command(0.0, 0.0), u_d, omega_d)
        cmd = self.choose(u_d, omega_d, odometry.v_mps, odometry.omega_radps)
        return AdmittanceRecord(cmd, u_d, omega_d)
