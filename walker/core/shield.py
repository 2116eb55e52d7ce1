"""The motion shield: no command may carry the footprint into an obstacle (SPEC 12).

It runs after the shared controller and before the base limits, every control cycle, and
only ever scales a command down. Its inputs are obstacle points in the robot frame: the
latest scan's returns, the static map's cells when a pose is known, and *unseen* points (the
cells of the stop region that no informative beam covers count as occupied). Between scans
the points are carried along by the wheel odometry.

The rule. A command (u, omega) is a constant twist; scaling it by lambda in [0, 1] keeps its
path (the same arc) and slows it. Along the path, parameterised by the time tau it takes at
the full command, the shield finds tau_c, the first moment the footprint rectangle inflated
by the margin would touch a point (sampled so no footprint point moves more than
`sample_step_m` between samples). A base that reacts after `T = latency_s + drive_lag_s` and
then slows at `brake_decel_mps2` / `brake_alpha_radps2` travels, at scale lambda, the path
parameter `lambda T + lambda^2 / (2 A)` before it stops, where `A = min(a / |u|, alpha / |omega|)`
is the braking rate of the path parameter. The largest lambda that stops within tau_c is

    lambda = A (-T + sqrt(T^2 + 2 tau_c / A)),   clipped to [0, 1],

which for a straight path is the familiar `v = a (-T + sqrt(T^2 + 2 d / a))`.

* Margins: `clearance_margin_m` for any motion that translates (`narrow_margin_m` while the
  controller guides through a tight-space passage at its capped speed, SPEC 6.1);
  `turn_margin_m` for turning in place, whose sweep at the corners is slow and which must stay
  possible in front of a wall the robot has just stopped at (thesis experiment 4: the user
  turns in place in Idle).
* A point already inside the margin may not come closer: a motion whose first sample reduces
  its distance to the footprint is stopped; moving away from it is allowed.
* When the path is blocked (the robot would creep below `turn_in_place_speed`), turning in
  place is offered instead if its swept footprint is free (with the turn margin).
* Blind (`walker.core.scan_validity`) or no scan yet: no forward motion.
* Backing: the lidar does not see behind. The user walks there, so the area is the user's own
  path; the shield allows backing at the shared controller's backward speed limit for at most
  `backing_max_m` of travel since the robot last moved forward, and checks what the lidar does
  see (the sides) as for any motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from walker.core.config import GridConfig, ShieldConfig
from walker.core.grid import map_points_in_robot
from walker.core.messages import Command, LaserScan, Odometry, Pose2D
from walker.core.scan_validity import ScanQuality

ShieldReason = Literal[
    "clear", "limited", "stop", "turn_only", "blind", "no_scan", "backing_limit", "off"
]
"""What the shield did: `clear` (nothing to do), `limited` (slowed along the path), `stop`
(the path is blocked within the margin), `turn_only` (the path is blocked, turning in place is
free), `blind` / `no_scan` (no forward motion), `backing_limit` (backing budget used up),
`off` (shield disabled)."""

_STRAIGHT_RADIUS_M = 1e3  # |u / omega| above this is treated as a straight line
_APPROACH_TOL_M = 1e-3  # a point inside the margin may not come closer than this
_RING_M = 0.005  # the unseen ring's distance from the footprint


@dataclass(frozen=True)
class ShieldResult:
    """What the shield did in one cycle.

    Attributes:
        command: the command after the shield.
        reason: see `ShieldReason`.
        scale: lambda applied to the commanded twist (1 = untouched).
        speed_limit_mps: the largest |u| allowed along the commanded path (inf if unlimited).
        contact_distance_m: how far the fastest point of the footprint can move along the
            commanded path before the margin-inflated footprint meets a point (inf if none
            within the horizon).
        clearance_m: distance from the footprint to the nearest obstacle point at the last
            scan (seen returns and map cells only; inf if none within reach).
        blind: the lidar counted as blind this cycle.
    """

    command: Command
    reason: ShieldReason
    scale: float
    speed_limit_mps: float
    contact_distance_m: float
    clearance_m: float
    blind: bool

    @property
    def intervened(self) -> bool:
        return self.reason not in ("clear", "off")


@dataclass(frozen=True)
class Footprint:
    """The footprint rectangle in the robot frame, m."""

    rear_m: float
    front_m: float
    half_width_m: float

    @classmethod
    def of(cls, config: ShieldConfig) -> Footprint:
        return cls(config.footprint_rear_m, config.footprint_front_m,
                   config.footprint_half_width_m)

    @property
    def corner_radius_m(self) -> float:
        """Largest distance of the rectangle from the rotation axis."""
        return self.grown_radius_m(0.0)

    def grown_radius_m(self, margin_m: float) -> float:
        """Largest distance of the rectangle grown by `margin_m` from the rotation axis."""
        return math.hypot(max(self.front_m, -self.rear_m) + margin_m,
                          self.half_width_m + margin_m)

    def distance(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Euclidean distance of points to the rectangle (0 inside)."""
        dx = np.maximum(np.maximum(self.rear_m - x, x - self.front_m), 0.0)
        dy = np.maximum(np.abs(y) - self.half_width_m, 0.0)
        return np.hypot(dx, dy)

    def inside(self, x: NDArray[np.float64], y: NDArray[np.float64],
               margin_m: float) -> NDArray[np.bool_]:
        """Whether points lie in the rectangle grown by `margin_m` on every side."""
        return ((x >= self.rear_m - margin_m) & (x <= self.front_m + margin_m)
                & (np.abs(y) <= self.half_width_m + margin_m))


