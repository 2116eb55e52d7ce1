"""Exact lidar ray casting against a world's static box walls, without PyBullet (SPEC 11, 14).

The simulated UST-20LX (`walker.sim.sensors.PlanarLidar`) needs, per scan, the distance along
each of 1081 rays to the first wall. PyBullet's `rayTestBatch` takes about 1.6 ms for it on a
shipped map, plus one Python tuple per ray, and more on big maps. `WallCaster` gives the same
distances from the walls' geometry with numpy, 5 to 6 times faster on the shipped maps and on
a dense 100 m x 100 m building (`benchmarks/bench_lidar.py`), at a cost set by the walls within
range of the lidar, not by the size of the map.

Geometry. `walker.sim.world.SimWorld` builds its walls as boxes: the merged wall rectangles
(`merge_rectangles`) of the occupancy map, axis-aligned in the map frame, from the floor (z = 0)
to `wall_height_m`. A ray is a 3-D half-line from the lidar origin (a tilted lidar's rays climb
or sink, and may pass over or under a wall: the floor does not stop them); it hits

- a vertical face (x = c or y = c in the map frame) where its horizontal track crosses the face
  while its height lies within the face's; and
- a top or bottom face (z = height or z = 0) where it crosses that plane over a wall footprint.

Every face of every rectangle counts, internal ones included, so the first crossing is the
first triangle of the wall mesh (`wall_shape="mesh"`), even for a lidar inside a wall (the mesh
then reports the face the ray leaves through; the grid caster of `walker.world.raycast` says 0).

Bullet's mesh, to the last band. Bullet accepts a ray hit slightly outside a triangle: by 1e-4
of the triangle's other side (`btTriangleRaycastCallback`'s edge tolerance; up to 2 mm beyond
the end of a 20 m face), but only where the ray also passes through the triangle's box in its
BVH, whose bounds are quantised to 16 bits over the mesh's extent plus 2 m (about 0.3 mm on a
20 m map), with a 1 mm half-thickness for flat boxes (`btOptimizedBvh`, `btQuantizedBvh`).
With `mimic_bullet_mesh` the caster applies both rules, so a beam that grazes a wall's end or
top edge comes out as in PyBullet (the tests compare every beam at random, tilted poses on
every shipped map). Without it the faces are exact; that suits `wall_shape="boxes"`, whose
Bullet ray test (a convex cast) is off by up to 6 mm and misses some beams at box corners.

Speed. Every numpy call costs microseconds whatever its size, so a scan makes a fixed, small
number of them. Faces, widened by the tolerance, become axis-aligned segments, cut at the
lines of a uniform grid of `bucket_m` buckets and sorted by bucket, once per world. Per scan:

1. the segments in the buckets within range of the lidar are taken (one array slice per bucket
   row; a single slice when the whole map is within range);
2. each segment's angular interval seen from the lidar selects, by binary search on the beams'
   azimuths (increasing along the fan), the beams whose track crosses it;
3. every (segment, beam) candidate gets its exact crossing distance, vectorised, and each beam
   keeps its nearest valid one (`numpy.minimum.at`);
4. beams that climb or sink through a wall's top or bottom plane within range are checked
   against the wall footprints (the same bucket grid).

Bodies. `WallCaster.bodies` are the bodies the caster accounts for: the walls it models, and
the floor and friction patches, which lidar rays never hit (`RAY_MASK_WALLS`); the robot
carrying the lidar is outside the ray mask too. `from_world` takes them from a `SimWorld`.
The lidar falls back to `rayTestBatch` whenever the client holds any body that no caster
accounts for (`PlanarLidar`, caster "auto").

Moving and appearing obstacles (SPEC 15). People are upright regular prisms (`Prisms`: one
shape, a centre per person, given per scan): `cast_prisms` clips each ray against each prism's
faces and its top and bottom (the slab method for a convex polyhedron), for the rays whose
track passes within the prism's circumscribed circle, and `WallCaster.cast(prisms=...)` folds
them into the walls' distances. Bullet's ray test on a convex cylinder stops within a GJK
tolerance, up to 12 mm off on a 0.23 m cylinder and grazing beams hit beyond its edge, so a
person's body is a triangle mesh of the same prism, which Bullet's triangle test hits to
1e-6 m (Bullet's edge tolerance widens a 3 cm face by 3 micrometres). A box that appears
during a run (`SimWorld.add_box`) is one more mesh of one box, cast by a `WallCaster` of its
own (its own frame, height and BVH quantisation).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from walker.core.messages import Pose2D
from walker.errors import ConfigError

if TYPE_CHECKING:
    from walker.sim.world import SimWorld

BULLET_EDGE_TOLERANCE = 1e-4
"""Bullet's triangle ray test accepts points up to this fraction of the triangle's other side
outside an edge (`btTriangleRaycastCallback::processTriangle`)."""

BUCKET_M = 4.0
"""Side of the buckets that segments are sorted into, m."""

_ANGLE_SLACK = 1e-12  # rad, either side of a segment's angular interval
_TAU = 2.0 * math.pi
# btQuantizedBvh / btOptimizedBvh constants.
_BVH_MARGIN = 1.0
_BVH_SCALE = 65533.0
_BVH_FLAT_HALF = 0.001  # half-thickness given to a triangle box flatter than 2 mm
_BT_LARGE_FLOAT = 1e18
# Columns of the segment rows (`WallCaster._file_segments`).
_C, _IS_Y, _BAND_LO, _BAND_HI, _FACE = range(5)


@dataclass(frozen=True)
class _Buckets:
    """Rows filed by bucket: `rows[first[b]:first[b + 1]]` are bucket b's; `ends`, if any,
    the segments' end points as x + iy, shape (m, 2)."""

    rows: NDArray[np.float64]
    first: tuple[int, ...]
    ends: NDArray[np.complex128] | None = None


