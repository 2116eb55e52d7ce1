"""The tight-space level: narrow openings the regular levels cannot see (SPEC 6.1).

A standard 0.9 m interior door leaves the regular levels nothing: their obstacles are inflated
by the footprint circle, their end points are 0.1 m apart and a cluster must span more than
W_span = 0.8 m on its circle (SPEC 5-6), so the planner is Idle in front of the door and the
user stops. The tight level is consulted only then. It is a forward cone of fine paths
(`TightConfig`), tested with the footprint's real rectangle instead of a circle: a path is
blocked at its first sample where an obstacle cell's centre lies inside the rectangle, grown
by `margin_m`, posed on the path with the path's heading. Cells inside the rectangle where the
robot stands now never block (the shield, SPEC 12, answers for those), so the robot is not
stuck in a door it is already in.

Free paths form clusters by the C_sep rule with no minimum span: the rectangle has already
decided that the robot fits. A cluster is a passage only if it is a gap (`is_passage`): paths on
both sides of it in the cone are blocked (a cluster reaching an edge of the cone is open floor,
which the levels judge), and the lidar sees through
it at least `see_through_m`, and `see_beyond_m` further than the nearest return beside it in
the cone (the door's jambs), so open floor before a wall is not taken for a passage.

Where no path is free to its end (the end wall of a galley, the WC a user walks up to), the
paths clear for at least `approach_reach_m` form the clusters instead, kept only if blocked
paths flank them on both sides (an approach into a narrow space), or whatever their sides when
the levels see no cluster at all (inside a small room, where Idle would only let the user turn
in place); they are followed the same way until the shield (SPEC 12) stops the robot before
what is ahead.

It is consulted when the levels see no cluster (Idle would follow), and when no cluster of the
levels lies within `intent_window_rad` of the intention: a user walking at a door in a room,
whose sides the levels see as openings (the user's own arc may be free, through a gap narrower
than W_span). Then a passage within the window is followed, and kept while the tight level sees
it, whatever the far level sees through the door. The controller guides the user along the cluster's
centre path (robot control, as in Assistive) at most at `max_speed_mps`.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, field

import numpy as np
from numpy.typing import NDArray

from walker.core.bundle import PathBundle, make_bundle
from walker.core.clustering import group_free_paths, make_cluster
from walker.core.config import ShieldConfig, TightConfig
from walker.core.grid import _NO_HIT, GridGeometry, LocalGrid, first_hits
from walker.core.messages import LaserScan
from walker.core.record import Cluster, LevelResult


@dataclass(frozen=True)
class TightGeometry:
    """The tight level's bundle and, per grid cell, the first sample of each path it blocks.

    Attributes:
        bundle: the tight level's paths.
        first_hit: int16 (n_cells, n_paths), int16 max where the cell never blocks the path.
        near: cells that block some path (only these are gathered per cycle).
        end_bearings: bearing of each path's end point seen from the lidar, rad.
    """

    bundle: PathBundle
    first_hit: NDArray[np.int16] = field(repr=False)
    near: NDArray[np.bool_] = field(repr=False)
    end_bearings: NDArray[np.float64] = field(repr=False)


def _headings(bundle: PathBundle) -> NDArray[np.float64]:
    """The path's heading at each sample (n_paths, n_max), rad: an arc of curvature kappa turns
    by kappa s, and the arc-line paths (SPEC 5) stop turning at a quarter turn."""
    k = bundle.kappas[:, None]
    return np.sign(k) * np.minimum(np.abs(k) * bundle.arclength_m, math.pi / 2)


def tight_geometry(g: GridGeometry, tight: TightConfig, shield: ShieldConfig) -> TightGeometry:
    """The tight level's geometry on the grid `g`, from the on-disk cache when it is there
    (`walker.core.geometry_cache`)."""
    from walker.core.geometry_cache import bundle_arrays, bundle_from_arrays, cached

    def to_arrays(t: TightGeometry) -> dict[str, np.ndarray]:
        return {"first_hit": t.first_hit, "near": t.near, "end_bearings": t.end_bearings,
                **bundle_arrays(t.bundle, "")}

    def from_arrays(a: dict[str, np.ndarray]) -> TightGeometry | None:
        b = bundle_from_arrays(a, "")
        if a["first_hit"].shape != (g.nx * g.ny, b.n_paths):
            return None
        return TightGeometry(b, a["first_hit"], a["near"], a["end_bearings"])

    footprint = (shield.footprint_front_m, shield.footprint_rear_m,
                 shield.footprint_half_width_m)
    settings = (astuple(g.config), g.x0_m, g.y0_m, g.nx, g.ny, astuple(tight), footprint)
    return cached("tight-geometry", settings, lambda: make_tight_geometry(g, tight, shield),
                  to_arrays, from_arrays)


def make_tight_geometry(g: GridGeometry, tight: TightConfig,
                        shield: ShieldConfig) -> TightGeometry:
    """Bundle and blocking table of the tight level on the grid `g` (module docstring)."""
    bundle = make_bundle(tight.radius_m, tight.phi_max_rad, tight.endpoint_spacing_m,
                         tight.sample_step_m)
    m = tight.margin_m
    front, rear = shield.footprint_front_m + m, shield.footprint_rear_m - m
    half = shield.footprint_half_width_m + m
    res = g.config.resolution_m
    n_paths, n_max = bundle.arclength_m.shape
    heading = _headings(bundle)
    real = np.arange(n_max)[None, :] < bundle.n_samples[:, None]
    real[:, 0] = False  # the rectangle where the robot stands blocks nothing
    path_idx, sample_idx = np.nonzero(real)
    px = bundle.points_m[path_idx, sample_idx, 0]
    py = bundle.points_m[path_idx, sample_idx, 1]
    c, s = np.cos(heading[path_idx, sample_idx]), np.sin(heading[path_idx, sample_idx])
    # Candidate cells: the square window around each sample that holds its rectangle.
    k = int(math.ceil(math.hypot(max(front, -rear), half) / res)) + 1
    offs = np.arange(-k, k + 1)
    col0 = np.floor((px - g.x0_m) / res).astype(np.int64)
    row0 = np.floor((py - g.y0_m) / res).astype(np.int64)
    cols = col0[:, None] + offs[None, :]
    rows = row0[:, None] + offs[None, :]
    dx = (g.x0_m + (cols + 0.5) * res) - px[:, None]  # (S, W): per column
    dy = (g.y0_m + (rows + 0.5) * res) - py[:, None]  # (S, W): per row
    # The cell centre in the sample's frame (x along the heading).
    lx = c[:, None, None] * dx[:, None, :] + s[:, None, None] * dy[:, :, None]
    ly = -s[:, None, None] * dx[:, None, :] + c[:, None, None] * dy[:, :, None]
    inside = (lx >= rear) & (lx <= front) & (np.abs(ly) <= half)
    inside &= ((rows >= 0) & (rows < g.ny))[:, :, None] & ((cols >= 0) & (cols < g.nx))[:, None, :]
    hit, wr, wc = np.nonzero(inside)
    cell = rows[hit, wr] * g.nx + cols[hit, wc]
    table = np.full((g.nx * g.ny, n_paths), _NO_HIT, dtype=np.int16)
    np.minimum.at(table, (cell, path_idx[hit]), sample_idx[hit].astype(np.int16))
    # Cells inside the rectangle at the robot's own pose never block (module docstring).
    cx, cy = g.centres_m[:, 0], g.centres_m[:, 1]
    standing = (cx >= rear) & (cx <= front) & (np.abs(cy) <= half)
    table[standing] = _NO_HIT
    lx0, ly0, lyaw = g.config.lidar_x_m, g.config.lidar_y_m, g.config.lidar_yaw_rad
    end = bundle.points_m[np.arange(n_paths), bundle.n_samples - 1]
    bearings = np.arctan2(end[:, 1] - ly0, end[:, 0] - lx0) - lyaw
    return TightGeometry(bundle, table, (table != _NO_HIT).any(axis=1), bearings)


def _beam(bearing: float, scan: LaserScan) -> float:
    return (bearing - scan.angle_min) / scan.angle_increment


def is_passage(tg: TightGeometry, first: int, last: int, scan: LaserScan | None,
               tight: TightConfig) -> bool:
    """Whether the free paths first..last are a passage the lidar sees through (module
    docstring): blocked paths on both sides of them in the cone, and some beam towards their
    end points reads at least `see_through_m` and `see_beyond_m` more than the nearest return
    beside them in the cone."""
    if scan is None or first == 0 or last == tg.bundle.n_paths - 1:
        return False  # open on a side of the cone: open floor, not a gap between two sides
    n = scan.n_beams
    ends = tg.end_bearings

    def window(a: float, b: float) -> tuple[int, int]:
        lo, hi = sorted((_beam(a, scan), _beam(b, scan)))
        return max(int(math.floor(lo)), 0), min(int(math.ceil(hi)), n - 1)

    i0, i1 = window(float(ends[first]), float(ends[last]))
    c0, c1 = window(float(ends[0]), float(ends[-1]))
    if i0 > i1:
        return False
    r = scan.ranges
    with np.errstate(invalid="ignore"):
        inside = r[i0:i1 + 1]
        through = float(np.max(np.where(inside == np.inf, scan.range_max,
                                        np.where(np.isfinite(inside), inside, 0.0))))
        beside = np.concatenate([r[c0:i0], r[i1 + 1:c1 + 1]])
        returns = beside[np.isfinite(beside) & (beside >= scan.range_min)]
    nearest = float(returns.min()) if returns.size else 0.0
    return through >= max(tight.see_through_m, nearest + tight.see_beyond_m)


def plan_tight(tg: TightGeometry, grid: LocalGrid, tight: TightConfig,
               idle: bool = False) -> LevelResult:
    """The tight level's free paths and its passages or approaches (SPEC 6.1); `idle`: the
    levels see no cluster at all, so an approach need not be flanked (a small room)."""
    b = tg.bundle
    hit = first_hits(tg.first_hit, grid.obstacle_cells[tg.near[grid.obstacle_cells]],
                     b.n_samples)
    free = hit >= b.n_samples
    reach = b.reach_before[np.arange(b.n_paths), hit]
    clusters: list[Cluster] = [
        make_cluster(first, last, b.phis_rad, b.radius_m)
        for first, last in group_free_paths(free, tight.c_sep)
        if is_passage(tg, first, last, grid.scan, tight)
    ]
    if not clusters and grid.scan is not None:
        # An approach: nothing free to its end, but room ahead between two sides.
        clusters = [make_cluster(first, last, b.phis_rad, b.radius_m)
                    for first, last in group_free_paths(reach >= tight.approach_reach_m,
                                                        tight.c_sep)
                    if idle or (first > 0 and last < b.n_paths - 1)]
    return LevelResult(b.radius_m, b.phis_rad, reach, free, tuple(clusters))
