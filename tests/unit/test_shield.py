"""The motion shield and scan validity (SPEC 12) against hand-computed stop distances.

Scans are cast exactly against straight walls (segments), so every number below can be
worked out by hand from the footprint (x in [-0.13, 0.72], |y| <= 0.28), the 0.10 m margin,
the lidar 0.40 m ahead of the axle and the braking model (T = 0.05 + 0.10 s, 1.0 m/s^2,
2.0 rad/s^2).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from walker.core.config import ShieldConfig, WalkerConfig
from walker.core.grid import scan_endpoints_of
from walker.core.messages import Command, LaserScan, Odometry, Pose2D
from walker.core.scan_validity import BlindMonitor, assess_scan
from walker.core.shield import Footprint, MotionShield, braking_scale, stopping_distance_m

CFG = WalkerConfig()
T = CFG.shield.latency_s + CFG.shield.drive_lag_s  # 0.15 s


def cast(walls, pose=(0.0, 0.0, 0.0), cfg=CFG, stamp=0.0):
    """An exact scan from the robot at `pose` against wall segments ((x0, y0), (x1, y1))."""
    lid = cfg.lidar
    x, y, yaw = pose
    ox = x + cfg.grid.lidar_x_m * math.cos(yaw)
    oy = y + cfg.grid.lidar_x_m * math.sin(yaw)
    ang = yaw + lid.angle_min_rad + lid.angle_increment_rad * np.arange(lid.n_beams)
    dx, dy = np.cos(ang), np.sin(ang)
    ranges = np.full(lid.n_beams, np.inf)
    for (x0, y0), (x1, y1) in walls:
        ex, ey = x1 - x0, y1 - y0
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((x0 - ox) * ey - (y0 - oy) * ex) / den
            s = ((x0 - ox) * dy - (y0 - oy) * dx) / den
        ok = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        ranges = np.where(ok & (t < ranges), t, ranges)
    ranges[ranges >= lid.range_max_m] = np.inf
    ranges[ranges < lid.range_min_m] = -np.inf
    return LaserScan(stamp, lid.angle_min_rad, lid.angle_increment_rad, lid.range_min_m,
                     lid.range_max_m, ranges)


def wall_ahead(x_face):
    return [((x_face, -5.0), (x_face, 5.0))]


def make_shield(cfg=CFG, **shield):
    sc = dataclasses.replace(cfg.shield, **shield)
    return MotionShield(sc, cfg.grid, cfg.limits.u_max_mps,
                        cfg.shared.backward_speed_limit_mps,
                        cfg.shared.turn_in_place_speed_mps), sc


def shielded(scan, cmd, odom=None, blind=None, **shield):
    s, sc = make_shield(**shield)
    q = assess_scan(scan, CFG.grid, sc)
    odom = odom or Odometry(0.0)
    s.update_scan(scan_endpoints_of(scan, CFG.grid, q.returns), scan, q, odom)
    return s.limit(cmd, odom, 0.01, q.blind if blind is None else blind)


def test_braking_scale_matches_the_closed_form():
    # d = 0.38 m at 1 m/s and 1 m/s^2: v = -0.15 + sqrt(0.15^2 + 2 * 0.38) = 0.73459 m/s.
    assert braking_scale(0.38, 1.0, 0.15) == pytest.approx(-0.15 + math.sqrt(0.0225 + 0.76))
    assert braking_scale(0.0, 1.0, 0.15) == 0.0
    assert braking_scale(math.inf, 1.0, 0.15) == 1.0
    # Stopping from 0.7346 m/s takes exactly those 0.38 m: 0.7346 * 0.15 + 0.7346^2 / 2.
    assert stopping_distance_m(0.73459, 1.0, 0.15) == pytest.approx(0.38, abs=1e-4)


@pytest.mark.parametrize("face, expected", [
    # Margin-grown front at 0.72 + 0.10 = 0.82 m; distance d = face - 0.82.
    (1.20, -0.15 + math.sqrt(0.0225 + 2 * 0.38)),   # d = 0.38: 0.7346 m/s
    (1.00, -0.15 + math.sqrt(0.0225 + 2 * 0.18)),   # d = 0.18: 0.4685 m/s
    (0.90, -0.15 + math.sqrt(0.0225 + 2 * 0.08)),   # d = 0.08: 0.2772 m/s
    (1.60, 1.0),                                    # d = 0.78 > 0.15 + 0.5: full speed
])
def test_straight_at_a_wall_is_slowed_to_the_stop_distance(face, expected):
    r = shielded(cast(wall_ahead(face)), Command(1.0, 0.0), sample_step_m=0.0005)
    assert r.command.u_mps == pytest.approx(expected, abs=2e-3)
    assert r.clearance_m == pytest.approx(face - 0.72, abs=1e-9)
    assert r.reason == ("clear" if expected == 1.0 else "limited")
    if expected < 1.0:
        assert r.contact_distance_m == pytest.approx(face - 0.82, abs=1e-3)


def test_slowing_keeps_the_commanded_arc():
    r = shielded(cast(wall_ahead(1.0)), Command(0.8, 0.2))
    assert r.command.u_mps < 0.8 and r.scale < 1.0
    assert r.command.omega_radps / r.command.u_mps == pytest.approx(0.2 / 0.8)


def test_inside_the_margin_no_speed_toward_the_wall_under_any_push():
    scan = cast(wall_ahead(0.80))  # clearance 0.08 m < 0.10 m
    for u in (0.01, 0.1, 1.0, 5.0):
        r = shielded(scan, Command(u, 0.0))
        assert r.command.u_mps == 0.0 and r.reason == "stop"
    # Backing away is allowed (and bounded by the backward speed limit, 0.3 m/s).
    assert shielded(scan, Command(-0.2, 0.0)).command == Command(-0.2, 0.0)
    assert shielded(scan, Command(-0.9, 0.0)).command.u_mps == pytest.approx(-0.3)


def test_turning_in_place_needs_a_free_sweep():
    # Corner radius hypot(0.72, 0.28) = 0.7725 m; with the 0.04 m turn margin, 0.8125 m.
    fp = Footprint.of(CFG.shield)
    assert fp.corner_radius_m == pytest.approx(math.hypot(0.72, 0.28))
    free = shielded(cast(wall_ahead(0.90)), Command(0.0, 0.8))
    assert free.command == Command(0.0, 0.8) and free.reason == "clear"
    # A wall at 0.78 m: turning left, the right front corner of the grown rectangle,
    # (0.76, -0.32), reaches x = 0.78 after theta = atan2(0.32, 0.76) - acos(0.78 / |c|)
    # = 0.069 rad of turning.
    theta = math.atan2(0.32, 0.76) - math.acos(0.78 / math.hypot(0.76, 0.32))
    r = shielded(cast(wall_ahead(0.78)), Command(0.0, 1.0), sample_step_m=0.0005)
    # lambda = A (-T + sqrt(T^2 + 2 theta / A)) with A = 2 rad/s^2 / 1 rad/s.
    lam = 2.0 * (-T + math.sqrt(T * T + 2 * theta / 2.0))
    assert r.command.omega_radps == pytest.approx(lam, abs=5e-3)
    # Right against the wall the sweep is not free: no turning.
    assert shielded(cast(wall_ahead(0.74)), Command(0.0, 1.0)).command.omega_radps == 0.0


def test_a_blocked_path_offers_turning_in_place():
    # Pushing into a wall 0.10 m away with a twist: the arc is blocked (0.08 m clearance),
    # turning in place sweeps to 0.85 - 0.7725 = 0.078 m > 0.04 m: the turn is kept.
    r = shielded(cast(wall_ahead(0.85)), Command(0.02, 0.5))
    assert r.reason == "turn_only" and r.command.u_mps == 0.0 and r.command.omega_radps > 0.0


def test_blind_and_no_scan_allow_no_forward_motion():
    lid = CFG.lidar
    nan = LaserScan(0.0, lid.angle_min_rad, lid.angle_increment_rad, lid.range_min_m,
                    lid.range_max_m, np.full(lid.n_beams, np.nan))
    q = assess_scan(nan, CFG.grid, CFG.shield)
    assert q.blind and q.valid_fraction == 0.0
    r = shielded(nan, Command(1.0, 0.0))
    assert r.command.u_mps == 0.0 and r.reason == "blind" and r.speed_limit_mps == 0.0
    # The unseen space all around counts as occupied: no turning either.
    assert shielded(nan, Command(0.0, 1.0)).command.omega_radps == 0.0
    assert shielded(nan, Command(-0.2, 0.0)).command.u_mps == pytest.approx(-0.2)
    s, _ = make_shield()
    r = s.limit(Command(0.5, 0.0), Odometry(0.0), 0.01, blind=True)
    assert r.command.u_mps == 0.0 and r.reason == "no_scan"


def test_too_close_returns_make_the_lidar_blind():
    lid = CFG.lidar
    r = np.full(lid.n_beams, 5.0)
    ang = lid.angle_min_rad + lid.angle_increment_rad * np.arange(lid.n_beams)
    r[np.abs(ang) < 0.3] = -np.inf  # something against the window straight ahead
    scan = LaserScan(0.0, lid.angle_min_rad, lid.angle_increment_rad, lid.range_min_m,
                     lid.range_max_m, r)
    q = assess_scan(scan, CFG.grid, CFG.shield)
    assert q.blind and q.too_close_fraction > CFG.shield.max_too_close_fraction
    # A return inside the footprint (0.2 m from the lidar: x = 0.6 < 0.72) is too close too.
    r2 = np.full(lid.n_beams, 5.0)
    r2[np.abs(ang) < 0.3] = 0.2
    q2 = assess_scan(dataclasses.replace(scan, ranges=r2), CFG.grid, CFG.shield)
    assert q2.blind and not q2.returns[np.abs(ang) < 0.3].any()
    # A reading at range_max is no return (REP 117), not an obstacle.
    r3 = np.full(lid.n_beams, lid.range_max_m)
    q3 = assess_scan(dataclasses.replace(scan, ranges=r3), CFG.grid, CFG.shield)
    assert not q3.blind and q3.no_return.all() and not q3.returns.any()


def test_blind_clears_only_after_good_scans():
    mon = BlindMonitor(CFG.shield)
    assert mon.blind  # no scan yet
    good = assess_scan(cast(wall_ahead(3.0)), CFG.grid, CFG.shield)
    bad = dataclasses.replace(good, blind=True)
    assert not mon.update(good, 0.0)
    assert mon.update(bad, 0.025)
    assert mon.update(good, 0.05) and mon.update(good, 0.25)
    assert not mon.update(good, 0.275 + 1e-9)  # 0.25 s after the last bad scan


def test_unseen_cells_ahead_count_as_occupied():
    lid = CFG.lidar
    ang = lid.angle_min_rad + lid.angle_increment_rad * np.arange(lid.n_beams)
    r = np.full(lid.n_beams, 8.0)
    r[np.abs(ang) < math.radians(10)] = np.nan  # a 20 degree hole straight ahead
    scan = LaserScan(0.0, lid.angle_min_rad, lid.angle_increment_rad, lid.range_min_m,
                     lid.range_max_m, r)
    assert not assess_scan(scan, CFG.grid, CFG.shield).blind
    res = shielded(scan, Command(1.0, 0.0))
    assert res.command.u_mps < 0.2 and res.reason in ("limited", "stop")
    # One dropped beam among good neighbours leaves no hole.
    r1 = np.full(lid.n_beams, 8.0)
    r1[int(np.argmin(np.abs(ang)))] = np.nan
    assert shielded(dataclasses.replace(scan, ranges=r1), Command(1.0, 0.0)).reason == "clear"


def test_points_move_with_the_odometry_between_scans():
    s, sc = make_shield(sample_step_m=0.0005)
    scan = cast(wall_ahead(1.5))
    q = assess_scan(scan, CFG.grid, sc)
    s.update_scan(scan_endpoints_of(scan, CFG.grid, q.returns), scan, q, Odometry(0.0))
    # 0.3 m further on: the wall is 1.2 m ahead, as in the first stop-distance case.
    r = s.limit(Command(1.0, 0.0), Odometry(0.3, 0.5, 0.0, 0.3, 0.0, 0.0), 0.01, False)
    assert r.command.u_mps == pytest.approx(-0.15 + math.sqrt(0.0225 + 0.76), abs=2e-3)


def test_backing_is_bounded_by_distance():
    s, sc = make_shield()
    scan = cast(wall_ahead(5.0))
    q = assess_scan(scan, CFG.grid, sc)
    s.update_scan(scan_endpoints_of(scan, CFG.grid, q.returns), scan, q, Odometry(0.0))
    t, allowed = 0.0, []
    for _ in range(1000):  # 10 s at -0.3 m/s
        t += 0.01
        r = s.limit(Command(-0.3, 0.0), Odometry(t, -0.3), 0.01, False)
        allowed.append(r.command.u_mps)
    # 2.5 m at 0.3 m/s: 8.33 s of backing, then none until the robot moves forward.
    n = sum(1 for u in allowed if u < 0)
    assert n == pytest.approx(834, abs=1)
    assert r.reason == "backing_limit"
    s.limit(Command(0.3, 0.0), Odometry(t + 0.01, 0.3), 0.01, False)
    assert s.limit(Command(-0.3, 0.0), Odometry(t + 0.02, -0.1), 0.01, False).command.u_mps < 0


def test_the_shield_can_be_turned_off():
    r = shielded(cast(wall_ahead(0.75)), Command(1.0, 0.0), enabled=False)
    assert r.command == Command(1.0, 0.0) and r.reason == "off"


def _clearance(pose, walls, fp):
    """True footprint-to-wall distance for the robot at `pose` (walls sampled every 5 mm)."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    best = math.inf
    for (x0, y0), (x1, y1) in walls:
        n = int(math.hypot(x1 - x0, y1 - y0) / 0.005) + 1
        px, py = np.linspace(x0, x1, n) - x, np.linspace(y0, y1, n) - y
        rx, ry = c * px + s * py, -s * px + c * py
        best = min(best, float(fp.distance(rx, ry).min()))
    return best


