"""2D lidar scans cast on a static occupancy map (SPEC 5 local grid inputs, SPEC 11 UST-20LX).

`walker plan` and the unit tests need the scan a Hokuyo UST-20LX would return at a pose in a
known map, without a physics engine. Each beam walks the grid with the exact cell traversal of
Amanatides and Woo ("A fast voxel traversal algorithm for ray tracing", 1987) and stops at the
boundary of the first occupied cell, so the range equals that of a physics ray against walls
built from the same cells as boxes (up to floating-point rounding where a beam passes exactly
through a cell corner). Unknown cells do not stop a beam. `cast_scan` turns the hit distances
into reported ranges with the beam model the simulated lidar uses (`walker.world.beam_model`,
REP 117):
a beam that leaves the map or meets nothing within range_max returns `+inf`, a hit closer than
range_min (the lidar inside an occupied cell included) returns `-inf`, as `LaserScan` and
`walker.core.scan_validity` define them.

All beams advance together with numpy (a Python loop runs over blocks of traversal steps, never
over beams): each step crosses one grid line of the beam's major axis and checks the one or two
cells it enters. Empty space is skipped with a coarse level of 8 x 8-cell blocks: the exact
traversal starts where a beam enters the first block that holds an occupied cell. A 1081-beam
scan on a 20 m hall at 0.05 m takes about 2 ms.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from walker.core.config import GridConfig, LidarConfig
from walker.core.messages import LaserScan, Pose2D
from walker.errors import InputError
from walker.world.beam_model import reported_ranges
from walker.world.maps import OccupancyMap

# Major-axis steps taken per beam in one vectorised iteration. Larger blocks mean fewer Python
# iterations but more wasted work past each beam's hit.
_BLOCK = 16

# Side of the coarse cells (in fine cells) used to skip empty space: a beam is first traced on
# a grid of S x S blocks marked occupied if any of their cells is, and the exact traversal
# starts where it enters the first such block. 8 (0.4 m at 0.05 m) suits indoor maps.
_COARSE = 8


def lidar_pose_in_map(robot_pose: Pose2D, grid: GridConfig) -> Pose2D:
    """Pose of the lidar in the map frame, from the robot pose and the lidar mount.

    Args:
        robot_pose: robot frame (rotation axis, x forward) in the map frame (m, m, rad).
        grid: holds the mount: `lidar_x_m`, `lidar_y_m` (robot frame, m) and `lidar_yaw_rad`.

    Returns:
        The lidar frame in the map frame; yaw wrapped to [-pi, pi].
    """
    c, s = math.cos(robot_pose.yaw_rad), math.sin(robot_pose.yaw_rad)
    return Pose2D(
        x_m=robot_pose.x_m + c * grid.lidar_x_m - s * grid.lidar_y_m,
        y_m=robot_pose.y_m + s * grid.lidar_x_m + c * grid.lidar_y_m,
        yaw_rad=math.remainder(robot_pose.yaw_rad + grid.lidar_yaw_rad, 2.0 * math.pi),
    )


def _slab(p: float, d: NDArray[np.float64], size: int) -> tuple[NDArray[np.float64],
                                                                  NDArray[np.float64]]:
    """Parameter interval (cells) where p + t d lies in [0, size], per direction component d."""
    lo = np.full(d.shape, -np.inf)
    hi = np.full(d.shape, np.inf)
    moving = d != 0.0
    with np.errstate(divide="ignore"):
        t1 = (0.0 - p) / d[moving]
        t2 = (size - p) / d[moving]
    lo[moving] = np.minimum(t1, t2)
    hi[moving] = np.maximum(t1, t2)
    if not 0.0 <= p <= size:
        # A beam parallel to this axis and outside the strip never enters the map.
        lo[~moving], hi[~moving] = np.inf, -np.inf
    return lo, hi


def _padded(occupied: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Grid with a free border of one cell, flattened, so that the cell a beam enters when it
    leaves the grid can be looked up without a bounds mask."""
    h, w = occupied.shape
    pad = np.zeros((h + 2, w + 2), dtype=bool)
    pad[1:-1, 1:-1] = occupied
    return pad.ravel()


