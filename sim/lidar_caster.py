"""Exact lidar ray casting against a world's static box walls, without PyBullet (SPEC 11, 14).

The simulated UST-20LX (`walker.sim.sensors.PlanarLidar`) needs, per scan, the distance along
each of 1081 rays to the first wall. PyBullet's `rayTestBatch` does it in about 1.6 ms on a
shipped map (plus one Python tuple per ray) and in 19 ms on a 100 m x 100 m map, since its cost
grows with the triangles its BVH visits. `WallCaster` gives the same distances from the walls'
geometry, with numpy, at a cost set by what lies within range of the lidar, not by the map.

Geometry. `walker.sim.world.SimWorld` builds its walls as boxes: the merged wall rectangles
(`merge_rectangles`) of the occupancy map, axis-aligned in the map's frame, from the floor
(z = 0) to `wall_height_m`. A ray is a 3-D half-line from the lidar origin (the lidar frame may
be tilted, so a ray climbs or sinks); it hits

- a vertical face (x = c or y = c in the wall frame) where its horizontal track crosses the face
  while its height lies within the wall's; and
- a top or bottom face (z = height or z = 0) where it crosses that plane above a wall's
  footprint.

Every face of every rectangle counts, internal ones included, so the first crossing is the
first triangle the wall mesh (`wall_shape="mesh"`) would report, even for a lidar inside a wall
(the mesh then reports the face it leaves through, not 0). Bullet accepts a triangle hit a
little outside the triangle (`btTriangleRaycastCallback`'s edge tolerance: 1e-4 of the
triangle's other side), so faces are widened by `BULLET_EDGE_TOLERANCE` of their own extent;
that keeps beams that graze a wall corner on the same side of it as Bullet.

Speed. Faces become axis-aligned segments, cut at the lines of a uniform grid of `bucket_m`
buckets and sorted by bucket, once per world. Per scan:

1. the segments in the buckets within range of the lidar are gathered (a few array slices);
2. each segment's angular interval seen from the lidar selects, by binary search on the beams'
   (monotonic) azimuths, the beams whose track crosses it;
3. every (segment, beam) candidate gets its exact crossing distance, vectorised, and each beam
   keeps its nearest valid one (`numpy.minimum.at`);
4. beams that climb or sink through a wall's top or bottom plane within range are checked
   against the wall footprints (the same bucket grid).

Beams are first cast against the segments near the lidar (`near_m`); only beams without a hit
there are cast against the rest of the range, so far walls hidden behind near ones cost little.

Bodies. `WallCaster.bodies` are the bodies the caster accounts for: walls it models, and the
floor and friction patches, which lidar rays never hit (`RAY_MASK_WALLS`). The lidar falls back
to `rayTestBatch` whenever the physics client holds any other body (see `PlanarLidar`). Moving
obstacles (boxes, cylinders) would be added as further segment and circle sets cast the same
way each scan; there are none today.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, NDArray

from walker.core.messages import Pose2D
from walker.errors import ConfigError
from walker.sim.world import PATCH_RAISE_M

if TYPE_CHECKING:
    from walker.sim.world import SimWorld

BULLET_EDGE_TOLERANCE = 1e-4
"""Relative widening of each face: Bullet's triangle ray test accepts points up to this
fraction of the triangle's other side outside an edge (`btTriangleRaycastCallback`)."""

BUCKET_M = 4.0
"""Side of the buckets that segments are sorted into, m."""

NEAR_M = 6.0
"""Reach of the first pass, m: most indoor beams end within a room's width."""

_ANGLE_SLACK = 1e-9  # rad: beams this close to a segment's angular interval are tested exactly
_GEOM_TOLERANCE = 1e-9  # m: recognising boxes among PyBullet's bodies


@dataclass(frozen=True)
class _Segments:
    """Axis-aligned wall faces cut at bucket lines, sorted by bucket.

    `rows[k]` = (x0, y0, x1, y1, axis, c, lo, hi): end points, axis 0 for a face x = c spanning
    y in [lo, hi], axis 1 for y = c spanning x; `starts[b]:starts[b + 1]` are bucket b's rows.
    """

    rows: NDArray[np.float64]
    starts: NDArray[np.intp]


