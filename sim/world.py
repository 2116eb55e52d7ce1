"""A PyBullet world built from an occupancy map: floor, walls and friction patches (SPEC 10-11).

The map frame is PyBullet's world frame (x, y in metres, z up, floor at z = 0). Occupied cells
become walls `wall_height_m` high; unknown and free cells are open floor, so a physics ray and
`walker.world.raycast.cast_scan` see the same obstacles.

Walls are built one of two ways (`wall_shape`):

- ``"mesh"`` (default): occupied cells merged greedily into maximal rectangles
  (`merge_rectangles`), emitted as closed boxes into one static concave triangle mesh (Bullet's
  BVH triangle mesh).
- ``"boxes"``: the same rectangles as one static box body each (PyBullet silently drops the
  children of a compound shape beyond 16, so a compound cannot hold a map); bodies of equal size
  are created in one batched call.

`benchmarks/bench_sim_engine.py` measures both with 1081 rays: the mesh costs about half as
much per scan on the shipped maps (about 1.5 ms against 3.2 ms) and its ranges equal the exact
grid traversal of `walker.world.raycast` to 1e-6 m where boxes are off by up to 5 mm
(Bullet's convex
ray cast stops within a tolerance of a box face), so it is the default.

The floor is a plane with a per-world friction coefficient; `FrictionPatch` rectangles (e.g. 0.05
for a wet or polished spot) are thin static boxes whose top is `PATCH_RAISE_M` (1 mm) above the
floor, so a wheel on a patch touches only the patch (a coplanar patch would share the normal load,
and so the friction, with the floor beneath it).

Collision groups keep the lidar rays on the walls (and people) only and let the wheel spheres
touch only the floor (the chassis' frame box is the robot's footprint against walls and people);
see the `GROUP_*` masks. People (`walker.sim.people`) are kinematic bodies of their own group;
a box that appears during a run (`add_box`, `walker.sim.obstacles`) is one more wall.

The simulated lidar casts its rays on the walls' geometry (`WallCaster.from_world`), which it
is handed by the rollator: PyBullet itself cannot return a concave mesh's triangles.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from walker.core.messages import Pose2D
from walker.errors import ConfigError
from walker.sim.engine import SimEngine

if TYPE_CHECKING:
    from walker.world.maps import OccupancyMap

WallShape = Literal["boxes", "mesh"]

# Collision filter bits. Two shapes collide if (group_a & mask_b) and (group_b & mask_a); a ray
# carries PyBullet's default group 1 and hits a body only if that body's mask includes bit 1 and
# the ray's mask includes the body's group.
GROUP_RAY = 1
GROUP_FLOOR = 2
GROUP_WALL = 4
GROUP_ROBOT_BODY = 8
GROUP_ROBOT_WHEEL = 16
GROUP_PERSON = 32
MASK_FLOOR = GROUP_ROBOT_BODY | GROUP_ROBOT_WHEEL
MASK_WALL = GROUP_ROBOT_BODY | GROUP_RAY
MASK_PERSON = GROUP_ROBOT_BODY | GROUP_RAY
MASK_ROBOT_BODY = GROUP_FLOOR | GROUP_WALL | GROUP_PERSON
MASK_ROBOT_WHEEL = GROUP_FLOOR
RAY_MASK_WALLS = GROUP_WALL
"""Ray filter: beams that hit walls, never the floor or the robot itself."""
RAY_MASK_LIDAR = GROUP_WALL | GROUP_PERSON
"""Ray filter of the lidar: walls and people (the floor and the robot are never hit)."""

PATCH_RAISE_M = 0.001
PATCH_THICKNESS_M = 0.01

_WALL_RGBA = (0.75, 0.72, 0.65, 1.0)
_PATCH_RGBA = (0.3, 0.55, 0.95, 0.8)
_BOX_RGBA = (0.85, 0.45, 0.2, 1.0)


def box_frame(center_xy: tuple[float, float], size_xy: tuple[float, float],
              yaw_rad: float) -> Pose2D:
    """The frame of a box's mesh (`SimWorld.add_box`): its (x_min, y_min) corner, its yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    hx, hy = size_xy[0] / 2, size_xy[1] / 2
    return Pose2D(center_xy[0] - c * hx + s * hy, center_xy[1] - s * hx - c * hy, yaw_rad)


