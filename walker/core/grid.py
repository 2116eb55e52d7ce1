"""Robot-centric local occupancy grid and the per-cycle path collision test (SPEC 5).

The grid is fixed in the robot frame (x forward, y left, origin on the rear axle), so
everything that depends only on geometry is computed once in `GridGeometry`:

* cell centres, and each cell's range and bearing from the lidar (for free/unseen labels);
* for every level and every path, the first sample that comes within the inflation radius
  (the footprint radius) of each cell: `first_hit[level]`, shape (n_cells, n_paths).

A cycle then only bins the scan's returns into cells and takes, per path, the minimum of
`first_hit` over the occupied cells: inflation and the first collision of all paths in one
gather + min, with no loop over paths or samples.

Cells where a return lands are occupied; the robot's own footprint is free; space not seen is
not an obstacle unless `unknown_is_obstacle`; NaN returns are ignored and inf returns mean
free along the beam. A static map at a known pose can be fused in (its occupied cells are
added to the scan's).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from walker.core.bundle import PathBundle
from walker.core.config import GridConfig
from walker.core.messages import LaserScan, Pose2D

FREE, OCCUPIED, UNSEEN = 0, 1, 2
_NO_HIT = np.iinfo(np.int16).max
SURFACE_NUDGE_M = 1e-3


@dataclass(frozen=True)
class GridGeometry:
    """Precomputed robot-frame geometry of the local grid and its bundles.

    Attributes:
        config: the grid configuration.
        bundles: one PathBundle per level, in configuration order.
        x0_m, y0_m: robot-frame coordinates of the lower-left corner of cell (0, 0).
        nx, ny: number of columns (along x) and rows (along y).
        centres_m: cell centres, shape (ny * nx, 2), row-major (index = row * nx + col).
        in_footprint: cells inside the footprint circle (always free), shape (ny * nx,).
        centre_dist_m: distance of each cell centre from the rotation axis, shape (ny * nx,).
        near_paths: cells within the inflation radius of some path sample, shape (ny * nx,);
            only these can block a path, so the collision test gathers only their rows.
        first_hit: per level, int16 (ny * nx, n_paths): index of the first sample of each path
            within the footprint radius of the cell, or int16 max if none.
    """

    config: GridConfig
    bundles: tuple[PathBundle, ...]
    x0_m: float
    y0_m: float
    nx: int
    ny: int
    centres_m: NDArray[np.float64] = field(repr=False)
    in_footprint: NDArray[np.bool_] = field(repr=False)
    centre_dist_m: NDArray[np.float64] = field(repr=False)
    near_paths: NDArray[np.bool_] = field(repr=False)
    first_hit: tuple[NDArray[np.int16], ...] = field(repr=False)

    @property
    def resolution_m(self) -> float:
        return self.config.resolution_m

    def cell_index(
        self, points_m: NDArray[np.float64]
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Flat cell index of robot-frame points (n, 2) and whether each lies in the grid."""
        res = self.config.resolution_m
        col = np.floor((points_m[:, 0] - self.x0_m) / res).astype(np.int64)
        row = np.floor((points_m[:, 1] - self.y0_m) / res).astype(np.int64)
        inside = (col >= 0) & (col < self.nx) & (row >= 0) & (row < self.ny)
        return row * self.nx + col, inside


def make_geometry(config: GridConfig, bundles: tuple[PathBundle, ...]) -> GridGeometry:
    """Lay out the grid to cover every bundle plus the inflation radius, and precompute hits."""
    res = config.resolution_m
    r_f = config.footprint_radius_m
    reach = max(float(np.abs(b.points_m).max()) for b in bundles) + r_f + res
    x0 = -max(config.rear_extent_m, r_f + res)
    nx = int(math.ceil((reach - x0) / res))
    ny = int(math.ceil(2 * reach / res))
    y0 = -ny * res / 2.0
    cols, rows = np.meshgrid(np.arange(nx), np.arange(ny))
    centres = np.stack(
        [x0 + (cols.ravel() + 0.5) * res, y0 + (rows.ravel() + 0.5) * res], axis=1
    )
    centre_dist = np.hypot(centres[:, 0], centres[:, 1])
    in_footprint = centre_dist <= r_f
    cell_tree = cKDTree(centres)
    first_hit = []
    for bundle in bundles:
        first_hit.append(_first_hit_table(cell_tree, bundle, r_f))
    return GridGeometry(
        config=config,
        bundles=tuple(bundles),
        x0_m=x0,
        y0_m=y0,
        nx=nx,
        ny=ny,
        centres_m=centres,
        in_footprint=in_footprint,
        centre_dist_m=centre_dist,
        near_paths=np.logical_or.reduce([(t != _NO_HIT).any(axis=1) for t in first_hit]),
        first_hit=tuple(first_hit),
    )