def _integrate(pose, u, w, dt):
    x, y, yaw = pose
    if abs(w) < 1e-9:
        return (x + u * dt * math.cos(yaw), y + u * dt * math.sin(yaw), yaw)
    r = u / w
    return (x + r * (math.sin(yaw + w * dt) - math.sin(yaw)),
            y - r * (math.cos(yaw + w * dt) - math.cos(yaw)), yaw + w * dt)


@settings(max_examples=60, deadline=None)
@given(
    dist=st.floats(0.84, 3.0), wall_angle=st.floats(-1.3, 1.3),
    u=st.floats(0.0, 1.0), w=st.floats(-1.0, 1.0), offset=st.floats(-1.0, 1.0),
)
def test_the_shielded_command_never_leads_to_contact(dist, wall_angle, u, w, offset):
    """From random poses near random walls with random pushes, a kinematic rollout of the
    shielded command under the braking model (reaction T, then the deceleration limits along
    the same arc) never touches the wall, and keeps the margin less the sampling step."""
    # A wall whose nearest point is `dist` ahead of the axle, tilted by `wall_angle`.
    nx, ny = math.cos(wall_angle), math.sin(wall_angle)
    cx, cy = dist * nx + offset * -ny, dist * ny + offset * nx
    walls = [((cx - 6 * ny, cy + 6 * nx), (cx + 6 * ny, cy - 6 * nx))]
    fp = Footprint.of(CFG.shield)
    start = _clearance((0.0, 0.0, 0.0), walls, fp)
    if start < CFG.shield.clearance_margin_m:
        return  # starts inside the margin: covered by the approach rule's own tests
    r = shielded(cast(walls), Command(u, w))
    cu, cw = r.command.u_mps, r.command.omega_radps
    pose, dt, t = (0.0, 0.0, 0.0), 0.002, 0.0
    lam = 1.0
    rate = min([CFG.shield.brake_decel_mps2 / abs(cu)] if cu else [math.inf]
               + ([CFG.shield.brake_alpha_radps2 / abs(cw)] if cw else [math.inf]))
    worst = math.inf
    while lam > 0:
        pose = _integrate(pose, lam * cu, lam * cw, dt)
        t += dt
        if t > T:
            lam -= rate * dt if math.isfinite(rate) else 1.0
        worst = min(worst, _clearance(pose, walls, fp))
    margin = (CFG.shield.turn_margin_m if r.command.u_mps == 0 else
              CFG.shield.clearance_margin_m)
    assert worst > 0.0
    assert worst >= min(margin, start) - CFG.shield.sample_step_m - 0.005


def test_controller_records_what_the_shield_did(driver, make_box_map):
    d = driver(make_box_map([(0.82, -5.0, 1.0, 5.0)]), Pose2D(0.0, 0.0, 0.0))  # front 0.10 m off
    d.grip()
    recs = d.push(60.0, seconds=1.0)
    assert all(r.command.u_mps == 0.0 for r in recs)
    assert recs[-1].shield.reason == "stop" and recs[-1].requested.u_mps > 0.0
    assert recs[-1].shield.clearance_m == pytest.approx(0.10, abs=0.03)


def test_config_rejects_a_turn_margin_above_the_stop_margin():
    from walker.errors import ConfigError

    with pytest.raises(ConfigError, match="turn_margin_m"):
        ShieldConfig(turn_margin_m=0.2, clearance_margin_m=0.1)