def braking_scale(tau_c: float, rate: float, delay_s: float) -> float:
    """Largest lambda in [0, 1] whose reaction plus braking fits in path parameter tau_c.

    Args:
        tau_c: path parameter (s at the full command) available before the margin.
        rate: A, the braking rate of the path parameter, 1/s^2.
        delay_s: T, the time before braking starts, s.
    """
    if tau_c <= 0:
        return 0.0
    if not math.isfinite(tau_c):
        return 1.0
    lam = rate * (-delay_s + math.sqrt(delay_s * delay_s + 2.0 * tau_c / rate))
    return min(max(lam, 0.0), 1.0)


def stopping_distance_m(speed_mps: float, decel_mps2: float, delay_s: float) -> float:
    """Distance a base at `speed_mps` covers before it stands: reaction plus braking."""
    v = abs(speed_mps)
    return v * delay_s + v * v / (2.0 * decel_mps2)


def _unseen_region(config: ShieldConfig, u_max: float,
                   step_m: float = 0.05) -> NDArray[np.float64]:
    """Candidate cell centres (n, 2) around the footprint where unseen space is an obstacle.

    The region is every point within the stopping distance at `u_max` plus the margin of the
    footprint (but outside it); `unseen_range_m` caps it.
    """
    fp = Footprint.of(config)
    reach = min(config.unseen_range_m,
                stopping_distance_m(u_max, config.brake_decel_mps2,
                                    config.latency_s + config.drive_lag_s)
                + config.clearance_margin_m + config.horizon_extra_s * u_max)
    xs = np.arange(fp.rear_m - reach, fp.front_m + reach + 1e-9, step_m)
    ys = np.arange(-fp.half_width_m - reach, fp.half_width_m + reach + 1e-9, step_m)
    gx, gy = np.meshgrid(xs, ys)
    x, y = gx.ravel(), gy.ravel()
    d = fp.distance(x, y)
    keep = (d > 0) & (d <= reach)
    cells = np.stack([x[keep], y[keep]], axis=1)
    # A ring just outside the footprint: unseen space right at the frame blocks any motion
    # into it at once (the approach rule), where the nearest cell centre could be 5 cm away.
    ring = _perimeter(Footprint(fp.rear_m - _RING_M, fp.front_m + _RING_M,
                                fp.half_width_m + _RING_M), step_m=0.02)
    return np.concatenate([ring, cells])


def _perimeter(fp: Footprint, step_m: float) -> NDArray[np.float64]:
    """Points every `step_m` along the rectangle's boundary."""
    nx = max(2, int(math.ceil((fp.front_m - fp.rear_m) / step_m)) + 1)
    ny = max(2, int(math.ceil(2 * fp.half_width_m / step_m)) + 1)
    xs = np.linspace(fp.rear_m, fp.front_m, nx)
    ys = np.linspace(-fp.half_width_m, fp.half_width_m, ny)
    return np.concatenate([
        np.stack([xs, np.full(nx, fp.half_width_m)], axis=1),
        np.stack([xs, np.full(nx, -fp.half_width_m)], axis=1),
        np.stack([np.full(ny, fp.front_m), ys], axis=1),
        np.stack([np.full(ny, fp.rear_m), ys], axis=1),
    ])