def _first_hit_table(cell_tree: cKDTree, bundle: PathBundle, radius_m: float) -> NDArray[np.int16]:
    """For each cell and path of a bundle, the first sample within `radius_m` of the cell."""
    n_paths, n_max = bundle.arclength_m.shape
    real = np.arange(n_max)[None, :] < bundle.n_samples[:, None]
    path_idx, sample_idx = np.nonzero(real)
    sample_tree = cKDTree(bundle.points_m[path_idx, sample_idx])
    pairs = cell_tree.sparse_distance_matrix(sample_tree, radius_m + 1e-9, output_type="ndarray")
    table = np.full((cell_tree.n, n_paths), _NO_HIT, dtype=np.int16)
    # Keep, for every (cell, path), the smallest sample index: the path's first hit.
    np.minimum.at(table, (pairs["i"], path_idx[pairs["j"]]),
                  sample_idx[pairs["j"]].astype(np.int16))
    return table


@dataclass(frozen=True, eq=False)
class LocalGrid:
    """One cycle's local grid.

    Attributes:
        geometry: the precomputed geometry.
        obstacle_cells: flat indices of the cells that block paths (occupied, plus unseen when
            `unknown_is_obstacle`, minus the footprint), unique.
        scan: the scan it was built from (None for a map-only grid).
        labels_cache: lazily computed FREE/OCCUPIED/UNSEEN labels (see `labels`).
    """

    geometry: GridGeometry
    obstacle_cells: NDArray[np.int64]
    scan: LaserScan | None = field(default=None, repr=False)
    occupied_cells: NDArray[np.int64] | None = field(default=None, repr=False)

    def labels(self) -> NDArray[np.int8]:
        """FREE / OCCUPIED / UNSEEN per cell, shape (ny, nx) (row = y). Computed on demand."""
        g = self.geometry
        labels = np.full(g.nx * g.ny, UNSEEN, dtype=np.int8)
        if self.scan is not None:
            labels[_seen_free(g, self.scan)] = FREE
        labels[g.in_footprint] = FREE
        occupied = self.occupied_cells if self.occupied_cells is not None else self.obstacle_cells
        labels[occupied] = OCCUPIED
        return labels.reshape(g.ny, g.nx)

    @functools.cached_property
    def blocking_cells(self) -> NDArray[np.int64]:
        """The obstacle cells near enough to some path to block it."""
        return self.obstacle_cells[self.geometry.near_paths[self.obstacle_cells]]

    def obstacle_distance_m(self) -> float:
        """Distance (m) from the rotation axis to the nearest obstacle cell centre (inf if none)."""
        if self.obstacle_cells.size == 0:
            return math.inf
        return float(self.geometry.centre_dist_m[self.obstacle_cells].min())


def _lidar_in_robot(config: GridConfig) -> tuple[float, float, float]:
    return config.lidar_x_m, config.lidar_y_m, config.lidar_yaw_rad


def returns_mask(scan: LaserScan) -> NDArray[np.bool_]:
    """Beams that are returns (REP 117): finite, at least range_min and below range_max.

    A reading at range_max means no return, as +inf does; below range_min (or -inf) the object
    is too close to measure, and NaN is invalid: none of these is a point on an obstacle.
    """
    r = scan.ranges
    with np.errstate(invalid="ignore"):
        return np.isfinite(r) & (r >= scan.range_min) & (r < scan.range_max)


def scan_endpoints(scan: LaserScan, config: GridConfig) -> NDArray[np.float64]:
    """Robot-frame points (n, 2) of the scan's returns (`returns_mask`)."""
    return scan_endpoints_of(scan, config, returns_mask(scan), nudge_m=SURFACE_NUDGE_M)


def scan_endpoints_of(scan: LaserScan, config: GridConfig, beams: NDArray[np.bool_],
                      nudge_m: float = 0.0) -> NDArray[np.float64]:
    """Robot-frame points (n, 2) of the chosen beams' ranges, pushed `nudge_m` along the beam.

    The grid nudges by SURFACE_NUDGE_M: a return lies on the obstacle's surface, i.e. on a cell
    boundary for walls aligned with the grid; 1 mm further along the beam it is inside the cell
    it hit, whichever side. The shield takes the exact points.
    """
    lx, ly, lyaw = _lidar_in_robot(config)
    cos_a, sin_a = beam_directions(scan.angle_min + lyaw, scan.angle_increment, scan.n_beams)
    rv = scan.ranges[beams] + nudge_m
    return np.stack([lx + rv * cos_a[beams], ly + rv * sin_a[beams]], axis=1)