@dataclass(frozen=True)
class FrictionPatch:
    """An axis-aligned floor rectangle with its own friction (map frame, metres).

    Attributes:
        x_min_m, y_min_m, x_max_m, y_max_m: the rectangle.
        friction: lateral (Coulomb) friction coefficient of the patch. PyBullet multiplies the
            coefficients of the two surfaces; the wheels have 1.0, so this is the effective one.
    """

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float
    friction: float = 0.05

    def __post_init__(self) -> None:
        vals = (self.x_min_m, self.y_min_m, self.x_max_m, self.y_max_m, self.friction)
        if not all(math.isfinite(v) for v in vals):
            raise ConfigError(f"friction patch values must be finite, got {vals}")
        if not (self.x_min_m < self.x_max_m and self.y_min_m < self.y_max_m):
            raise ConfigError(
                "friction patch needs x_min < x_max and y_min < y_max, got "
                f"x {self.x_min_m}..{self.x_max_m}, y {self.y_min_m}..{self.y_max_m}"
            )
        if self.friction < 0:
            raise ConfigError(f"friction patch friction must be >= 0, got {self.friction}")

    def contains(self, x_m: float, y_m: float) -> bool:
        """Whether a map-frame point lies on the patch."""
        return self.x_min_m <= x_m <= self.x_max_m and self.y_min_m <= y_m <= self.y_max_m


def merge_rectangles(occupied: NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """Cover the True cells of a grid with few non-overlapping rectangles (greedy).

    Scanning rows bottom-up and columns left to right, each not yet covered cell starts a
    rectangle that takes the longest run of uncovered cells in its row and then grows upwards
    while the whole run stays uncovered and occupied. Not minimal in general, but exact (the
    union is the occupied set) and close to minimal on wall-like maps.

    Args:
        occupied: bool array, shape (height, width), row = y index, column = x index.

    Returns:
        Rectangles as (row0, col0, n_rows, n_cols), covering every True cell exactly once.
    """
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 2:
        raise ConfigError(f"occupied must be a 2-D array, got shape {occ.shape}")
    h, w = occ.shape
    free = occ.copy()  # cells still to cover
    rects: list[tuple[int, int, int, int]] = []
    for r in range(h):
        row = free[r]
        if not row.any():
            continue
        # Runs of uncovered cells in this row: starts and ends from the sign changes.
        padded = np.concatenate(([False], row, [False]))
        edges = np.flatnonzero(padded[1:] != padded[:-1])
        for c0, c1 in zip(edges[::2], edges[1::2], strict=True):
            n_rows = 1
            while r + n_rows < h and free[r + n_rows, c0:c1].all():
                n_rows += 1
            free[r:r + n_rows, c0:c1] = False
            rects.append((r, int(c0), n_rows, int(c1 - c0)))
    return rects


def _box_mesh(rects: Sequence[tuple[int, int, int, int]], res: float,
              height: float) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Vertices (n, 3) and triangle indices (m,) of closed boxes, in the grid's own frame."""
    corners = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                        [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.float64)
    # Outward-facing triangles of a unit cube (counter-clockwise seen from outside).
    tris = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                     [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]],
                    dtype=np.int32)
    r = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
    lo = np.stack([r[:, 1] * res, r[:, 0] * res, np.zeros(len(r))], axis=1)
    size = np.stack([r[:, 3] * res, r[:, 2] * res, np.full(len(r), height)], axis=1)
    verts = lo[:, None, :] + corners[None, :, :] * size[:, None, :]
    idx = tris[None, :, :] + 8 * np.arange(len(r), dtype=np.int32)[:, None, None]
    return verts.reshape(-1, 3), idx.reshape(-1)