class MotionShield:
    """Per-cycle speed limit along the commanded path (module doc).

    Args:
        config: shield settings.
        grid: lidar mounting (`GridConfig.lidar_*`).
        u_max_mps: the base's speed limit, sizes the stop region.
        backward_speed_mps: the largest backing speed (SPEC 9 backward limit).
        turn_in_place_speed_mps: below this |u| a blocked path offers turning in place.
    """

    def __init__(self, config: ShieldConfig, grid: GridConfig, u_max_mps: float,
                 backward_speed_mps: float, turn_in_place_speed_mps: float) -> None:
        self.config = config
        self.grid = grid
        self.footprint = Footprint.of(config)
        self._delay = config.latency_s + config.drive_lag_s
        self._backward = backward_speed_mps
        self._turn_speed = turn_in_place_speed_mps
        # Points farther than this from the footprint cannot matter within one horizon (the
        # last term leaves room for the robot's own motion until the next scan).
        u_fast = max(u_max_mps, 1e-3)
        self._reach = (config.clearance_margin_m
                       + stopping_distance_m(u_fast, config.brake_decel_mps2, self._delay)
                       + u_fast * config.horizon_extra_s + 0.2)
        self._region = _unseen_region(config, u_fast)
        rel = self._region - np.array([grid.lidar_x_m, grid.lidar_y_m])
        self._region_bearing = np.arctan2(rel[:, 1], rel[:, 0]) - grid.lidar_yaw_rad
        self.reset()

    @property
    def scan_range_m(self) -> float:
        """Returns farther than this from the lidar are beyond `reach_m` of the footprint."""
        fp, g = self.footprint, self.grid
        corner = max(math.hypot(x - g.lidar_x_m, y - g.lidar_y_m)
                     for x in (fp.rear_m, fp.front_m)
                     for y in (-fp.half_width_m, fp.half_width_m))
        return self._reach + corner

    @property
    def reach_m(self) -> float:
        """Obstacles farther than this from the footprint are not looked at."""
        return self._reach

    def reset(self) -> None:
        """Forget the scan and the backing budget."""
        self._points = np.empty((0, 2))
        self._scan_clearance = math.inf
        self._scan_nearest = math.inf
        self._odometry = Odometry(0.0)
        self._cycle_points = None
        self._scan_pose: tuple[float, float, float] | None = None
        self._has_scan = False
        self._backed_m = 0.0

    # -- per scan ------------------------------------------------------------------------------

    def update_scan(self, points_m: NDArray[np.float64], scan: LaserScan, quality: ScanQuality,
                    odometry: Odometry, static_points_m: NDArray[np.float64] | None = None) -> None:
        """Take the obstacle points of a new scan (robot frame at the scan's odometry pose).

        Args:
            points_m: the scan's returns in the robot frame (those within `scan_range_m` of
                the lidar are enough).
            scan: the scan, for its unseen space.
            quality: its validity.
            odometry: the odometry at the scan.
            static_points_m: static-map obstacle points in the robot frame (optional).
        """
        parts = [points_m]
        if static_points_m is not None and static_points_m.size:
            parts.append(static_points_m)
        real = np.concatenate(parts) if len(parts) > 1 else parts[0]
        dist = self.footprint.distance(real[:, 0], real[:, 1])
        near = dist <= self._reach
        self._scan_clearance = float(dist[near].min()) if near.any() else math.inf
        real = real[near]
        unseen = self._unseen_points(scan, quality)
        self._points = np.concatenate([real, unseen]) if unseen.size else real
        nearest = self._scan_clearance
        if unseen.size:
            nearest = min(nearest, float(self.footprint.distance(unseen[:, 0],
                                                                 unseen[:, 1]).min()))
        self._scan_nearest = nearest
        self._scan_pose = (odometry.x_m, odometry.y_m, odometry.yaw_rad)
        self._has_scan = True

    def _unseen_points(self, scan: LaserScan, quality: ScanQuality) -> NDArray[np.float64]:
        """Stop-region cells in the field of view whose beams are all uninformative."""
        bad = ~quality.informative
        if not bad.any():
            return np.empty((0, 2))
        k = self.config.unseen_fill_beams
        if k > 0:
            # A cell is unseen only if every beam within k of its own is uninformative:
            # one dropped beam among good neighbours leaves no hole 5 cm wide.
            padded = np.pad(bad, k, constant_values=True)
            win = np.lib.stride_tricks.sliding_window_view(padded, 2 * k + 1)
            bad = win.all(axis=1)
        bearing = (self._region_bearing - scan.angle_min + math.pi) % (2 * math.pi) - math.pi
        beam = np.rint(bearing / scan.angle_increment).astype(np.int64)
        in_fov = (beam >= 0) & (beam < scan.n_beams)
        hole = np.zeros(len(beam), dtype=bool)
        hole[in_fov] = bad[beam[in_fov]]
        return self._region[hole]

    # -- per cycle -----------------------------------------------------------------------------

    def _current_points(self, odometry: Odometry) -> NDArray[np.float64]:
        """The scan's points moved into the robot frame of now, by the odometry since then."""
        if self._scan_pose is None or not len(self._points):
            return self._points
        x0, y0, th0 = self._scan_pose
        dth = odometry.yaw_rad - th0
        if dth == 0.0 and odometry.x_m == x0 and odometry.y_m == y0:
            return self._points
        # The robot now, as a pose in the scan-time robot frame; its points are then those of a
        # map seen from that pose.
        now = map_points_in_robot(np.array([[odometry.x_m, odometry.y_m]]), Pose2D(x0, y0, th0))
        return map_points_in_robot(self._points, Pose2D(now[0, 0], now[0, 1], dth))

    def limit(self, cmd: Command, odometry: Odometry, dt: float, blind: bool,
              narrow: bool = False) -> ShieldResult:
        """The command after the shield (see the module doc for the rules); `narrow`: the
        controller guides through a tight-space passage (SPEC 6.1), with its own margin."""
        cfg = self.config
        if not cfg.enabled:
            return ShieldResult(cmd, "off", 1.0, math.inf, math.inf, math.inf, blind)
        self._track_backing(odometry, dt)
        self._cycle_points: NDArray[np.float64] | None = None
        self._odometry = odometry
        fp = self.footprint
        clearance = self._scan_clearance
        u, w = cmd.u_mps, cmd.omega_radps
        gate: ShieldReason | None = None
        if not self._has_scan:
            # Nothing is known around the robot yet: no forward motion and no turning.
            gate, w = ("no_scan", 0.0) if (u > 0 or w != 0.0) else (None, w)
            u = min(u, 0.0)
        elif u > 0 and blind:
            gate, u = "blind", 0.0
        if u < 0:
            if self._backed_m >= cfg.backing_max_m:
                gate, u = "backing_limit", 0.0
            else:
                u = max(u, -self._backward)
        if u == 0.0 and w == 0.0:
            if gate is None:
                return ShieldResult(cmd, "clear", 1.0, math.inf, math.inf, clearance, blind)
            return ShieldResult(Command(0.0, 0.0), gate, 0.0, 0.0, math.inf, clearance, blind)

        margin = (cfg.turn_margin_m if u == 0.0
                  else cfg.narrow_margin_m if narrow else cfg.clearance_margin_m)
        lam, tau_c = self._scale(u, w, margin)
        out = Command(lam * u, lam * w)
        reason = gate or ("clear" if lam >= 1.0 else "limited" if lam > 0 else "stop")
        limit_u = lam * abs(u) if lam < 1.0 else math.inf
        contact = tau_c * (abs(u) + abs(w) * fp.corner_radius_m)
        if lam < 1.0 and abs(lam * u) < self._turn_speed and w != 0.0 and u != 0.0:
            lam_t, tau_t = self._scale(0.0, w, cfg.turn_margin_m)
            if lam_t > lam:
                out, reason, lam, limit_u = Command(0.0, lam_t * w), gate or "turn_only", lam_t, 0.0
                contact = tau_t * abs(w) * fp.corner_radius_m
        if gate in ("blind", "no_scan", "backing_limit"):
            limit_u = 0.0
        return ShieldResult(out, reason, lam, limit_u, contact, clearance, blind)

    def _track_backing(self, odometry: Odometry, dt: float) -> None:
        v = odometry.v_mps
        if v > 0.02:
            self._backed_m = 0.0
        elif v < 0:
            self._backed_m += -v * dt

    def _scale(self, u: float, w: float, margin: float) -> tuple[float, float]:
        """(lambda, tau_c) for the twist (u, w) against this cycle's points."""
        cfg = self.config
        rates = []
        if u != 0.0:
            rates.append(cfg.brake_decel_mps2 / abs(u))
        if w != 0.0:
            rates.append(cfg.brake_alpha_radps2 / abs(w))
        rate = min(rates)
        horizon = self._delay + 1.0 / (2.0 * rate) + cfg.horizon_extra_s
        # No footprint point moves farther than `sweep` within the horizon, nor has moved
        # farther than `moved` since the scan: points beyond both cannot be met.
        sweep = (abs(u) + abs(w) * self.footprint.grown_radius_m(margin)) * horizon
        if self._scan_nearest - self._moved_since_scan() > sweep + margin:
            return 1.0, math.inf
        if self._cycle_points is None:
            self._cycle_points = self._current_points(self._odometry)
        tau_c = self._contact_tau(self._cycle_points, u, w, margin, horizon)
        return braking_scale(tau_c, rate, self._delay), tau_c

    def _moved_since_scan(self) -> float:
        """Bound on how far any footprint point has moved since the scan (odometry), m."""
        if self._scan_pose is None:
            return 0.0
        x0, y0, th0 = self._scan_pose
        o = self._odometry
        turned = abs(math.remainder(o.yaw_rad - th0, math.tau))
        return math.hypot(o.x_m - x0, o.y_m - y0) + turned * self.footprint.corner_radius_m

    def _contact_tau(self, pts: NDArray[np.float64], u: float, w: float, margin: float,
                     horizon: float) -> float:
        """First path parameter at which the grown footprint meets a point (inf if none)."""
        if not len(pts):
            return math.inf
        fp = self.footprint
        pts = self._candidates(pts, u, w, margin, horizon)
        if not len(pts):
            return math.inf
        px, py = pts[:, 0], pts[:, 1]
        r_far = fp.grown_radius_m(margin)
        dtau = self.config.sample_step_m / (abs(u) + abs(w) * r_far)
        k = max(1, int(math.ceil(horizon / dtau)))
        taus = dtau * np.arange(1, k + 1)
        th = w * taus
        if abs(w) * _STRAIGHT_RADIUS_M < abs(u) or w == 0.0:
            tx, ty = u * taus, np.zeros_like(taus)
        else:
            rad = u / w
            tx, ty = rad * np.sin(th), rad * (1.0 - np.cos(th))
        c, s = np.cos(th)[:, None], np.sin(th)[:, None]
        ddx, ddy = px[None, :] - tx[:, None], py[None, :] - ty[:, None]
        xs, ys = c * ddx + s * ddy, -s * ddx + c * ddy
        near = fp.inside(px, py, margin)
        hit = fp.inside(xs, ys, margin) & ~near[None, :]
        if near.any():
            d0 = fp.distance(px[near], py[near])
            dk = fp.distance(xs[:, near], ys[:, near])
            hit[:, near] = dk < d0[None, :] - _APPROACH_TOL_M
        rows = np.flatnonzero(hit.any(axis=1))
        if rows.size == 0:
            return math.inf
        first = int(rows[0])
        return float(taus[first - 1]) if first > 0 else 0.0

    def _candidates(self, pts: NDArray[np.float64], u: float, w: float, margin: float,
                    horizon: float) -> NDArray[np.float64]:
        """Points the grown footprint can reach along this path within the horizon."""
        fp = self.footprint
        r_far = fp.grown_radius_m(margin)
        travel = abs(u) * horizon
        d2 = np.einsum("ij,ij->i", pts, pts)
        keep = d2 <= (r_far + travel) ** 2
        if abs(w) * _STRAIGHT_RADIUS_M < abs(u) or w == 0.0:
            keep &= np.abs(pts[:, 1]) <= fp.half_width_m + margin
        else:
            # About the instantaneous centre of rotation every footprint point keeps its
            # radius, so only points whose radius lies in the footprint's range can be met.
            cy = u / w
            rx = np.array([fp.rear_m - margin, fp.front_m + margin])
            ry = np.array([-fp.half_width_m - margin, fp.half_width_m + margin])
            near_x = min(max(0.0, rx[0]), rx[1])
            near_y = min(max(cy, ry[0]), ry[1])
            rho_min = math.hypot(near_x, near_y - cy)
            rho_max = max(math.hypot(x, y - cy) for x in rx for y in ry)
            rho2 = pts[:, 0] ** 2 + (pts[:, 1] - cy) ** 2
            keep &= (rho2 >= rho_min ** 2) & (rho2 <= rho_max ** 2)
        return pts[keep]