def _coarse(occupied: NDArray[np.bool_], factor: int) -> NDArray[np.bool_]:
    """Blocks of factor x factor cells, True where any cell of the block is occupied."""
    h, w = occupied.shape
    hc, wc = -(-h // factor), -(-w // factor)
    full = np.zeros((hc * factor, wc * factor), dtype=bool)
    full[:h, :w] = occupied
    # OR of strided slices: numpy's any() over a short inner axis is much slower.
    across = full[:, 0::factor].copy()
    for j in range(1, factor):
        across |= full[:, j::factor]
    blocks = across[0::factor].copy()
    for i in range(1, factor):
        blocks |= across[i::factor]
    return blocks


def _march(
    flat: NDArray[np.bool_],
    stride: int,
    u: float,
    v: float,
    dx: NDArray[np.float64],
    dy: NDArray[np.float64],
    t_start: NDArray[np.float64],
    t_end: NDArray[np.float64],
) -> NDArray[np.float64]:
    """First entry into an occupied cell along each beam, in grid units (cell side = 1).

    Beam i is the segment (u, v) + t (dx[i], dy[i]) for t in [t_start[i], t_end[i]], on a grid
    padded by `_padded` (row r, column c at flat index (r + 1) stride + c + 1). The segment must
    lie in the grid, apart from the cell it enters when it leaves.

    Each step crosses one grid line of the beam's major axis (the one with the larger direction
    component). Between two such crossings the minor coordinate moves by at most one cell, so
    a step enters at most two cells: one at the minor-line crossing, if any, then one at the
    major-line crossing. This is the Amanatides-Woo sequence, taken `_BLOCK` steps at a time.

    Returns:
        t of the first occupied cell's boundary (t_start if the beam starts inside one), or
        inf if none is entered before t_end; shape (n,).
    """
    n = dx.size
    out = np.full(n, np.inf)
    live = t_start <= t_end
    if not live.any():
        return out

    t_start = np.where(live, t_start, 0.0)
    # The cell holding the start point: the beam may start inside an occupied cell.
    su = np.floor(u + t_start * dx).astype(np.intp)
    sv = np.floor(v + t_start * dy).astype(np.intp)
    start_hit = live & flat.take((sv + 1) * stride + su + 1, mode="clip")
    out[start_hit] = t_start[start_hit]

    x_major = np.abs(dx) >= np.abs(dy)
    p_maj = np.where(x_major, u, v)
    p_min = np.where(x_major, v, u)
    d_maj = np.where(x_major, dx, dy)
    d_min = np.where(x_major, dy, dx)
    # Flat-index strides of one major and one minor cell.
    a_maj = np.where(x_major, 1, stride).astype(np.intp)
    a_min = np.where(x_major, stride, 1).astype(np.intp)
    s_maj = np.where(d_maj > 0, 1, -1).astype(np.intp)
    c_maj = np.floor(p_maj).astype(np.intp)
    dt = 1.0 / np.abs(d_maj)
    t0 = np.where(d_maj > 0, c_maj + 1 - p_maj, p_maj - c_maj) * dt
    with np.errstate(divide="ignore"):
        inv_d_min = np.where(d_min != 0.0, 1.0 / d_min, 0.0)
    # Major crossing k is at t0 + k dt and enters major index c_maj + s_maj (k + 1); start one
    # crossing early so that rounding cannot skip the cell entered at t_start.
    k0 = np.maximum(np.ceil((t_start - t0) / dt).astype(np.intp) - 1, 0)
    step = s_maj * a_maj
    base = (c_maj + s_maj) * a_maj + a_maj + a_min  # + a_maj + a_min: the padding border

    # Column 0 is the crossing before the block (or the start), which the minor test needs.
    j = np.arange(-1, _BLOCK, dtype=np.float64)
    j_int = np.arange(_BLOCK, dtype=np.intp)
    active = np.flatnonzero(live & ~start_hit)
    while active.size:
        ka = k0[active]
        dta = dt[active][:, None]
        end = t_end[active][:, None]
        t = (t0[active] + ka * dt[active])[:, None] + j * dta
        t[:, 0] = np.maximum(t[:, 0], t_start[active])
        pm = p_min[active][:, None]
        minor = np.floor(pm + t * d_min[active][:, None]).astype(np.intp)
        m_before, m_after = minor[:, :-1], minor[:, 1:]
        t_maj = t[:, 1:]
        sa = step[active][:, None]
        idx = m_after * a_min[active][:, None] + j_int * sa
        idx += (base[active] + ka * step[active])[:, None]

        hit_maj = flat.take(idx, mode="clip") & (t_maj <= end)
        idx -= sa  # same minor index, previous major index: the cell entered at the minor line
        hit_min = flat.take(idx, mode="clip") & (m_after != m_before)
        t_min = np.where(hit_min,
                         (np.maximum(m_before, m_after) - pm) * inv_d_min[active][:, None],
                         np.inf)
        t_min[t_min > end] = np.inf
        t_hit = np.minimum(np.where(hit_maj, t_maj, np.inf).min(axis=1), t_min.min(axis=1))

        found = t_hit < np.inf
        out[active[found]] = t_hit[found]
        k0[active] += _BLOCK
        active = active[~(found | (t[:, -1] >= end[:, 0]))]
    return out


def cast_rays(
    occ_map: OccupancyMap,
    x_m: float,
    y_m: float,
    angles_rad: ArrayLike,
    range_max_m: float,
) -> NDArray[np.float64]:
    """Distance from a point to the first occupied cell along each of several rays.

    Args:
        occ_map: the map.
        x_m, y_m: ray origin in the map frame, metres.
        angles_rad: ray directions in the map frame (rad, counter-clockwise from the map x
            axis), shape (n,).
        range_max_m: rays are followed this far, metres.

    Returns:
        Ranges (m), shape (n,): distance to the boundary of the first occupied cell hit, 0 if
        the origin lies in an occupied cell, `inf` if nothing is hit within range_max_m or
        the ray leaves the map first. The origin may lie outside the map.
    """
    angles = np.atleast_1d(np.asarray(angles_rad, dtype=np.float64))
    if angles.ndim != 1:
        raise InputError(f"ray angles must be a 1-D array, got shape {angles.shape}")
    if not (math.isfinite(x_m) and math.isfinite(y_m)):
        raise InputError(f"ray origin must be finite, got ({x_m}, {y_m})")
    if not np.all(np.isfinite(angles)):
        raise InputError("ray angles must be finite")
    if not range_max_m > 0:
        raise InputError(f"range_max_m must be > 0, got {range_max_m}")
    res = occ_map.resolution_m
    h, w = occ_map.shape

    # Grid units (one cell = 1) in the grid's own axes: t is then a distance in cells.
    u_m, v_m = occ_map.world_to_grid(x_m, y_m)
    u, v = float(u_m) / res, float(v_m) / res
    theta = angles - occ_map.origin.yaw_rad
    dx, dy = np.cos(theta), np.sin(theta)

    tx_lo, tx_hi = _slab(u, dx, w)
    ty_lo, ty_hi = _slab(v, dy, h)
    t_in = np.maximum(np.maximum(tx_lo, ty_lo), 0.0)
    t_end = np.minimum(np.minimum(tx_hi, ty_hi), range_max_m / res)
    t_in = np.where(t_in <= t_end, t_in, np.inf)  # beams that miss the map

    occupied = occ_map.occupied
    s = _COARSE
    coarse = _coarse(occupied, s)
    t_block = _march(_padded(coarse), coarse.shape[1] + 2, u / s, v / s, dx, dy,
                     t_in / s, t_end / s) * s
    # No occupied block on the way means no occupied cell either.
    t_fine = _march(_padded(occupied), w + 2, u, v, dx, dy,
                    np.maximum(t_block, t_in), np.where(t_block < np.inf, t_end, -1.0))
    return t_fine * res


def cast_scan(
    occ_map: OccupancyMap,
    lidar_pose: Pose2D,
    lidar: LidarConfig,
    stamp_s: float = 0.0,
    rng: np.random.Generator | None = None,
) -> LaserScan:
    """The scan a planar lidar at a pose in the map would return.

    Args:
        occ_map: the static map.
        lidar_pose: lidar frame in the map frame (m, m, rad); see `lidar_pose_in_map`.
        lidar: beam geometry, range limits and noise (SPEC 11 UST-20LX defaults).
        stamp_s: time stamp of the scan, seconds.
        rng: noise source for `walker.world.beam_model.reported_ranges` (one draw per beam, so the
            stream does not depend on the scene); None gives exact ranges.

    Returns:
        `LaserScan` with `lidar.n_beams` beams from `lidar.angle_min_rad` in steps of
        `lidar.angle_increment_rad` (lidar frame, counter-clockwise); ranges in metres,
        `inf` for no return, `-inf` for a hit closer than range_min (REP 117).
    """
    beam_angles = lidar.angle_min_rad + lidar.angle_increment_rad * np.arange(lidar.n_beams)
    hits = cast_rays(occ_map, lidar_pose.x_m, lidar_pose.y_m,
                     lidar_pose.yaw_rad + beam_angles, lidar.range_max_m)
    ranges = reported_ranges(hits, lidar, rng)
    return LaserScan(
        stamp_s=stamp_s,
        angle_min=lidar.angle_min_rad,
        angle_increment=lidar.angle_increment_rad,
        range_min=lidar.range_min_m,
        range_max=lidar.range_max_m,
        ranges=ranges,
    )