class WallCaster:
    """First-hit distances of rays against static boxes that share a frame and a height range.

    Args:
        boxes_m: (n, 4) rectangles (x_min, y_min, x_max, y_max) in the wall frame, m.
        frame: the wall frame in the world (x, y of its origin, m; yaw about z, rad); for a
            `SimWorld`, the map origin, which is also the wall mesh's frame.
        z_range_m: (bottom, top) of every box, world z, m.
        bodies: PyBullet body ids the caster accounts for (module docstring).
        mimic_bullet_mesh: accept hits as Bullet's triangle mesh of these boxes does (module
            docstring); False: the exact faces.
        bucket_m: bucket side, m.

    Raises:
        ConfigError: on non-finite or inverted boxes, a bad height range, a bad bucket side.
    """

    def __init__(self, boxes_m: ArrayLike, frame: Pose2D, z_range_m: tuple[float, float], *,
                 bodies: Iterable[int] = (), mimic_bullet_mesh: bool = True,
                 bucket_m: float = BUCKET_M) -> None:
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
        self.boxes_m = boxes
        self.frame = frame
        self.z_range_m = (z0, z1)
        self.bodies = frozenset(int(b) for b in bodies)
        self.mimic_bullet_mesh = bool(mimic_bullet_mesh)
        c, s = math.cos(frame.yaw_rad), math.sin(frame.yaw_rad)
        self._cos, self._sin = c, s
        # World direction -> wall frame: x' = c x + s y, y' = -s x + c y.
        self._to_frame = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        tol = BULLET_EDGE_TOLERANCE if mimic_bullet_mesh else 0.0
        dz = tol * (z1 - z0)
        self._z_lo, self._z_hi = z0 - dz, z1 + dz
        size = boxes[:, 2:] - boxes[:, :2]
        # Faces widened by the tolerance: a face x = c spanning y gains tol * (its length).
        grown = boxes + tol * np.concatenate([-size, size], axis=1)
        self._bucket = float(bucket_m)
        if len(boxes):
            lo = grown[:, :2].min(axis=0) - bucket_m
            hi = grown[:, 2:].max(axis=0) + bucket_m
            self._extent = (float(grown[:, 0].min()), float(grown[:, 1].min()),
                            float(grown[:, 2].max()), float(grown[:, 3].max()))
        else:
            lo, hi = np.zeros(2), np.full(2, bucket_m)
            self._extent = (0.0, 0.0, 0.0, 0.0)
        self._grid_lo = lo
        nb = np.maximum(np.ceil((hi - lo) / bucket_m).astype(np.intp), 1)
        self._nx, self._ny = int(nb[0]), int(nb[1])
        faces = _faces(boxes, grown)
        self._segments = self._file_segments(faces)
        self._footprints = self._file_boxes(np.concatenate(
            [grown, boxes, np.arange(len(boxes), dtype=np.float64)[:, None]], axis=1))
        self._footprint_first = np.asarray(self._footprints.first, dtype=np.intp)
        if mimic_bullet_mesh and len(boxes):
            q_lo, q_scale = _bvh_quantization(
                np.array([boxes[:, 0].min(), boxes[:, 1].min(), z0]),
                np.array([boxes[:, 2].max(), boxes[:, 3].max(), z1]))
            x_face = faces[:, 0] == 0.0
            c_, ex_lo, ex_hi = faces[:, 1], faces[:, 4], faces[:, 5]
            lo3 = np.stack([np.where(x_face, c_, ex_lo), np.where(x_face, ex_lo, c_),
                            np.full(len(faces), z0)], axis=1)
            hi3 = np.stack([np.where(x_face, c_, ex_hi), np.where(x_face, ex_hi, c_),
                            np.full(len(faces), z1)], axis=1)
            self._face_bvh = _bvh_box(lo3, hi3, q_lo, q_scale)
            flat = np.zeros((len(boxes), 1))
            self._plane_bvh = tuple(
                _bvh_box(np.concatenate([boxes[:, :2], flat + z], axis=1),
                         np.concatenate([boxes[:, 2:], flat + z], axis=1), q_lo, q_scale)
                for z in (z0, z1))

    # -- construction --------------------------------------------------------------------

    @classmethod
    def from_world(cls, world: SimWorld, **kwargs: float) -> WallCaster:
        """The walls of a `SimWorld`, exactly as its mesh or boxes place them.

        Args:
            world: the world (its merged rectangles, map resolution and origin, wall height,
                wall shape).
            **kwargs: `bucket_m`.
        """
        return cls.from_rectangles(
            world.rectangles, world.occ_map.resolution_m, world.occ_map.origin,
            world.wall_height_m, bodies=(world.floor_id, *world.patch_ids, *world.wall_ids),
            mimic_bullet_mesh=world.wall_shape == "mesh", **kwargs)

    @classmethod
    def from_rectangles(cls, rectangles: ArrayLike, resolution_m: float, origin: Pose2D,
                        wall_height_m: float, *, bodies: Iterable[int] = (),
                        mimic_bullet_mesh: bool = True, **kwargs: float) -> WallCaster:
        """Walls from merged map rectangles (`walker.sim.world.merge_rectangles`).

        Args:
            rectangles: (row0, col0, n_rows, n_cols) per wall, cells, shape (n, 4).
            resolution_m: cell side, m.
            origin: the map origin in the world (lower-left corner of cell (0, 0)).
            wall_height_m: the walls stand on the floor and are this high, m.
            bodies: PyBullet bodies the caster accounts for.
            mimic_bullet_mesh: as for the constructor.
            **kwargs: `bucket_m`.
        """
        r = np.asarray(rectangles, dtype=np.float64).reshape(-1, 4)
        res = float(resolution_m)
        # The arithmetic of `walker.sim.world._box_mesh` (corner + size): the mesh's vertices.
        x0, y0 = r[:, 1] * res, r[:, 0] * res
        boxes = np.stack([x0, y0, x0 + r[:, 3] * res, y0 + r[:, 2] * res], axis=1)
        return cls(boxes, origin, (0.0, float(wall_height_m)), bodies=bodies,
                   mimic_bullet_mesh=mimic_bullet_mesh, **kwargs)  # type: ignore[arg-type]

    def _file_segments(self, faces: NDArray[np.float64]) -> _Buckets:
        """Widened faces (`_faces`) cut at the bucket lines they cross, filed by bucket.

        Rows (stored as columns, shape (5, m)): the face line's coordinate c; 1.0 for a face
        y = c spanning x (0.0: x = c spanning y); the exact ends of the face where the piece
        reaches into a tolerance band beyond them (-inf, +inf where it does not); the face's
        row in `faces`. Both pieces of a cut share the cut point.
        """
        b, nx, ny = self._bucket, self._nx, self._ny
        gx, gy = self._grid_lo
        axis, c, lo, hi, ex_lo, ex_hi = (faces[:, i] for i in range(6))
        g_along = np.where(axis == 0, gy, gx)
        g_across = np.where(axis == 0, gx, gy)
        k_lo = np.floor((lo - g_along) / b).astype(np.intp)
        k_hi = np.maximum(np.ceil((hi - g_along) / b).astype(np.intp) - 1, k_lo)
        counts = k_hi - k_lo + 1
        rep = np.repeat(np.arange(len(faces)), counts)
        k = k_lo[rep] + _ramp(counts)
        piece_lo = np.maximum(lo[rep], g_along[rep] + k * b)
        piece_hi = np.minimum(hi[rep], g_along[rep] + (k + 1) * b)
        k_across = np.floor((c[rep] - g_across[rep]) / b).astype(np.intp)
        ax = axis[rep]
        bx = np.clip(np.where(ax == 0, k_across, k), 0, nx - 1)
        by = np.clip(np.where(ax == 0, k, k_across), 0, ny - 1)
        cc = c[rep]
        band_lo = np.where(piece_lo < ex_lo[rep], ex_lo[rep], -np.inf)
        band_hi = np.where(piece_hi > ex_hi[rep], ex_hi[rep], np.inf)
        rows = np.stack([cc, ax, band_lo, band_hi, rep.astype(np.float64)], axis=1)
        ends = np.stack([np.where(ax == 0, cc, piece_lo) + 1j * np.where(ax == 0, piece_lo, cc),
                         np.where(ax == 0, cc, piece_hi) + 1j * np.where(ax == 0, piece_hi, cc)],
                        axis=1)
        order, first = _order(by * nx + bx, nx * ny)
        # Column-major: a window's columns are contiguous, so gathers from them are cheap.
        return _Buckets(np.ascontiguousarray(rows[order].T), first,
                        np.ascontiguousarray(ends[order]))

    def _file_boxes(self, rows: NDArray[np.float64]) -> _Buckets:
        """Footprint rows (grown x0, y0, x1, y1, exact x0, y0, x1, y1, box) filed in every
        bucket their grown footprint overlaps."""
        b, nx, ny = self._bucket, self._nx, self._ny
        k0 = np.floor((rows[:, 0:2] - self._grid_lo) / b).astype(np.intp)
        k1 = np.floor((rows[:, 2:4] - self._grid_lo) / b).astype(np.intp)
        span = k1 - k0 + 1
        counts = span[:, 0] * span[:, 1]
        rep = np.repeat(np.arange(len(rows)), counts)
        j = _ramp(counts)
        bx = np.clip(k0[rep, 0] + j % span[rep, 0], 0, nx - 1)
        by = np.clip(k0[rep, 1] + j // span[rep, 0], 0, ny - 1)
        order, first = _order(by * nx + bx, nx * ny)
        return _Buckets(np.ascontiguousarray(rows[rep][order]), first)

    # -- casting -------------------------------------------------------------------------

    def cast(self, origin: NDArray[np.float64], directions: NDArray[np.float64],
             range_m: float, prisms: Prisms | None = None) -> NDArray[np.float64] | None:
        """Distance along each ray to its first wall face (or person, with `prisms`).

        Args:
            origin: ray origin, world frame, m, shape (3,).
            directions: unit ray directions, world frame, shape (n, 3), ordered so that their
                horizontal azimuths increase, over less than a full turn (a lidar fan, tilted
                by less than a right angle).
            range_m: rays end here, m (a face exactly at the end is not hit, as in Bullet).
            prisms: people to cast against as well (`cast_prisms`), their places this scan.

        Returns:
            Distances, m, shape (n,): `inf` where a ray hits nothing within range; or None if
            the rays are not such a fan (azimuths not increasing, as for a lidar on its side):
            the caller should use PyBullet then.
        """
        d = np.asarray(directions, dtype=np.float64)
        n = len(d)
        if n == 0:
            return np.empty(0)
        ex, ey = float(origin[0]) - self.frame.x_m, float(origin[1]) - self.frame.y_m
        c, s = self._cos, self._sin
        h = self._to_frame @ d.T  # rows hx, hy, hz in the wall frame
        ray = _Rays(c * ex + s * ey, -s * ex + c * ey, float(origin[2]), h, range_m)
        mid = complex(float(h[0, n // 2]), float(h[1, n // 2]))
        if abs(mid) < 1e-9:
            return None
        # Azimuths relative to the middle beam, in (-pi, pi]: a fan under a full turn then
        # increases without a wrap.
        ray.turn = abs(mid) / mid
        rc, rs = ray.turn.real, -ray.turn.imag
        az_xy = np.array([[rc, rs], [-rs, rc]]) @ h[:2]
        az = np.arctan2(az_xy[1], az_xy[0])
        if n > 1 and not (az[1:] > az[:-1]).all():
            return None
        z0, z1 = self.z_range_m
        hz = h[2]
        z_lo, z_hi = (ray.oz + range_m * float(hz.min()), ray.oz + range_m * float(hz.max()))
        # Level: every ray stays strictly within the walls' height over the whole range, so
        # none passes over or under a face or meets a top or bottom face.
        ray.level = z0 < min(ray.oz, z_lo) and max(ray.oz, z_hi) < z1
        if not ray.level:
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (self._z_lo - ray.oz) / hz
                tb = (self._z_hi - ray.oz) / hz
            inside_z = self._z_lo <= ray.oz <= self._z_hi
            flat = hz == 0.0
            ray.t_in = np.where(flat, 0.0 if inside_z else np.inf,
                                np.maximum(np.minimum(ta, tb), 0.0))
            ray.t_out = np.where(flat, range_m if inside_z else -np.inf,
                                 np.minimum(np.maximum(ta, tb), range_m))
        best = np.full(n, np.inf)
        self._cast_window(ray, az, best)
        if not ray.level:
            self._cast_planes(ray, best)
        if prisms is not None and len(prisms.centres_m):
            np.minimum(best, cast_prisms(origin, d, range_m, prisms), out=best)
        return best

    def _bucket_spans(self, ox: float, oy: float, reach: float
                      ) -> dict[int, tuple[int, int]] | None:
        """For each bucket row that holds a point within `reach` of (ox, oy), the columns
        (first, last) of its buckets that do (they are adjacent); None for every bucket (the
        whole map is within reach)."""
        x0, y0, x1, y1 = self._extent
        far_x, far_y = max(ox - x0, x1 - ox), max(oy - y0, y1 - oy)
        if far_x * far_x + far_y * far_y <= reach * reach:
            return None
        b, nx = self._bucket, self._nx
        gx, gy = self._grid_lo
        # Buckets are half-open; the slack keeps a point on a bucket line in the window.
        by0 = max(math.floor((oy - reach - gy) / b - 1e-9), 0)
        by1 = min(math.floor((oy + reach - gy) / b + 1e-9), self._ny - 1)
        spans: dict[int, tuple[int, int]] = {}
        for r in range(by0, by1 + 1):
            y = gy + r * b
            dy = max(0.0, y - oy, oy - y - b)
            if dy > reach:
                continue
            half = math.sqrt(reach * reach - dy * dy)
            bx0 = max(math.floor((ox - half - gx) / b - 1e-9), 0)
            bx1 = min(math.floor((ox + half - gx) / b + 1e-9), nx - 1)
            if bx0 <= bx1:
                spans[r] = (bx0, bx1)
        return spans

    def _cuts(self, spans: dict[int, tuple[int, int]]) -> list[tuple[int, int]]:
        """Segment row ranges [i, j) of the buckets in `spans` (`_bucket_spans`)."""
        st, nx = self._segments.first, self._nx
        cuts: list[tuple[int, int]] = []
        for r, (c0, c1) in spans.items():
            i, j = st[r * nx + c0], st[r * nx + c1 + 1]
            if j <= i:
                continue
            if cuts and cuts[-1][1] == i:
                cuts[-1] = (cuts[-1][0], j)
            else:
                cuts.append((i, j))
        return cuts

    def _take(self, cuts: list[tuple[int, int]] | None
              ) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
        """Segment columns (shape (5, k)) and end points (k, 2) of the row ranges `cuts`
        (None: all)."""
        seg = self._segments
        assert seg.ends is not None
        if cuts is None:
            return seg.rows, seg.ends
        if len(cuts) == 1:
            i, j = cuts[0]
            return seg.rows[:, i:j], seg.ends[i:j]
        if not cuts:
            return seg.rows[:, :0], seg.ends[:0]
        return (np.concatenate([seg.rows[:, i:j] for i, j in cuts], axis=1),
                np.concatenate([seg.ends[i:j] for i, j in cuts]))

    def _cast_window(self, ray: _Rays, az: NDArray[np.float64],
                     best: NDArray[np.float64]) -> None:
        """Lower `best` by the rays' first crossings of the faces within range."""
        spans = self._bucket_spans(ray.ox, ray.oy, ray.range_m)
        cuts = None if spans is None else self._cuts(spans)
        self._cast_faces(ray, *self._take(cuts), np.concatenate([az, az + _TAU]), None, best)

    def _cast_faces(self, ray: _Rays, cols: NDArray[np.float64],
                    seg_ends: NDArray[np.complex128], az2: NDArray[np.float64],
                    beams: NDArray[np.intp] | None, best: NDArray[np.float64]) -> None:
        """Lower `best` for `beams` (None: all) by their crossings of the segments `cols`,
        `seg_ends` (`_take`).

        `az2`: those beams' azimuths (relative to the middle beam, increasing), then the
        same + 2 pi.
        """
        k, n, nb = len(seg_ends), len(best), len(az2) // 2
        if not k:
            return
        # Angular interval of each segment seen from the origin, in az's terms. An interval
        # wider than pi is the other one, through the back: [a_hi, a_lo + 2 pi], searched
        # among the azimuths and the azimuths + 2 pi.
        ang = np.angle((seg_ends - ray.o) * ray.turn)
        a_lo, a_hi = np.minimum(ang[:, 0], ang[:, 1]), np.maximum(ang[:, 0], ang[:, 1])
        wrapped = a_hi - a_lo > math.pi
        any_wrapped = bool(wrapped.any())
        if any_wrapped:
            a_lo, a_hi = np.where(wrapped, a_hi, a_lo), np.where(wrapped, a_lo + _TAU, a_hi)
        i0 = az2.searchsorted(a_lo - _ANGLE_SLACK)
        counts = az2.searchsorted(a_hi + _ANGLE_SLACK) - i0
        ends = counts.cumsum()
        total = int(ends[-1])
        if not total:
            return
        seg = np.repeat(np.arange(k), counts)
        beam = np.repeat(i0 - ends + counts, counts) + np.arange(total)
        if any_wrapped:
            beam[beam >= nb] -= nb
        if beams is not None:
            beam = beams[beam]
        # Crossing of the face line: t = (c - o_axis) / h_axis, axis x for faces x = c.
        is_y = cols[_IS_Y]
        off = (is_y * n).astype(np.intp)
        t = (cols[_C] - ray.ox - is_y * (ray.oy - ray.ox))[seg] / ray.h_flat[beam + off[seg]]
        if ray.level:
            ok = (t > 0.0) & (t < ray.range_m)
        else:
            ok = (t > ray.t_in[beam]) & (t < ray.t_out[beam])
        if not self.mimic_bullet_mesh:
            np.minimum.at(best, beam, np.where(ok, t, np.inf))
            return
        # Bullet keeps a crossing in a tolerance band, beyond a face's end or height, only if
        # the ray also passes through the face's box in its BVH (module docstring). Take the
        # others first: a band crossing matters only if it comes first (at a wall junction it
        # lies inside the other wall, behind that wall's face).
        q = (ray.oy + is_y * (ray.ox - ray.oy))[seg] + t * ray.h_flat[beam + (n - off[seg])]
        doubt = (q < cols[_BAND_LO][seg]) | (q > cols[_BAND_HI][seg])
        if not ray.level:
            z = ray.oz + t * ray.h[2][beam]
            doubt |= (z < self.z_range_m[0]) | (z > self.z_range_m[1])
        doubt &= ok
        np.minimum.at(best, beam, np.where(ok ^ doubt, t, np.inf))
        cand = np.flatnonzero(doubt)
        cand = cand[t[cand] < best[beam[cand]]]
        if cand.size:
            face = cols[_FACE][seg[cand]].astype(np.intp)
            cand = cand[_ray_meets_box(ray, beam[cand], self._face_bvh[face])]
            np.minimum.at(best, beam[cand], t[cand])

    def _cast_planes(self, ray: _Rays, best: NDArray[np.float64]) -> None:
        """Lower `best` where a ray crosses a wall's top or bottom face before its hit."""
        hx, hy = ray.h[0], ray.h[1]
        for k, plane in enumerate(self.z_range_m):
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (plane - ray.oz) / ray.h[2]
            cand = np.flatnonzero((t > 0.0) & (t < np.minimum(best, ray.range_m)))
            if not cand.size:
                continue
            tc = t[cand]
            x, y = ray.ox + tc * hx[cand], ray.oy + tc * hy[cand]
            pt, row = self._footprint_pairs(x, y)
            if self.mimic_bullet_mesh and pt.size:
                # On a widened footprint but off the exact one: as for the faces' bands.
                xp, yp = x[pt], y[pt]
                band = np.flatnonzero((xp < row[:, 4]) | (xp > row[:, 6]) | (yp < row[:, 5])
                                      | (yp > row[:, 7]))
                if band.size:
                    keep = _ray_meets_box(ray, cand[pt[band]],
                                          self._plane_bvh[k][row[band, 8].astype(np.intp)])
                    pt = np.delete(pt, band[~keep])
            best[cand[pt]] = tc[pt]

    def _footprint_pairs(self, x: NDArray[np.float64], y: NDArray[np.float64]
                         ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        """(point index, footprint row) for every wall-frame point on a widened footprint."""
        fp, b, nx, ny = self._footprints, self._bucket, self._nx, self._ny
        first = self._footprint_first
        kx = np.floor((x - self._grid_lo[0]) / b).astype(np.intp)
        ky = np.floor((y - self._grid_lo[1]) / b).astype(np.intp)
        pts = np.flatnonzero((kx >= 0) & (kx < nx) & (ky >= 0) & (ky < ny))
        bucket = ky[pts] * nx + kx[pts]
        counts = first[bucket + 1] - first[bucket]
        pt = np.repeat(pts, counts)
        r = fp.rows[np.repeat(first[bucket], counts) + _ramp(counts)]
        on = (x[pt] >= r[:, 0]) & (x[pt] <= r[:, 2]) & (y[pt] >= r[:, 1]) & (y[pt] <= r[:, 3])
        return pt[on], r[on]


@dataclass(frozen=True)
class Prisms:
    """Upright regular prisms of one shape at several places (people, SPEC 15).

    The prism's vertices lie on a circle of `radius_m` about its axis at the angles
    2 pi k / sides (k = 0 .. sides - 1) in the world frame, from z_range_m[0] to z_range_m[1];
    `prism_mesh` gives the triangles PyBullet is handed for it.

    Attributes:
        centres_m: (m, 2) world x, y of each prism's axis.
        radius_m: circumradius, m.
        sides: number of vertical faces (>= 3).
        z_range_m: (bottom, top), world z, m.
    """

    centres_m: NDArray[np.float64]
    radius_m: float
    sides: int
    z_range_m: tuple[float, float]

    @property
    def face_normals(self) -> NDArray[np.float64]:
        """Outward unit normals (sides, 2) of the vertical faces."""
        a = (2 * np.arange(self.sides) + 1) * math.pi / self.sides
        return np.stack([np.cos(a), np.sin(a)], axis=1)

    @property
    def apothem_m(self) -> float:
        """Distance from the axis to every vertical face, m."""
        return self.radius_m * math.cos(math.pi / self.sides)


class PrismSource(Protocol):
    """What the lidar needs of moving prisms (`walker.sim.people.SimPeople`): their bodies,
    and their places now."""

    @property
    def bodies(self) -> frozenset[int]: ...

    def prisms(self) -> Prisms | None: ...


def prism_mesh(radius_m: float, sides: int, z_range_m: tuple[float, float]
               ) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Vertices (2 sides, 3) and triangle indices of a closed `Prisms` shape about (0, 0)."""
    a = 2 * math.pi * np.arange(sides) / sides
    ring = np.stack([radius_m * np.cos(a), radius_m * np.sin(a)], axis=1)
    z0, z1 = z_range_m
    verts = np.concatenate([np.c_[ring, np.full(sides, z0)], np.c_[ring, np.full(sides, z1)]])
    k = np.arange(sides)
    k1 = (k + 1) % sides
    side = np.concatenate([np.stack([k, k1, sides + k1], 1),
                           np.stack([k, sides + k1, sides + k], 1)])
    f = np.arange(1, sides - 1)
    caps = np.concatenate([np.stack([np.zeros_like(f), f + 1, f], 1),
                           np.stack([np.full_like(f, sides), sides + f, sides + f + 1], 1)])
    return verts, np.concatenate([side, caps]).astype(np.int32).reshape(-1)


def cast_prisms(origin: NDArray[np.float64], directions: NDArray[np.float64], range_m: float,
                prisms: Prisms) -> NDArray[np.float64]:
    """Distance along each ray to its first crossing of a prism's boundary (module docstring).

    A ray that starts inside a prism gets the face it leaves through, as Bullet's mesh does.

    Args:
        origin: ray origin, world frame, m, shape (3,).
        directions: unit ray directions, world frame, shape (n, 3); any order.
        range_m: rays end here (a face exactly at the end is not hit).
        prisms: the prisms.

    Returns:
        Distances, m, shape (n,): `inf` where a ray meets no prism within range.
    """
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    best = np.full(len(d), np.inf)
    c = np.asarray(prisms.centres_m, dtype=np.float64).reshape(-1, 2)
    if not len(c) or not len(d):
        return best
    ox, oy, oz = (float(v) for v in origin[:3])
    rx, ry = ox - c[:, 0], oy - c[:, 1]  # from each axis to the origin, (m,)
    hx, hy, hz = d[:, 0], d[:, 1], d[:, 2]
    r = float(prisms.radius_m)
    beam, who = _prism_candidates(hx, hy, rx, ry, r, range_m)
    if not beam.size:
        return best
    normals = prisms.face_normals
    # Faces: n_k . (p - c) <= apothem. Along the ray, t * den <= num.
    num = prisms.apothem_m - (rx[who, None] * normals[:, 0] + ry[who, None] * normals[:, 1])
    den = hx[beam, None] * normals[:, 0] + hy[beam, None] * normals[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / den
    enter = np.where(den < 0.0, t, -np.inf).max(axis=1)
    leave = np.where(den > 0.0, t, np.inf).min(axis=1)
    outside = ((den == 0.0) & (num < 0.0)).any(axis=1)  # parallel to a face, beyond it
    z0, z1 = prisms.z_range_m
    hzb = hz[beam]
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (z0 - oz) / hzb, (z1 - oz) / hzb
    level = hzb == 0.0
    inside_z = z0 <= oz <= z1
    enter = np.maximum(enter, np.where(level, -np.inf if inside_z else np.inf,
                                       np.minimum(ta, tb)))
    leave = np.minimum(leave, np.where(level, np.inf if inside_z else -np.inf,
                                       np.maximum(ta, tb)))
    dist = np.where(enter > 0.0, enter, leave)
    hit = ~outside & (enter < leave) & (dist > 0.0) & (dist < range_m)
    np.minimum.at(best, beam[hit], dist[hit])
    return best


def _prism_candidates(hx: NDArray[np.float64], hy: NDArray[np.float64],
                      rx: NDArray[np.float64], ry: NDArray[np.float64], r: float,
                      range_m: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(ray, prism) pairs whose horizontal track may meet the prism's circumscribed circle
    within range: for a fan (azimuths increasing), the rays within each circle's angular
    interval, found by binary search; for any other set of rays, every pair's quadratic.

    `rx`, `ry`: from each prism's axis to the origin.
    """
    dist = np.hypot(rx, ry)
    reach = np.flatnonzero(dist - r < range_m)
    # Azimuths relative to the middle ray, in (-pi, pi]: a fan under a full turn increases
    # without a wrap (as in `WallCaster.cast`).
    mx, my = float(hx[len(hx) // 2]), float(hy[len(hx) // 2])
    az = np.arctan2(hy * mx - hx * my, hx * mx + hy * my)
    if (len(az) > 1 and not (az[1:] > az[:-1]).all()) or mx * mx + my * my < 1e-18:
        a = (hx * hx + hy * hy)[:, None]
        b = hx[:, None] * rx + hy[:, None] * ry
        cc = rx * rx + ry * ry - r * r
        disc = b * b - a * cc
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.sqrt(np.maximum(disc, 0.0))
            near = np.where(a > 0.0, (disc >= 0.0) & (-b + root > 0.0)
                            & (-b - root < range_m * a), cc <= 0.0)
        beam, who = np.nonzero(near)
        return beam, who
    # The circle is seen within asin(r / dist) of the direction to its axis (all around from
    # inside it); that interval is moved by whole turns to start at or after the first ray,
    # and once more a turn back, for the part that wraps past a full turn.
    px, py = -rx[reach], -ry[reach]
    phi = np.arctan2(py * mx - px * my, px * mx + py * my)
    with np.errstate(invalid="ignore", divide="ignore"):
        half = np.where(dist[reach] > r, np.arcsin(np.minimum(r / dist[reach], 1.0)), math.pi)
    half = half + _ANGLE_SLACK
    lo = az[0] + np.mod(phi - half - az[0], _TAU)
    lo = np.concatenate([lo, lo - _TAU])
    hi = lo + np.tile(2 * half, 2)
    i0 = az.searchsorted(lo, "left")
    counts = np.maximum(az.searchsorted(hi, "right") - i0, 0)
    who = np.repeat(np.tile(reach, 2), counts)
    beam = np.repeat(i0, counts) + _ramp(counts)
    return beam, who


class _Rays:
    """One scan's rays in the wall frame: origin (ox, oy, oz) and unit directions, rows
    (hx, hy, hz) of `h`, shape (3, n)."""

    def __init__(self, ox: float, oy: float, oz: float, h: NDArray[np.float64],
                 range_m: float) -> None:
        self.ox, self.oy, self.oz = ox, oy, oz
        self.o = complex(ox, oy)
        self.h = h
        self.h_flat = h[:2].reshape(-1)  # hx then hy
        self.range_m = range_m
        self.turn = 1.0 + 0.0j  # rotates the middle beam's horizontal direction onto +x
        self.level = True
        # Where each ray's height lies within the (widened) faces: t in (t_in, t_out).
        self.t_in: NDArray[np.float64] = np.zeros(0)
        self.t_out: NDArray[np.float64] = np.zeros(0)


def _faces(boxes: NDArray[np.float64], grown: NDArray[np.float64]) -> NDArray[np.float64]:
    """The four vertical faces of every box: rows (axis, c, lo, hi, exact lo, exact hi);
    axis 0: x = c spanning y, 1: y = c spanning x; lo, hi widened."""
    c = np.concatenate([boxes[:, 0], boxes[:, 2], boxes[:, 1], boxes[:, 3]])
    lo = np.concatenate([grown[:, 1], grown[:, 1], grown[:, 0], grown[:, 0]])
    hi = np.concatenate([grown[:, 3], grown[:, 3], grown[:, 2], grown[:, 2]])
    ex_lo = np.concatenate([boxes[:, 1], boxes[:, 1], boxes[:, 0], boxes[:, 0]])
    ex_hi = np.concatenate([boxes[:, 3], boxes[:, 3], boxes[:, 2], boxes[:, 2]])
    axis = np.repeat([0.0, 0.0, 1.0, 1.0], len(boxes))
    return np.stack([axis, c, lo, hi, ex_lo, ex_hi], axis=1)


def _order(bucket: NDArray[np.intp], n_buckets: int) -> tuple[NDArray[np.intp], tuple[int, ...]]:
    """Stable order of rows by bucket, and each bucket's first row in that order."""
    order = np.argsort(bucket, kind="stable")
    first = np.searchsorted(bucket[order], np.arange(n_buckets + 1))
    return order, tuple(int(i) for i in first)


def _ramp(counts: NDArray[np.intp]) -> NDArray[np.intp]:
    """0, 1, ..., counts[i] - 1 for each i, concatenated."""
    total = int(counts.sum())
    ends = np.cumsum(counts)
    return np.arange(total, dtype=np.intp) - np.repeat(ends - counts, counts)


def _quantize(v: NDArray[np.float64], q_lo: NDArray[np.float64], q_scale: NDArray[np.float64],
              is_max: bool) -> NDArray[np.int64]:
    """`btQuantizedBvh::quantize`: 16-bit codes, rounded outwards (odd maxima, even minima)."""
    x = (v - q_lo) * q_scale
    if is_max:
        return np.trunc(x + 1.0).astype(np.int64) | 1
    return np.trunc(x).astype(np.int64) & ~1


def _bvh_quantization(lo: NDArray[np.float64], hi: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """`btQuantizedBvh::setQuantizationValues` for a mesh spanning [lo, hi]: (min, scale)."""
    clamp = _BVH_MARGIN
    q_lo, q_hi = lo - clamp, hi + clamp
    scale = _BVH_SCALE / (q_hi - q_lo)
    v = _quantize(q_lo, q_lo, scale, False) / scale + q_lo
    q_lo = np.minimum(q_lo, v - clamp)
    scale = _BVH_SCALE / (q_hi - q_lo)
    v = _quantize(q_hi, q_lo, scale, True) / scale + q_lo
    q_hi = np.maximum(q_hi, v + clamp)
    return q_lo, _BVH_SCALE / (q_hi - q_lo)


def _bvh_box(lo: NDArray[np.float64], hi: NDArray[np.float64], q_lo: NDArray[np.float64],
             q_scale: NDArray[np.float64]) -> NDArray[np.float64]:
    """The bounds Bullet's BVH keeps for triangles spanning [lo, hi] (rows (n, 3)): flat
    boxes thickened, quantised outwards, back to metres; rows (n, 6) = min, max."""
    lo, hi = lo.copy(), hi.copy()
    flat = hi - lo < 2 * _BVH_FLAT_HALF
    lo[flat] -= _BVH_FLAT_HALF
    hi[flat] += _BVH_FLAT_HALF
    b_lo = _quantize(lo, q_lo, q_scale, False) / q_scale + q_lo
    b_hi = _quantize(hi, q_lo, q_scale, True) / q_scale + q_lo
    return np.concatenate([b_lo, b_hi], axis=1)


def _ray_meets_box(ray: _Rays, beam: NDArray[np.intp], box: NDArray[np.float64]
                   ) -> NDArray[np.bool_]:
    """`btRayAabb2`: whether each ray segment (0, range) passes through its box, rows
    (min x, y, z, max x, y, z)."""
    d = ray.h[:, beam].T
    inv = np.full(d.shape, _BT_LARGE_FLOAT)
    np.divide(1.0, d, out=inv, where=d != 0.0)
    o = np.array([ray.ox, ray.oy, ray.oz])
    ta = (box[:, :3] - o) * inv
    tb = (box[:, 3:] - o) * inv
    t0 = np.minimum(ta, tb).max(axis=1)
    t1 = np.maximum(ta, tb).min(axis=1)
    return (t0 <= t1) & (t0 < ray.range_m) & (t1 > 0.0)