@functools.lru_cache(maxsize=16)
def beam_directions(
    angle_min: float, increment: float, n: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unit vectors of a scan geometry; a lidar keeps one geometry, so this is computed once."""
    ang = angle_min + increment * np.arange(n)
    cos_a, sin_a = np.cos(ang), np.sin(ang)
    cos_a.setflags(write=False)
    sin_a.setflags(write=False)
    return cos_a, sin_a


def _seen_free(g: GridGeometry, scan: LaserScan) -> NDArray[np.bool_]:
    """Cells the scan saw as free: in the field of view and nearer than the beam's return."""
    lx, ly, lyaw = _lidar_in_robot(g.config)
    dx = g.centres_m[:, 0] - lx
    dy = g.centres_m[:, 1] - ly
    rng = np.hypot(dx, dy)
    bearing = np.arctan2(dy, dx) - lyaw
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    beam = np.rint((bearing - scan.angle_min) / scan.angle_increment).astype(np.int64)
    in_fov = (beam >= 0) & (beam < scan.n_beams)
    ranges = scan.ranges[np.clip(beam, 0, scan.n_beams - 1)]
    # +inf: free up to range_max; -inf (too close) and NaN tell nothing (REP 117).
    reach = np.where(ranges == np.inf, scan.range_max, ranges)
    reach = np.where(reach < scan.range_min, 0.0, reach)
    with np.errstate(invalid="ignore"):
        return in_fov & (rng < reach - g.config.resolution_m)


def build_grid(
    g: GridGeometry,
    scan: LaserScan | None,
    static_map_points_m: NDArray[np.float64] | None = None,
    scan_points_m: NDArray[np.float64] | None = None,
) -> LocalGrid:
    """Build the cycle's local grid from a scan and, optionally, static-map obstacles.

    Args:
        g: precomputed geometry.
        scan: the latest scan (None: map only).
        static_map_points_m: robot-frame centres (n, 2) of static-map occupied cells, already
            transformed by the known pose (see `map_points_in_robot`).
        scan_points_m: the scan's return points if already computed (`scan_endpoints`).
    """
    parts = []
    if scan_points_m is not None:
        parts.append(scan_points_m)
    elif scan is not None:
        parts.append(scan_endpoints(scan, g.config))
    if static_map_points_m is not None and static_map_points_m.size:
        parts.append(static_map_points_m)
    if parts:
        idx, inside = g.cell_index(np.concatenate(parts) if len(parts) > 1 else parts[0])
        # A mask over the cells dedups faster than sorting the ~1000 returns.
        mask = np.zeros(g.nx * g.ny, dtype=bool)
        mask[idx[inside]] = True
        occupied = np.flatnonzero(mask)
    else:
        occupied = np.empty(0, dtype=np.int64)
    occupied = occupied[~g.in_footprint[occupied]]
    obstacles = occupied
    if g.config.unknown_is_obstacle:
        seen = _seen_free(g, scan) if scan is not None else np.zeros(g.nx * g.ny, dtype=bool)
        unseen = np.flatnonzero(~seen & ~g.in_footprint)
        obstacles = np.union1d(occupied, unseen)
    return LocalGrid(geometry=g, obstacle_cells=obstacles, scan=scan, occupied_cells=occupied)


def first_collisions(grid: LocalGrid, level: int) -> NDArray[np.int64]:
    """Index of the first colliding sample of every path of a level (n_samples if free)."""
    g = grid.geometry
    return first_hits(g.first_hit[level], grid.blocking_cells, g.bundles[level].n_samples)


def first_hits(table: NDArray[np.int16], cells: NDArray[np.int64],
               n_samples: NDArray[np.int64]) -> NDArray[np.int64]:
    """Per path, the first sample any of `cells` blocks in a first-hit table (n_samples if
    none): the per-cycle gather-and-min of every level, the tight one included."""
    if cells.size == 0:
        return n_samples.copy()
    return np.minimum(table[cells].min(axis=0).astype(np.int64), n_samples)


def map_points_in_robot(
    map_points_m: NDArray[np.float64], robot_pose: Pose2D
) -> NDArray[np.float64]:
    """Transform map-frame points (n, 2) into the robot frame of a robot at `robot_pose`."""
    c, s = math.cos(robot_pose.yaw_rad), math.sin(robot_pose.yaw_rad)
    d = map_points_m - np.array([robot_pose.x_m, robot_pose.y_m])
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