class WallCaster:
    """First-hit distances of rays against static boxes that share a frame and a height range.

    Args:
        boxes_m: (n, 4) rectangles (x_min, y_min, x_max, y_max) in the wall frame, m.
        frame: the wall frame in the world (x, y of its origin, m; yaw about z, rad).
        z_range_m: (bottom, top) of every box, world z, m.
        bodies: PyBullet body ids the caster accounts for (module docstring).
        edge_tolerance: relative widening of each face (`BULLET_EDGE_TOLERANCE`).
        bucket_m: bucket side, m.
        near_m: reach of the first pass, m (0 or less: a single pass).

    Raises:
        ConfigError: on empty or inverted boxes, a bad height range or non-positive bucket.
    """

    def __init__(self, boxes_m: ArrayLike, frame: Pose2D, z_range_m: tuple[float, float], *,
                 bodies: Iterable[int] = (), edge_tolerance: float = BULLET_EDGE_TOLERANCE,
                 bucket_m: float = BUCKET_M, near_m: float = NEAR_M) -> None:
        boxes = np.array(boxes_m, dtype=np.float64).reshape(-1, 4)
        if not np.all(np.isfinite(boxes)):
            raise ConfigError("wall boxes must be finite")
        if np.any(boxes[:, 2] <= boxes[:, 0]) or np.any(boxes[:, 3] <= boxes[:, 1]):
            raise ConfigError("wall boxes need x_min < x_max and y_min < y_max")
        z0, z1 = (float(z) for z in z_range_m)
        if not (math.isfinite(z0) and math.isfinite(z1) and z0 < z1):
            raise ConfigError(f"wall z range must be finite with bottom < top, got {z_range_m}")
        if not (math.isfinite(bucket_m) and bucket_m > 0):
            raise ConfigError(f"bucket_m must be > 0, got {bucket_m!r}")
        if not (math.isfinite(edge_tolerance) and edge_tolerance >= 0):
            raise ConfigError(f"edge_tolerance must be >= 0, got {edge_tolerance!r}")
        self.boxes_m = boxes
        self.frame = frame
        self.z_range_m = (z0, z1)
        self.bodies = frozenset(int(b) for b in bodies)
        self.near_m = float(near_m)
        self._cos, self._sin = math.cos(frame.yaw_rad), math.sin(frame.yaw_rad)
        dz = edge_tolerance * (z1 - z0)
        self._z_lo, self._z_hi = z0 - dz, z1 + dz
        size = boxes[:, 2:] - boxes[:, :2]
        grow = edge_tolerance * np.concatenate([-size, size], axis=1)
        self._footprints = boxes + grow  # the top and bottom faces, widened
        self._bucket = float(bucket_m)
        if len(boxes):
            lo = self._footprints[:, :2].min(axis=0) - bucket_m
            hi = self._footprints[:, 2:].max(axis=0) + bucket_m
        else:
            lo, hi = np.zeros(2), np.full(2, bucket_m)
        self._grid_lo = lo
        self._nb = np.maximum(np.ceil((hi - lo) / bucket_m).astype(np.intp), 1)  # (nx, ny)
        self._segments = self._build_segments(boxes, self._footprints)
        self._boxes_csr = self._build_box_buckets(self._footprints)

    # -- construction --------------------------------------------------------------------

    @classmethod
    def from_world(cls, world: SimWorld, **kwargs: float) -> WallCaster:
        """The walls of a `SimWorld`, exactly as its mesh or boxes place them.

        Args:
            world: the world (its merged rectangles, map resolution and origin, wall height).
            **kwargs: `edge_tolerance`, `bucket_m`, `near_m`.
        """
        res = world.occ_map.resolution_m
        r = np.asarray(world.rectangles, dtype=np.float64).reshape(-1, 4)
        # The same arithmetic as `walker.sim.world._box_mesh`: corner + size.
        x0, y0 = r[:, 1] * res, r[:, 0] * res
        boxes = np.stack([x0, y0, x0 + r[:, 3] * res, y0 + r[:, 2] * res], axis=1)
        bodies = {world.floor_id, *world.wall_ids, *world.patch_ids}
        return cls(boxes, world.occ_map.origin, (0.0, world.wall_height_m), bodies=bodies,
                   **kwargs)  # type: ignore[arg-type]

    @classmethod
    def from_client(cls, client_id: int, ignore: Iterable[int] = (),
                    **kwargs: float) -> WallCaster | None:
        """Recognise the static scene `SimWorld` builds in a PyBullet client.

        Accepted: the floor plane; static boxes lying flat at or below the floor's patch level
        (friction patches, which rays pass); and the walls: static boxes standing on the
        floor, or one static triangle mesh of closed boxes (`wall_shape` "boxes" or "mesh"),
        all turned by one yaw and of one height.

        Args:
            client_id: PyBullet client.
            ignore: bodies to leave out (the robot carrying the lidar: rays never hit it).
            **kwargs: `edge_tolerance`, `bucket_m`, `near_m`.

        Returns:
            The caster, or None if some body is none of the above (the caller then needs
            PyBullet's own ray test).
        """
        skip = set(ignore)
        bodies: set[int] = set()
        boxes: list[tuple[float, float, float, float, float, float, float]] = []
        for i in range(p.getNumBodies(physicsClientId=client_id)):
            body = p.getBodyUniqueId(i, physicsClientId=client_id)
            if body in skip:
                continue
            found = _static_shape(client_id, body)
            if found is None:
                return None
            if found != "floor":
                boxes.extend(found)
            bodies.add(body)
        return cls._from_world_boxes(boxes, bodies, **kwargs)

    @classmethod
    def _from_world_boxes(cls, boxes: list[tuple[float, float, float, float, float, float, float]],
                          bodies: set[int], **kwargs: float) -> WallCaster | None:
        """From (cx, cy, hx, hy, yaw, z_min, z_max) world boxes sharing yaw and heights."""
        if not boxes:
            return cls(np.empty((0, 4)), Pose2D(0.0, 0.0, 0.0), (0.0, 1.0), bodies=bodies,
                       **kwargs)  # type: ignore[arg-type]
        b = np.asarray(boxes, dtype=np.float64)
        yaw = float(b[0, 4])
        turn = np.remainder(b[:, 4] - yaw + math.pi / 4, math.pi / 2) - math.pi / 4
        if np.any(np.abs(turn) > 1e-9) or np.ptp(b[:, 5]) > _GEOM_TOLERANCE \
                or np.ptp(b[:, 6]) > _GEOM_TOLERANCE:
            return None
        # A box turned by a quarter turn relative to the first swaps its extents.
        quarter = np.remainder(np.round((b[:, 4] - yaw) / (math.pi / 2)), 2).astype(bool)
        hx = np.where(quarter, b[:, 3], b[:, 2])
        hy = np.where(quarter, b[:, 2], b[:, 3])
        c, s = math.cos(yaw), math.sin(yaw)
        u = c * b[:, 0] + s * b[:, 1]
        v = -s * b[:, 0] + c * b[:, 1]
        rects = np.stack([u - hx, v - hy, u + hx, v + hy], axis=1)
        return cls(rects, Pose2D(0.0, 0.0, yaw), (float(b[0, 5]), float(b[0, 6])),
                   bodies=bodies, **kwargs)  # type: ignore[arg-type]

    def _build_segments(self, boxes: NDArray[np.float64],
                        grown: NDArray[np.float64]) -> _Segments:
        b, (nx, ny) = self._bucket, self._nb
        gx, gy = self._grid_lo
        # Faces: x = x_min and x = x_max span y (axis 0); y = y_min and y = y_max span x.
        c = np.concatenate([boxes[:, 0], boxes[:, 2], boxes[:, 1], boxes[:, 3]])
        lo = np.concatenate([grown[:, 1], grown[:, 1], grown[:, 0], grown[:, 0]])
        hi = np.concatenate([grown[:, 3], grown[:, 3], grown[:, 2], grown[:, 2]])
        axis = np.repeat([0, 0, 1, 1], len(boxes))
        # Cut each face at the bucket lines it crosses (both halves share the cut point).
        g_along = np.where(axis == 0, gy, gx)
        g_across = np.where(axis == 0, gx, gy)
        k_lo = np.floor((lo - g_along) / b).astype(np.intp)
        k_hi = np.floor((hi - g_along) / b).astype(np.intp)
        counts = k_hi - k_lo + 1
        rep = np.repeat(np.arange(len(c)), counts)
        k = k_lo[rep] + _ramp(counts)
        piece_lo = np.maximum(lo[rep], g_along[rep] + k * b)
        piece_hi = np.minimum(hi[rep], g_along[rep] + (k + 1) * b)
        k_across = np.floor((c[rep] - g_across[rep]) / b).astype(np.intp)
        ax = axis[rep]
        bx = np.clip(np.where(ax == 0, k_across, k), 0, nx - 1)
        by = np.clip(np.where(ax == 0, k, k_across), 0, ny - 1)
        bucket = by * nx + bx
        cc = c[rep]
        x0 = np.where(ax == 0, cc, piece_lo)
        y0 = np.where(ax == 0, piece_lo, cc)
        x1 = np.where(ax == 0, cc, piece_hi)
        y1 = np.where(ax == 0, piece_hi, cc)
        rows = np.stack([x0, y0, x1, y1, ax.astype(np.float64), cc, piece_lo, piece_hi], axis=1)
        order = np.argsort(bucket, kind="stable")
        starts = np.searchsorted(bucket[order], np.arange(nx * ny + 1))
        return _Segments(np.ascontiguousarray(rows[order]), starts.astype(np.intp))

    def _build_box_buckets(self, grown: NDArray[np.float64]) -> _Segments:
        """Footprints listed in every bucket they overlap (rows: x0, y0, x1, y1)."""
        b, (nx, ny) = self._bucket, self._nb
        k0 = np.floor((grown[:, :2] - self._grid_lo) / b).astype(np.intp)
        k1 = np.floor((grown[:, 2:] - self._grid_lo) / b).astype(np.intp)
        span = k1 - k0 + 1
        counts = span[:, 0] * span[:, 1]
        rep = np.repeat(np.arange(len(grown)), counts)
        j = _ramp(counts)
        bx = np.clip(k0[rep, 0] + j % span[rep, 0], 0, nx - 1)
        by = np.clip(k0[rep, 1] + j // span[rep, 0], 0, ny - 1)
        bucket = by * nx + bx
        order = np.argsort(bucket, kind="stable")
        starts = np.searchsorted(bucket[order], np.arange(nx * ny + 1))
        return _Segments(np.ascontiguousarray(grown[rep[order]]), starts.astype(np.intp))

    # -- casting -------------------------------------------------------------------------

    def cast(self, origin: NDArray[np.float64], directions: NDArray[np.float64],
             range_m: float) -> NDArray[np.float64] | None:
        """Distance along each ray to its first wall face.

        Args:
            origin: ray origin, world frame, m, shape (3,).
            directions: unit ray directions, world frame, shape (n, 3), ordered so that their
                horizontal azimuths increase (a lidar fan, tilted by less than a right angle).
            range_m: rays end here, m (a face exactly at the end is not hit, as in Bullet).

        Returns:
            Distances, m, shape (n,): `inf` where a ray hits nothing within range; or None if
            the rays are not a fan this caster handles (a ray pointing straight up or down,
            or azimuths not increasing; the caller should use PyBullet then).
        """
        d = np.asarray(directions, dtype=np.float64)
        n = len(d)
        c, s = self._cos, self._sin
        ex, ey = origin[0] - self.frame.x_m, origin[1] - self.frame.y_m
        ox, oy, oz = c * ex + s * ey, -s * ex + c * ey, float(origin[2])
        hx = c * d[:, 0] + s * d[:, 1]
        hy = -s * d[:, 0] + c * d[:, 1]
        hz = d[:, 2]
        # Azimuths relative to the middle beam, so that a fan under 360 degrees needs no wrap.
        m = n // 2
        norm = math.hypot(hx[m], hy[m])
        if n == 0 or norm < 1e-9 or float(np.min(hx * hx + hy * hy)) < 1e-18:
            return None if n else np.empty(0)
        rc, rs = hx[m] / norm, hy[m] / norm
        az = np.arctan2(rc * hy - rs * hx, rc * hx + rs * hy)
        if n > 1 and not bool(np.all(az[1:] > az[:-1])):
            return None

        # Where each ray's height lies within the (widened) face heights: t in (t_in, t_out).
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (self._z_lo - oz) / hz
            tb = (self._z_hi - oz) / hz
        flat = hz == 0.0
        inside_z = self._z_lo <= oz <= self._z_hi
        t_in = np.where(flat, 0.0 if inside_z else np.inf, np.maximum(np.minimum(ta, tb), 0.0))
        t_out = np.where(flat, range_m if inside_z else -np.inf,
                         np.minimum(np.maximum(ta, tb), range_m))
        h = np.concatenate([hx, hy])
        best = np.full(n, np.inf)
        beams = np.arange(n)
        frame = (ox, oy, rc, rs)
        if 0.0 < self.near_m < range_m:
            self._cast_pass(frame, self.near_m, beams, az, h, t_in, t_out, best)
            # Any face within near_m of the origin was in the first pass: a beam whose hit
            # is that close (horizontally) has its final answer.
            reach = best * np.sqrt(hx * hx + hy * hy)
            beams = np.flatnonzero(~(reach <= self.near_m))
        if beams.size:
            self._cast_pass(frame, range_m, beams, az[beams], h, t_in, t_out, best)
        self._cast_planes(ox, oy, oz, hx, hy, hz, range_m, best)
        return best

    def _window(self, ox: float, oy: float, reach: float) -> NDArray[np.float64]:
        """Segment rows in the buckets that hold any point within `reach` of (ox, oy)."""
        seg, b, (nx, ny) = self._segments, self._bucket, self._nb
        gx, gy = self._grid_lo
        # One bucket of margin: a face on a bucket line may be filed in either neighbour.
        bx0 = max(int(math.floor((ox - reach - gx) / b)) - 1, 0)
        bx1 = min(int(math.floor((ox + reach - gx) / b)) + 1, nx - 1)
        by0 = max(int(math.floor((oy - reach - gy) / b)) - 1, 0)
        by1 = min(int(math.floor((oy + reach - gy) / b)) + 1, ny - 1)
        if bx0 > bx1 or by0 > by1:
            return seg.rows[:0]
        st = seg.starts
        if bx0 == 0 and bx1 == nx - 1:  # whole rows: one slice
            return seg.rows[st[by0 * nx]:st[by1 * nx + nx]]
        return np.concatenate([seg.rows[st[r * nx + bx0]:st[r * nx + bx1 + 1]]
                               for r in range(by0, by1 + 1)])

    def _cast_pass(self, frame: tuple[float, float, float, float], reach: float,
                   beams: NDArray[np.intp], az: NDArray[np.float64], h: NDArray[np.float64],
                   t_in: NDArray[np.float64], t_out: NDArray[np.float64],
                   best: NDArray[np.float64]) -> None:
        """Lower `best` for `beams` (azimuths `az`) by their crossings of nearby faces."""
        ox, oy, rc, rs = frame
        rows = self._window(ox, oy, reach)
        if not len(rows):
            return
        n = len(best)
        vx0, vy0 = rows[:, 0] - ox, rows[:, 1] - oy
        vx1, vy1 = rows[:, 2] - ox, rows[:, 3] - oy
        a0 = np.arctan2(rc * vy0 - rs * vx0, rc * vx0 + rs * vy0)
        a1 = np.arctan2(rc * vy1 - rs * vx1, rc * vx1 + rs * vy1)
        span = a1 - a0
        span = np.where(span > math.pi, span - 2 * math.pi,
                        np.where(span < -math.pi, span + 2 * math.pi, span))
        start = np.where(span >= 0.0, a0, a1) - _ANGLE_SLACK
        end = start + np.abs(span) + 2 * _ANGLE_SLACK
        lo = np.searchsorted(az, start, "left")
        hi = np.searchsorted(az, end, "right")
        # An interval past +pi continues from -pi.
        wrap_hi = np.searchsorted(az, end - 2 * math.pi, "right")
        counts = np.concatenate([hi - lo, wrap_hi])
        first = np.concatenate([lo, np.zeros_like(wrap_hi)])
        total = int(counts.sum())
        if total == 0:
            return
        seg = np.repeat(np.tile(np.arange(len(rows)), 2), counts)
        beam = beams[np.repeat(first, counts) + _ramp(counts)]

        axis = rows[:, 4].astype(np.intp)
        shift = rows[:, 5] - np.where(axis == 0, ox, oy)  # face line relative to the origin
        along = np.where(axis == 0, oy, ox)  # origin coordinate along the face
        ax = axis[seg]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = shift[seg] / h[beam + ax * n]
        q = along[seg] + t * h[beam + (1 - ax) * n]
        ok = (t > t_in[beam]) & (t < t_out[beam]) & (q >= rows[seg, 6]) & (q <= rows[seg, 7])
        np.minimum.at(best, beam[ok], t[ok])

    def _cast_planes(self, ox: float, oy: float, oz: float, hx: NDArray[np.float64],
                     hy: NDArray[np.float64], hz: NDArray[np.float64], range_m: float,
                     best: NDArray[np.float64]) -> None:
        """Lower `best` where a ray crosses a wall's top or bottom face before its hit."""
        z0, z1 = self.z_range_m
        for plane in (z0, z1):
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (plane - oz) / hz
            cand = np.flatnonzero((t > 0.0) & (t < np.minimum(best, range_m)))
            if not cand.size:
                continue
            tc = t[cand]
            inside = self._in_footprint(ox + tc * hx[cand], oy + tc * hy[cand])
            best[cand[inside]] = tc[inside]

    def _in_footprint(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether wall-frame points lie on a (widened) wall footprint."""
        csr, b, (nx, ny) = self._boxes_csr, self._bucket, self._nb
        kx = np.floor((x - self._grid_lo[0]) / b).astype(np.intp)
        ky = np.floor((y - self._grid_lo[1]) / b).astype(np.intp)
        inside = np.zeros(len(x), dtype=bool)
        ok = (kx >= 0) & (kx < nx) & (ky >= 0) & (ky < ny)
        pts = np.flatnonzero(ok)
        bucket = ky[pts] * nx + kx[pts]
        counts = csr.starts[bucket + 1] - csr.starts[bucket]
        pt = np.repeat(pts, counts)
        row = np.repeat(csr.starts[bucket], counts) + _ramp(counts)
        r = csr.rows[row]
        hit = (x[pt] >= r[:, 0]) & (x[pt] <= r[:, 2]) & (y[pt] >= r[:, 1]) & (y[pt] <= r[:, 3])
        inside[pt[hit]] = True
        return inside


def _ramp(counts: NDArray[np.intp]) -> NDArray[np.intp]:
    """0, 1, ..., counts[i] - 1 for each i, concatenated."""
    total = int(counts.sum())
    ends = np.cumsum(counts)
    return np.arange(total, dtype=np.intp) - np.repeat(ends - counts, counts)


def _static_shape(client_id: int, body: int):  # type: ignore[no-untyped-def]
    """'floor', a list of wall boxes (cx, cy, hx, hy, yaw, z_min, z_max), or None (unknown)."""
    cid = client_id
    if p.getNumJoints(body, physicsClientId=cid) != 0:
        return None
    if p.getDynamicsInfo(body, -1, physicsClientId=cid)[0] != 0.0:
        return None  # it can move
    shapes = p.getCollisionShapeData(body, -1, physicsClientId=cid)
    if len(shapes) != 1:
        return None
    geom, dims, local_pos, local_orn = shapes[0][2], shapes[0][3], shapes[0][5], shapes[0][6]
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    pos, orn = p.multiplyTransforms(pos, orn, local_pos, local_orn)
    roll, pitch, yaw = p.getEulerFromQuaternion(orn)
    if abs(roll) > 1e-9 or abs(pitch) > 1e-9:
        return None
    if geom == p.GEOM_PLANE:
        return "floor" if abs(pos[2]) <= _GEOM_TOLERANCE else None
    if geom == p.GEOM_BOX:
        hx, hy, hz = (0.5 * float(v) for v in dims)
        bottom, top = pos[2] - hz, pos[2] + hz
        if top <= PATCH_RAISE_M + _GEOM_TOLERANCE:
            return "floor"  # a friction patch: part of the floor for the rays
        if abs(bottom) > _GEOM_TOLERANCE:
            return None
        return [(pos[0], pos[1], hx, hy, yaw, 0.0, top)]
    if geom == p.GEOM_MESH:
        return _mesh_boxes(cid, body, pos, yaw)
    return None


def _mesh_boxes(cid: int, body: int, pos, yaw: float):  # type: ignore[no-untyped-def]
    """The closed boxes of a wall mesh (vertices in groups of 8 corners), or None."""
    try:
        _, verts = p.getMeshData(body, -1, physicsClientId=cid)
    except p.error:
        return None
    v = np.asarray(verts, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or len(v) % 8:
        return None
    g = v.reshape(-1, 8, 3)
    lo, hi = g.min(axis=1), g.max(axis=1)
    # Every vertex of a group must be a corner of the group's bounding box.
    corner = (np.isclose(g, lo[:, None, :], rtol=0, atol=_GEOM_TOLERANCE)
              | np.isclose(g, hi[:, None, :], rtol=0, atol=_GEOM_TOLERANCE))
    if not corner.all() or np.ptp(lo[:, 2]) > _GEOM_TOLERANCE or np.ptp(hi[:, 2]) > _GEOM_TOLERANCE:
        return None
    if abs(lo[0, 2] + pos[2]) > _GEOM_TOLERANCE:
        return None
    c, s = math.cos(yaw), math.sin(yaw)
    centre = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    cx = pos[0] + c * centre[:, 0] - s * centre[:, 1]
    cy = pos[1] + s * centre[:, 0] + c * centre[:, 1]
    top = float(hi[0, 2] + pos[2])
    return [(float(x), float(y), float(a), float(b_), yaw, 0.0, top)
            for x, y, a, b_ in zip(cx, cy, half[:, 0], half[:, 1], strict=True)]
