"""Lidar ray casting on occupancy maps (walker.world.raycast), against hand-computed ranges."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.core.config import GridConfig, LidarConfig, ShieldConfig
from walker.core.messages import Pose2D
from walker.core.scan_validity import assess_scan
from walker.world.beam_model import reported_ranges
from walker.world.maps import OccupancyMap, load_map, shipped_map
from walker.world.raycast import cast_rays, cast_scan, lidar_pose_in_map

RES = 0.05
EXACT = LidarConfig(noise_std_m=0.0)


MAP_FRAME = Pose2D(0.0, 0.0, 0.0)


def wall_map(wall_cols: slice = slice(60, 64), shape: tuple[int, int] = (100, 100),
             origin: Pose2D = MAP_FRAME) -> OccupancyMap:
    """5 m x 5 m map; by default one wall over all rows at x in [3.0, 3.2] (cols 60..63)."""
    occ = np.zeros(shape, dtype=bool)
    occ[:, wall_cols] = True
    return OccupancyMap(occupied=occ, unknown=np.zeros(shape, bool), resolution_m=RES,
                        origin=origin)


def test_beam_count_and_angles_match_lidar_config() -> None:
    scan = cast_scan(wall_map(), Pose2D(1.0, 2.5, 0.0), LidarConfig())
    assert scan.n_beams == 1081
    assert scan.angle_min == pytest.approx(-math.radians(135.0), abs=1e-12)
    assert scan.angle_increment == pytest.approx(math.radians(0.25), abs=1e-15)
    assert scan.angle_max == pytest.approx(math.radians(135.0), abs=1e-12)
    assert scan.angles[540] == pytest.approx(0.0, abs=1e-12)
    assert (scan.range_min, scan.range_max) == (0.06, 20.0)
    assert scan.stamp_s == 0.0
    other = LidarConfig(angle_min_rad=-1.0, angle_increment_rad=0.5, n_beams=5)
    scan = cast_scan(wall_map(), Pose2D(1.0, 2.5, 0.0), other, stamp_s=3.5)
    np.testing.assert_allclose(scan.angles, [-1.0, -0.5, 0.0, 0.5, 1.0], atol=1e-15)
    assert scan.stamp_s == 3.5


def test_single_wall_centre_and_oblique_beams() -> None:
    # Lidar at x = 1.0 (between cells), wall face at x = 3.0: centre beam 2.0 m, and a beam at
    # angle theta (pointing forward) meets the same plane face at 2.0 / cos(theta) while it
    # stays in the map (y = 2.6 + 2.0 tan theta within [0, 5]).
    y0 = 2.6
    scan = cast_scan(wall_map(), Pose2D(1.0, y0, 0.0), EXACT)
    assert scan.ranges[540] == pytest.approx(2.0, abs=1e-9)
    theta = scan.angles
    oblique = (np.cos(theta) > 0) & (np.abs(2.0 * np.tan(theta)) < 2.35)
    assert oblique.sum() > 300
    np.testing.assert_allclose(scan.ranges[oblique], 2.0 / np.cos(theta[oblique]), rtol=0,
                               atol=1e-9)


def test_wall_off_the_grid_is_quantised_to_cells() -> None:
    # A wall whose face is meant at x = 3.01 occupies the cell [3.00, 3.05): the range is off
    # by less than one cell.
    m = wall_map(slice(int(3.01 / RES), 64))
    r = cast_rays(m, 1.0, 2.6, [0.0, 0.3], 20.0)
    assert abs(r[0] - 2.01) < RES and abs(r[1] - 2.01 / math.cos(0.3)) < RES / math.cos(0.3)
    assert r[0] == pytest.approx(2.0, abs=1e-9)


def test_lidar_yaw_turns_the_beams() -> None:
    # Facing 30 deg to the left, the beam at -30 deg in the lidar frame hits head on (2.0 m)
    # and the centre beam hits at 2.0 / cos 30 deg.
    lidar = LidarConfig(angle_min_rad=-math.radians(30), angle_increment_rad=math.radians(30),
                        n_beams=2, noise_std_m=0.0)
    scan = cast_scan(wall_map(), Pose2D(1.0, 2.6, math.radians(30)), lidar)
    np.testing.assert_allclose(scan.ranges, [2.0, 2.0 / math.cos(math.radians(30))],
                               rtol=0, atol=1e-9)


def test_wall_behind_and_across_face_the_same_way() -> None:
    # Lidar at x = 4.0 beyond the wall (which ends at 3.2) looking back (-x): 0.8 m.
    r = cast_rays(wall_map(), 4.0, 2.6, [math.pi], 20.0)
    assert r[0] == pytest.approx(0.8, abs=1e-9)


def test_no_wall_gives_inf() -> None:
    m = wall_map(slice(0, 0))
    scan = cast_scan(m, Pose2D(1.0, 2.6, 0.3), EXACT)
    assert np.isinf(scan.ranges).all()


def test_beyond_range_max_gives_inf() -> None:
    lidar = LidarConfig(range_max_m=1.5, noise_std_m=0.0)
    scan = cast_scan(wall_map(), Pose2D(1.0, 2.6, 0.0), lidar)
    assert np.isinf(scan.ranges[540])
    # Exactly at range_max is still a return.
    assert cast_rays(wall_map(), 1.0, 2.6, [0.0], 2.0)[0] == pytest.approx(2.0, abs=1e-9)
    assert np.isinf(cast_rays(wall_map(), 1.0, 2.6, [0.0], 1.99)[0])


def test_leaving_the_map_gives_inf() -> None:
    # Beams pointing away from the wall leave the 5 m map and see nothing.
    scan = cast_scan(wall_map(), Pose2D(1.0, 2.6, math.pi), EXACT)
    assert np.isinf(scan.ranges[540])


def test_closer_than_range_min_is_minus_inf() -> None:
    # Lidar 0.03 m in front of the wall face, range_min 0.06: beams with 0.03 / cos(theta)
    # < 0.06, i.e. |theta| < 60 deg, are too close (REP 117: -inf); the others hit at
    # 0.03 / cos(theta).
    scan = cast_scan(wall_map(), Pose2D(2.97, 2.6, 0.0), EXACT)
    theta = np.abs(scan.angles)
    assert np.isneginf(scan.ranges[theta < math.radians(59.9)]).all()
    assert not np.isnan(scan.ranges).any()
    valid = (theta > math.radians(60.1)) & (theta < math.radians(85))
    np.testing.assert_allclose(scan.ranges[valid], 0.03 / np.cos(theta[valid]), atol=1e-9)


def test_lidar_inside_an_occupied_cell_is_all_too_close() -> None:
    scan = cast_scan(wall_map(), Pose2D(3.1, 2.6, 0.0), EXACT)
    assert np.isneginf(scan.ranges).all()
    assert assess_scan(scan, GridConfig(), ShieldConfig()).blind
    assert (cast_rays(wall_map(), 3.1, 2.6, [0.0, 2.0], 20.0) == 0.0).all()


def test_unknown_cells_do_not_stop_beams() -> None:
    occ = np.zeros((100, 100), bool)
    occ[:, 60:64] = True
    unknown = np.zeros_like(occ)
    unknown[:, 30:50] = True
    m = OccupancyMap(occupied=occ, unknown=unknown, resolution_m=RES, origin=Pose2D(0, 0, 0))
    assert cast_rays(m, 1.0, 2.6, [0.0], 20.0)[0] == pytest.approx(2.0, abs=1e-9)


def test_noise_only_with_rng_and_with_the_configured_std() -> None:
    # Closed 5 m box so every beam returns.
    occ = np.zeros((100, 100), bool)
    occ[:2] = occ[-2:] = True
    occ[:, :2] = occ[:, -2:] = True
    m = OccupancyMap(occupied=occ, unknown=np.zeros_like(occ), resolution_m=RES,
                     origin=Pose2D(0, 0, 0))
    pose = Pose2D(2.5, 2.5, 0.4)
    lidar = LidarConfig(noise_std_m=0.02)
    exact = cast_scan(m, pose, lidar)
    assert np.array_equal(exact.ranges, cast_scan(m, pose, EXACT).ranges)
    noisy = cast_scan(m, pose, lidar, rng=np.random.default_rng(5))
    err = noisy.ranges - exact.ranges
    assert np.isfinite(err).all()
    # 1081 samples: the sample std is within 10 % of 0.02 with overwhelming probability
    # (its own std is about 0.02 / sqrt(2 * 1081), 2 %).
    assert np.std(err) == pytest.approx(0.02, rel=0.10)
    assert abs(np.mean(err)) < 4 * 0.02 / math.sqrt(err.size)
    again = cast_scan(m, pose, lidar, rng=np.random.default_rng(5))
    assert np.array_equal(noisy.ranges, again.ranges)
    different = cast_scan(m, pose, lidar, rng=np.random.default_rng(6))
    assert not np.array_equal(noisy.ranges, different.ranges)


def test_noise_keeps_no_return_and_too_close() -> None:
    lidar = LidarConfig(noise_std_m=0.05)
    clean = cast_scan(wall_map(), Pose2D(2.97, 2.6, 0.0), lidar)
    noisy = cast_scan(wall_map(), Pose2D(2.97, 2.6, 0.0), lidar, rng=np.random.default_rng(1))
    assert np.isneginf(clean.ranges).any() and np.isposinf(clean.ranges).any()
    np.testing.assert_array_equal(np.isneginf(noisy.ranges), np.isneginf(clean.ranges))
    np.testing.assert_array_equal(np.isposinf(noisy.ranges), np.isposinf(clean.ranges))
    finite = np.isfinite(noisy.ranges)
    assert (noisy.ranges[finite] >= lidar.range_min_m).all()


def test_rotated_map_origin() -> None:
    # Origin (5, 0) with yaw +90 deg: the grid's columns run along world +y and its rows along
    # world -x. The wall in cols 60..63 is therefore world y in [3.0, 3.2], for x in (0, 5].
    # From (4.0, 0.5) looking along +y the wall is 2.5 m away; at 20 deg off, 2.5 / cos 20.
    m = wall_map(origin=Pose2D(5.0, 0.0, math.pi / 2))
    r = cast_rays(m, 4.0, 0.5, [math.pi / 2, math.pi / 2 + math.radians(20), 0.0], 20.0)
    assert r[0] == pytest.approx(2.5, abs=1e-9)
    assert r[1] == pytest.approx(2.5 / math.cos(math.radians(20)), abs=1e-9)
    assert np.isinf(r[2])


def test_lidar_outside_the_map() -> None:
    # From x = -2 (2 m left of the map) the beam enters at x = 0 and hits the wall face at 3.0.
    r = cast_rays(wall_map(), -2.0, 2.6, [0.0, math.atan2(1.0, 5.0), math.pi], 20.0)
    assert r[0] == pytest.approx(5.0, abs=1e-9)
    assert r[1] == pytest.approx(math.hypot(5.0, 1.0), abs=1e-9)
    assert np.isinf(r[2])


def test_single_cell_hit_on_its_side_face() -> None:
    # One occupied cell [1.00, 1.05] x [0.50, 0.55]; from (0, 0) a beam aimed at (1.0, 0.52)
    # hits its left face at that point; one aimed at (1.02, 0.5) hits its bottom face; one
    # aimed at (1.0, 0.56) passes above it.
    occ = np.zeros((40, 40), bool)
    occ[10, 20] = True
    m = OccupancyMap(occupied=occ, unknown=np.zeros_like(occ), resolution_m=RES,
                     origin=Pose2D(0, 0, 0))
    angles = [math.atan2(0.52, 1.0), math.atan2(0.5, 1.02), math.atan2(0.56, 1.0)]
    r = cast_rays(m, 0.0, 0.0, angles, 20.0)
    assert r[0] == pytest.approx(math.hypot(1.0, 0.52), abs=1e-9)
    assert r[1] == pytest.approx(math.hypot(1.02, 0.5), abs=1e-9)
    assert np.isinf(r[2])


def _reference(m: OccupancyMap, x: float, y: float, angles: np.ndarray,
               range_max: float) -> np.ndarray:
    """Slab intersection of each ray with every occupied cell taken as a box."""
    rows, cols = np.nonzero(m.occupied)
    u0, v0 = cols * m.resolution_m, rows * m.resolution_m
    u, v = (float(c) for c in m.world_to_grid(x, y))
    out = []
    for a in angles:
        dx, dy = math.cos(a - m.origin.yaw_rad), math.sin(a - m.origin.yaw_rad)
        tx = np.sort(np.stack([(u0 - u) / dx, (u0 + m.resolution_m - u) / dx]), axis=0)
        ty = np.sort(np.stack([(v0 - v) / dy, (v0 + m.resolution_m - v) / dy]), axis=0)
        t_in, t_out = np.maximum(tx[0], ty[0]), np.minimum(tx[1], ty[1])
        hit = (t_in <= t_out) & (t_out > 0)
        t = np.maximum(t_in[hit], 0.0).min() if hit.any() else np.inf
        out.append(t if t <= range_max else np.inf)
    return np.array(out)


@pytest.mark.parametrize("seed", range(6))
def test_matches_exact_box_intersection_on_random_maps(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = (int(n) for n in rng.integers(5, 40, 2))
    occ = rng.random((h, w)) < rng.uniform(0.02, 0.25)
    res = [0.05, 0.1, 0.25][seed % 3]
    origin = Pose2D(float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)),
                    float(rng.uniform(-3, 3)) if seed % 2 else 0.0)
    m = OccupancyMap(occupied=occ, unknown=np.zeros_like(occ), resolution_m=res, origin=origin)
    x, y = (float(c) for c in m.cell_to_world(rng.uniform(-3, h + 3), rng.uniform(-3, w + 3)))
    # Random directions are never exactly along a grid line, where "hit" is a matter of taste.
    angles = rng.uniform(-math.pi, math.pi, 200)
    range_max = float(rng.uniform(1.0, 8.0))
    got = cast_rays(m, x, y, angles, range_max)
    want = _reference(m, x, y, angles, range_max)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(got[finite], want[finite], rtol=0, atol=1e-9)


def test_lidar_pose_in_map_composes_the_mount() -> None:
    # Robot at (1, 2) facing +y; mount 0.4 m forward, 0.1 m left, yawed 0.2 rad: the lidar is
    # at (1 - 0.1, 2 + 0.4) facing pi/2 + 0.2.
    grid = GridConfig(lidar_x_m=0.4, lidar_y_m=0.1, lidar_yaw_rad=0.2)
    p = lidar_pose_in_map(Pose2D(1.0, 2.0, math.pi / 2), grid)
    assert p.x_m == pytest.approx(0.9, abs=1e-12)
    assert p.y_m == pytest.approx(2.4, abs=1e-12)
    assert p.yaw_rad == pytest.approx(math.pi / 2 + 0.2, abs=1e-12)
    wrapped = lidar_pose_in_map(Pose2D(0.0, 0.0, 3.0), GridConfig(lidar_yaw_rad=0.5))
    assert wrapped.yaw_rad == pytest.approx(3.5 - 2 * math.pi, abs=1e-12)
    default = lidar_pose_in_map(Pose2D(0.0, 0.0, 0.0), GridConfig())
    assert (default.x_m, default.y_m, default.yaw_rad) == (0.40, 0.0, 0.0)


# worlds/README.md poses (robot frame in the map frame) and the nearest lidar range expected
# there, computed from the map geometry with the lidar 0.40 m ahead of the rotation axis.
README_POSES = [
    ("open_hall", (0.0, 0.0, 0.0), 9.6),  # wall x = 10, lidar x = 0.4
    ("open_hall", (9.2, 0.0, 0.0), 0.4),
    # lidar at 0.8 + 0.4 cos 45 deg; wall face x = 2.0, seen by the beam at -45 deg
    ("straight_wall", (0.8, 0.0, math.pi / 4), 1.2 - 0.4 * math.cos(math.pi / 4)),
    ("straight_wall", (1.2, 0.0, 0.0), 0.4),
    ("straight_wall", (-4.0, 0.0, 0.0), 5.6),
    ("t_junction", (0.5, 0.0, 0.0), 1.0),  # stem side walls at y = +-1, beams at +-90 deg
    ("t_junction", (-4.0, 0.0, 0.0), 1.0),
    ("t_junction", (3.0, 3.0, math.pi / 2), 1.0),  # branch walls at x = 2 and 4
    ("crossroads", (-5.5, 0.0, 0.0), 1.0),
    ("crossroads", (-2.5, 0.0, 0.0), 1.0),
    # lidar at (-0.6, 0): the first beam that misses the 0.9 m door is at 10 deg
    ("doorway", (-1.0, 0.0, 0.0), 2.6 / math.cos(math.radians(10))),
    ("doorway", (-1.0, 2.0, 0.0), 1.0),  # room wall at y = 3
    ("lab", (3.0, 2.5, 0.0), 1.7),  # desk top edge y = 0.8 straight below the lidar at x = 3.4
    # pillar corner (14.0, 0.7) from the lidar at (12.4, 2.5), seen by the beam at -48.25 deg
    ("lab", (12.0, 2.5, 0.0), 1.8 / math.sin(math.radians(48.25))),
]


@pytest.mark.parametrize(("name", "pose", "nearest"), README_POSES)
def test_readme_poses_nearest_range(name: str, pose: tuple[float, float, float],
                                    nearest: float) -> None:
    m = load_map(shipped_map(name))
    scan = cast_scan(m, lidar_pose_in_map(Pose2D(*pose), GridConfig()), EXACT)
    assert np.isfinite(scan.ranges).all()
    assert float(np.min(scan.ranges)) == pytest.approx(nearest, abs=1e-9)


@pytest.mark.parametrize(("name", "pose", "ahead"), [
    ("open_hall", (0.0, 0.0, 0.0), 9.6),
    ("t_junction", (0.5, 0.0, 0.0), 3.1),  # far wall of the crossing corridor at x = 4.0
    ("crossroads", (-5.5, 0.0, 0.0), 12.1),  # east end wall at x = 7
    ("doorway", (-1.0, 0.0, 0.0), 8.8),  # through the door to room B's far wall at x = 8.2
    ("lab", (3.0, 2.5, 0.0), 14.8),  # through the opening to the wall at x = 18.2
])
def test_readme_poses_straight_ahead(name: str, pose: tuple[float, float, float],
                                     ahead: float) -> None:
    m = load_map(shipped_map(name))
    scan = cast_scan(m, lidar_pose_in_map(Pose2D(*pose), GridConfig()), EXACT)
    assert scan.ranges[540] == pytest.approx(ahead, abs=1e-9)


# --- the beam model shared with the simulated lidar (walker.world.beam_model) ---------------


def test_beam_model_by_hand() -> None:
    # range_min 0.5, range_max 4: no hit and beyond range -> +inf, closer than range_min (0
    # included) -> -inf, a return is kept, range_max itself stays (scan_validity: no return).
    lidar = LidarConfig(range_min_m=0.5, range_max_m=4.0, noise_std_m=0.0)
    hits = np.array([np.inf, 4.5, 4.0, 2.0, 0.5, 0.49, 0.0])
    out = reported_ranges(hits, lidar)
    np.testing.assert_array_equal(out, [np.inf, np.inf, 4.0, 2.0, 0.5, -np.inf, -np.inf])
    assert hits[1] == 4.5  # the input is not modified


def test_beam_model_noise_only_on_returns_and_clipped() -> None:
    lidar = LidarConfig(range_min_m=0.5, range_max_m=4.0, noise_std_m=1.0)
    hits = np.array([np.inf, 0.1, 0.6, 2.0, 3.9])
    out = reported_ranges(hits, lidar, np.random.default_rng(3))
    noise = np.random.default_rng(3).normal(0.0, 1.0, hits.size)  # one draw for every beam
    assert out[0] == np.inf and out[1] == -np.inf
    np.testing.assert_allclose(out[2:], np.clip(hits[2:] + noise[2:], 0.5, 4.0))
    assert ((out[2:] >= 0.5) & (out[2:] <= 4.0)).all()


def test_cast_scan_reports_through_the_beam_model() -> None:
    lidar = LidarConfig(noise_std_m=0.03)
    pose = Pose2D(2.97, 2.6, 0.0)
    beams = lidar.angle_min_rad + lidar.angle_increment_rad * np.arange(lidar.n_beams)
    hits = cast_rays(wall_map(), pose.x_m, pose.y_m, beams, lidar.range_max_m)
    scan = cast_scan(wall_map(), pose, lidar, rng=np.random.default_rng(8))
    np.testing.assert_array_equal(scan.ranges,
                                  reported_ranges(hits, lidar, np.random.default_rng(8)))