class SimWorld:
    """Static scene of one simulation: floor, walls from a map, friction patches.

    Args:
        engine: the engine whose PyBullet client receives the bodies.
        occ_map: the occupancy map (`walker.world.maps.OccupancyMap`); its frame is the world frame.
        floor_friction: lateral friction of the floor (effective wheel-floor coefficient).
        patches: floor rectangles with their own friction.
        wall_height_m: height of the walls, m.
        wall_shape: "boxes" or "mesh" (module docstring).

    Attributes:
        floor_id: body id of the floor plane.
        wall_ids: body ids of the walls (one per box, or the single mesh body).
        obstacle_ids: body ids of the boxes added during the run (`add_box`), which count as
            walls for contacts and clearance.
        patch_ids: body ids of the friction patches, in the order given.
        rectangles: the merged wall rectangles (row0, col0, n_rows, n_cols).
    """

    def __init__(
        self,
        engine: SimEngine,
        occ_map: OccupancyMap,
        *,
        floor_friction: float = 0.8,
        patches: Sequence[FrictionPatch] = (),
        wall_height_m: float = 1.0,
        wall_shape: WallShape = "mesh",
    ) -> None:
        if not (math.isfinite(floor_friction) and floor_friction >= 0):
            raise ConfigError(f"floor_friction must be >= 0, got {floor_friction!r}")
        if not (math.isfinite(wall_height_m) and wall_height_m > 0):
            raise ConfigError(f"wall_height_m must be > 0, got {wall_height_m!r}")
        if wall_shape not in ("boxes", "mesh"):
            raise ConfigError(f"wall_shape must be 'boxes' or 'mesh', got {wall_shape!r}")
        self.engine = engine
        self.occ_map = occ_map
        self.floor_friction = float(floor_friction)
        self.patches = tuple(patches)
        self.wall_height_m = float(wall_height_m)
        self.wall_shape: WallShape = wall_shape
        self._cid = engine.client_id
        self._gui = engine.config.gui

        self.floor_id = self._build_floor()
        self.patch_ids = tuple(self._build_patch(patch) for patch in self.patches)
        self.rectangles = merge_rectangles(occ_map.occupied)
        if wall_shape == "boxes":
            self.wall_ids = self._build_boxes()
        else:
            self.wall_ids = self._build_mesh()
        self._wall_set = frozenset(self.wall_ids)
        self.obstacle_ids: tuple[int, ...] = ()
        if self._gui:
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=self._cid)

    # -- queries -----------------------------------------------------------------------------

    def is_wall(self, body_id: int) -> bool:
        """Whether a body id belongs to the walls."""
        return body_id in self._wall_set

    @property
    def n_triangles(self) -> int:
        """Triangles in the wall mesh (12 per merged rectangle); 0 for box walls."""
        return 12 * len(self.rectangles) if self.wall_shape == "mesh" else 0

    def friction_at(self, x_m: float, y_m: float) -> float:
        """Floor friction coefficient at a map-frame point (the last patch given wins)."""
        for patch in reversed(self.patches):
            if patch.contains(x_m, y_m):
                return patch.friction
        return self.floor_friction

    def walls_near(self, center_xy: tuple[float, float], radius_m: float) -> list[int]:
        """Wall bodies whose bounding boxes come within `radius_m` of a map-frame point."""
        if self.wall_shape == "mesh":
            return [*self.wall_ids, *self.obstacle_ids]
        x, y = center_xy
        lo = (x - radius_m, y - radius_m, -1.0)
        hi = (x + radius_m, y + radius_m, self.wall_height_m + 1.0)
        found = p.getOverlappingObjects(lo, hi, physicsClientId=self._cid) or ()
        return sorted({body for body, _ in found if body in self._wall_set})

    # -- boxes that appear -------------------------------------------------------------------

    def add_box(self, center_xy: tuple[float, float], size_xyz: tuple[float, float, float],
                yaw_rad: float = 0.0) -> int:
        """A static box standing on the floor, added now, that counts as a wall.

        It is a closed triangle mesh like the walls (not a convex box, whose Bullet ray test
        is off by millimetres), with its mesh frame at its (x_min, y_min) corner, so a
        `WallCaster` of the one box at that frame (`box_frame`) casts it exactly.

        Returns:
            The body id (also in `obstacle_ids`).
        """
        sx, sy, sz = (float(v) for v in size_xyz)
        res = 1.0  # one "cell" of 1 m: the mesh's vertices are the box's corners
        verts, idx = _box_mesh([(0, 0, 1, 1)], res, sz)
        verts = verts * np.array([sx, sy, 1.0])
        body = self._static_mesh(verts, idx, box_frame(center_xy, (sx, sy), yaw_rad), _BOX_RGBA)
        self.obstacle_ids = (*self.obstacle_ids, body)
        self._wall_set = self._wall_set | {body}
        return body

    # -- construction ------------------------------------------------------------------------

    def _grid_to_world(self, u: float, v: float) -> tuple[float, float]:
        o = self.occ_map.origin
        c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
        return o.x_m + c * u - s * v, o.y_m + s * u + c * v

    def _set_group(self, body: int, group: int, mask: int) -> None:
        p.setCollisionFilterGroupMask(body, -1, group, mask, physicsClientId=self._cid)

    def _build_floor(self) -> int:
        cid = self._cid
        shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        visual = -1
        if self._gui:
            visual = p.createVisualShape(p.GEOM_PLANE, rgbaColor=(0.9, 0.9, 0.9, 1),
                                         physicsClientId=cid)
        body = p.createMultiBody(0.0, shape, visual, useMaximalCoordinates=True,
                                 physicsClientId=cid)
        p.changeDynamics(body, -1, lateralFriction=self.floor_friction, rollingFriction=0.0,
                         spinningFriction=0.0, restitution=0.0, physicsClientId=cid)
        self._set_group(body, GROUP_FLOOR, MASK_FLOOR)
        return body

    def _build_patch(self, patch: FrictionPatch) -> int:
        cid = self._cid
        half = ((patch.x_max_m - patch.x_min_m) / 2, (patch.y_max_m - patch.y_min_m) / 2,
                PATCH_THICKNESS_M / 2)
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        visual = -1
        if self._gui:
            visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=_PATCH_RGBA,
                                         physicsClientId=cid)
        center = ((patch.x_min_m + patch.x_max_m) / 2, (patch.y_min_m + patch.y_max_m) / 2,
                  PATCH_RAISE_M - half[2])
        body = p.createMultiBody(0.0, shape, visual, center, useMaximalCoordinates=True,
                                 physicsClientId=cid)
        p.changeDynamics(body, -1, lateralFriction=patch.friction, rollingFriction=0.0,
                         spinningFriction=0.0, restitution=0.0, physicsClientId=cid)
        self._set_group(body, GROUP_FLOOR, MASK_FLOOR)
        return body

    def _build_boxes(self) -> tuple[int, ...]:
        cid = self._cid
        res = self.occ_map.resolution_m
        h = self.wall_height_m
        orn = p.getQuaternionFromEuler((0.0, 0.0, self.occ_map.origin.yaw_rad))
        by_size: dict[tuple[int, int], list[tuple[float, float, float]]] = defaultdict(list)
        for r0, c0, nr, nc in self.rectangles:
            x, y = self._grid_to_world((c0 + nc / 2) * res, (r0 + nr / 2) * res)
            by_size[(nr, nc)].append((x, y, h / 2))
        ids: list[int] = []
        for (nr, nc), centers in by_size.items():
            half = (nc * res / 2, nr * res / 2, h / 2)
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
            visual = -1
            if self._gui:
                visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=_WALL_RGBA,
                                             physicsClientId=cid)
            # Batched creation (one call per box size); the orientation is the map's yaw.
            for start in range(0, len(centers), 1024):
                chunk = centers[start:start + 1024]
                created = p.createMultiBody(
                    0.0, shape, visual, basePosition=chunk[0], baseOrientation=orn,
                    batchPositions=chunk, useMaximalCoordinates=True, physicsClientId=cid)
                ids.extend(created if isinstance(created, (list, tuple)) else [created])
        for body in ids:
            p.changeDynamics(body, -1, lateralFriction=0.5, restitution=0.0,
                             physicsClientId=cid)
            self._set_group(body, GROUP_WALL, MASK_WALL)
        return tuple(ids)

    def _build_mesh(self) -> tuple[int, ...]:
        if not self.rectangles:
            return ()
        verts, idx = _box_mesh(self.rectangles, self.occ_map.resolution_m, self.wall_height_m)
        return (self._static_mesh(verts, idx, self.occ_map.origin, _WALL_RGBA),)

    def _static_mesh(self, verts: NDArray[np.float64], idx: NDArray[np.int64], frame: Pose2D,
                     rgba: tuple[float, float, float, float]) -> int:
        """A static triangle-mesh body in the wall group, its mesh frame at `frame`."""
        cid = self._cid
        shape = p.createCollisionShape(p.GEOM_MESH, vertices=verts.tolist(),
                                       indices=idx.tolist(),
                                       flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid)
        visual = -1
        if self._gui:
            visual = p.createVisualShape(p.GEOM_MESH, vertices=verts.tolist(),
                                         indices=idx.tolist(), rgbaColor=rgba,
                                         physicsClientId=cid)
        body = p.createMultiBody(0.0, shape, visual, (frame.x_m, frame.y_m, 0.0),
                                 p.getQuaternionFromEuler((0.0, 0.0, frame.yaw_rad)),
                                 useMaximalCoordinates=True, physicsClientId=cid)
        p.changeDynamics(body, -1, lateralFriction=0.5, restitution=0.0, physicsClientId=cid)
        self._set_group(body, GROUP_WALL, MASK_WALL)
        return body
