"""Generate the maps shipped in `walker.worlds` (SPEC 5 local grid inputs, SPEC 10 experiments).

Run ``python -m walker.worlds.build_maps`` (optionally ``--out DIR``) to rewrite every
``<name>.yaml`` + ``<name>.pgm`` beside this file; the output is byte-for-byte deterministic.

Each map is described in metres in its own map frame as a union of free rectangles (the rooms
and corridors a person can walk in) plus obstacle rectangles inside them (desks, pillars, a wall
with a door). Walls are every cell within `WALL_THICKNESS_M` (square neighbourhood) of the free
space that is not free itself, so rooms and corridors are closed, and corners are square. Cells
further out are unknown, as in a GMapping map. All geometry lies on the 0.05 m grid, so cell
boundaries fall exactly on the numbers below and hand-computed ranges hold.

The rollator is about 0.7 m wide and the controller inflates obstacles by 0.35 m (SPEC 5), so a
2.0 m corridor leaves a 1.3 m wide band for the robot's centre, a 1.8 m corridor 1.1 m, and a
0.9 m door 0.2 m.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from walker.core.messages import Pose2D
from walker.world.maps import OccupancyMap, load_map, save_map

RESOLUTION_M = 0.05
WALL_THICKNESS_M = 0.2
# Unknown band around the outer walls, so the image looks like a mapped building.
UNKNOWN_MARGIN_M = 0.5

Rect = tuple[float, float, float, float]  # (x_min, y_min, x_max, y_max), metres, map frame

# --- open_hall: an empty square hall centred on the map frame origin.
HALL_HALF_SIDE_M = 10.0  # free interior is [-10, 10] x [-10, 10]: 20 m x 20 m

# --- straight_wall: one long wall inside a closed hall.
WALL_FACE_X_M = 2.0  # the face towards -x; the wall occupies x in [2.0, 2.2]
WALL_HALF_LENGTH_M = 8.0  # wall spans y in [-8, 8]; 2 m gaps to the hall walls at y = +-10
STRAIGHT_HALL_HALF_SIDE_M = 10.0  # surrounding hall [-10, 10] x [-10, 10]

# --- t_junction: a stem along +x meets a crossing corridor along y.
CORRIDOR_WIDTH_M = 2.0  # stem and crossing corridor (free width between wall faces)
STEM_CENTRE_Y_M = 0.0
STEM_START_X_M = -6.0  # closed by an end wall whose face is at this x
JUNCTION_X_M = 2.0  # the stem's side walls end here: the junction opening begins
BRANCH_END_Y_M = 7.0  # end walls of the crossing corridor at y = +-7 (7 m from the stem axis)
# The crossing corridor's far wall faces the stem at x = JUNCTION_X_M + CORRIDOR_WIDTH_M = 4.0.

# --- crossroads: two corridors crossing at the origin.
CROSS_CORRIDOR_WIDTH_M = 2.0
CROSS_ARM_LENGTH_M = 7.0  # end walls at 7 m from the origin along +-x and +-y

# --- doorway: two rooms and a door between them.
ROOM_SIZE_M = 6.0  # each room is 6 m x 6 m
DOOR_WALL_X_M = 2.0  # face of the dividing wall in room A; it occupies x in [2.0, 2.2]
DOOR_WIDTH_M = 0.9  # clear opening, centred on y = DOOR_CENTRE_Y_M
DOOR_CENTRE_Y_M = 0.0
# Room A is x in [-4, 2], room B x in [2.2, 8.2]; both y in [-3, 3].

# --- lab: NTUA Robotics Lab (thesis Fig. 12), frame at the Experiments Space's lower-left corner.
EXPERIMENTS_SPACE: Rect = (0.0, 0.0, 6.0, 5.0)  # 6 m x 5 m, data collection and experiments
LAB_DIVIDER_X_M = 6.0  # wall between the spaces occupies x in [6.0, 6.2]
LAB_OPENING_M = 1.5  # opening in the divider, centred on y = LAB_OPENING_CENTRE_Y_M
LAB_OPENING_CENTRE_Y_M = 2.5
TEST_DRIVE_SPACE: Rect = (6.2, -1.5, 18.2, 6.5)  # 12 m x 8 m, larger and more realistic
LAB_DESKS: tuple[Rect, ...] = (
    (0.0, 4.2, 1.6, 5.0),  # desk against the top wall, left
    (3.0, 0.0, 4.6, 0.8),  # desk against the bottom wall
)
LAB_PILLARS: tuple[Rect, ...] = (
    (10.0, 4.3, 10.4, 4.7),  # 0.4 m square pillars, off the straight line from the opening
    (14.0, 0.3, 14.4, 0.7),
)

# --- corridor_obstacles: a 3 m corridor with boxes against alternate walls (slalom).
OBSTACLE_CORRIDOR: Rect = (0.0, -1.5, 16.0, 1.5)  # free 16 m x 3 m, centre line y = 0
CORRIDOR_BOXES: tuple[Rect, ...] = (
    (4.0, 0.1, 4.6, 1.5),  # 0.6 m x 1.4 m boxes, each leaving 1.6 m: the robot must weave
    (8.0, -1.5, 8.6, -0.1),
    (12.0, 0.1, 12.6, 1.5),
)

# --- corridor_end: a 1.8 m corridor closed by an end wall (walking into a dead end).
DEAD_END_CORRIDOR: Rect = (0.0, -0.9, 8.0, 0.9)  # free 8 m x 1.8 m; end wall face at x = 8

# --- corridor: a plain 2 m corridor, for people walking towards the rollator (SPEC 15).
PLAIN_CORRIDOR: Rect = (0.0, -1.0, 20.0, 1.0)  # free 20 m x 2 m, centre line y = 0

# --- pillar: a hall with one pillar on the x axis, straight ahead of a robot at the origin.
PILLAR_HALL: Rect = (-2.0, -5.0, 12.0, 5.0)  # free 14 m x 10 m
PILLAR: Rect = (4.0, -0.15, 4.3, 0.15)  # 0.3 m square, its face towards the origin at x = 4

# --- Tight spaces (SPEC 6.1). Clear door widths: 0.8 m is the accessible minimum (ISO 21542,
# ADA 404.2.3: 32 in), 0.9 m the common interior door (a 0.9 m leaf leaves about 0.8 m; the
# `doorway` map's 0.9 m is a generous frame). Room sizes follow Neufert's Architects' Data.
DOOR_80_WIDTH_M = 0.8  # doorway_80: the doorway map with the accessible-minimum opening

# narrow_corridor: a 1.0 m hallway (a dwelling's minimum is 0.9-1.0 m) between two rooms.
NARROW_ROOM_A: Rect = (-4.0, -2.0, 0.0, 2.0)
NARROW_CORRIDOR: Rect = (0.0, -0.5, 6.0, 0.5)  # free 6 m x 1.0 m, centre line y = 0
NARROW_ROOM_B: Rect = (6.0, -2.0, 10.0, 2.0)

# bathroom: a 2.4 m x 2.6 m bathroom entered from a hallway through a 0.8 m door, with a
# shower (0.9 m square, glass screen), a WC (0.4 m x 0.7 m pan and cistern) and a basin on a
# pedestal (0.5 m x 0.4 m); the user walks to the WC, which has 1.2 m clear in front.
BATH_HALL: Rect = (-3.0, -0.6, 0.0, 1.6)  # hallway, free 3 m x 2.2 m
BATH_ROOM: Rect = (0.2, -1.0, 2.6, 1.6)  # the bathroom, free 2.4 m x 2.6 m
BATH_DOOR: Rect = (0.0, 0.0, 0.2, 0.8)  # 0.8 m door through the 0.2 m wall at x = 0..0.2
BATH_FIXTURES: tuple[Rect, ...] = (
    (1.7, 0.7, 2.6, 1.6),  # shower, far corner
    (2.0, -1.0, 2.6, -0.6),  # WC against the far wall (pan towards -x), y -1.0..-0.6
    (0.2, -1.0, 0.7, -0.6),  # basin pedestal by the door wall
)

# kitchen: a galley kitchen, two 0.6 m deep counters with a 1.2 m aisle (Neufert's minimum
# between counters), 3.6 m long, entered through a 0.9 m door from a living room.
KITCHEN_LIVING: Rect = (-4.0, -2.0, 0.0, 2.0)
KITCHEN_DOOR: Rect = (0.0, -0.45, 0.2, 0.45)
KITCHEN_GALLEY: Rect = (0.2, -1.2, 3.8, 1.2)  # counters fill y beyond +-0.6
KITCHEN_COUNTERS: tuple[Rect, ...] = (
    (0.2, 0.6, 3.8, 1.2),
    (0.2, -1.2, 3.8, -0.6),
)

# office: a 4 m x 3.5 m office; a 1.6 m x 0.8 m desk and a 1.2 m x 0.45 m cabinet leave a
# 1.0 m passage to the window side, entered through a 0.9 m door.
OFFICE_CORRIDOR: Rect = (-3.0, -1.0, 0.0, 1.0)
OFFICE_DOOR: Rect = (0.0, -0.45, 0.2, 0.45)
OFFICE_ROOM: Rect = (0.2, -1.75, 4.2, 1.75)
OFFICE_FURNITURE: tuple[Rect, ...] = (
    (1.6, -1.75, 2.4, -0.15),  # desk, its long side along x = 1.6..2.4, y -1.75..-0.15
    (1.6, 0.85, 2.05, 1.75),  # cabinet against the top wall: 1.0 m passage y -0.15..0.85
)


@dataclass(frozen=True)
class Layout:
    """Free space and obstacles of one map, metres in the map frame."""

    free: tuple[Rect, ...]
    obstacles: tuple[Rect, ...] = ()


def _cells(value_m: float, origin_m: float) -> int:
    """Grid line index of a coordinate; geometry must lie on the grid."""
    n = (value_m - origin_m) / RESOLUTION_M
    if abs(n - round(n)) > 1e-6:
        raise ValueError(f"{value_m} m is not on the {RESOLUTION_M} m grid")
    return int(round(n))


def _fill(mask: NDArray[np.bool_], rects: Iterable[Rect], ox: float, oy: float) -> None:
    for x0, y0, x1, y1 in rects:
        mask[_cells(y0, oy):_cells(y1, oy), _cells(x0, ox):_cells(x1, ox)] = True


def _dilate(mask: NDArray[np.bool_], radius: int) -> NDArray[np.bool_]:
    """Cells within `radius` cells of a True cell (square neighbourhood)."""
    out = mask.copy()
    for shift in range(1, radius + 1):
        out[shift:] |= mask[:-shift]
        out[:-shift] |= mask[shift:]
    rows = out.copy()
    for shift in range(1, radius + 1):
        out[:, shift:] |= rows[:, :-shift]
        out[:, :-shift] |= rows[:, shift:]
    return out


def rasterise(layout: Layout) -> OccupancyMap:
    """Grid of a layout: walls around the free space, obstacles inside, unknown outside."""
    wall = round(WALL_THICKNESS_M / RESOLUTION_M)
    pad = WALL_THICKNESS_M + UNKNOWN_MARGIN_M
    x_min = min(r[0] for r in layout.free) - pad
    y_min = min(r[1] for r in layout.free) - pad
    x_max = max(r[2] for r in layout.free) + pad
    y_max = max(r[3] for r in layout.free) + pad
    # Rounded so the YAML shows the intended numbers, not float noise from the sums above.
    ox, oy = round(x_min, 6), round(y_min, 6)
    shape = (_cells(y_max, oy), _cells(x_max, ox))
    inside = np.zeros(shape, dtype=bool)
    _fill(inside, layout.free, ox, oy)
    obstacles = np.zeros(shape, dtype=bool)
    _fill(obstacles, layout.obstacles, ox, oy)
    walls = _dilate(inside, wall) & ~inside
    occupied = walls | (obstacles & inside)
    unknown = ~inside & ~occupied
    return OccupancyMap(occupied=occupied, unknown=unknown, resolution_m=RESOLUTION_M,
                        origin=Pose2D(ox, oy, 0.0))


def open_hall() -> Layout:
    h = HALL_HALF_SIDE_M
    return Layout(free=((-h, -h, h, h),))


def straight_wall() -> Layout:
    h = STRAIGHT_HALL_HALF_SIDE_M
    wall = (WALL_FACE_X_M, -WALL_HALF_LENGTH_M, WALL_FACE_X_M + WALL_THICKNESS_M,
            WALL_HALF_LENGTH_M)
    return Layout(free=((-h, -h, h, h),), obstacles=(wall,))


def t_junction() -> Layout:
    half = CORRIDOR_WIDTH_M / 2
    stem = (STEM_START_X_M, STEM_CENTRE_Y_M - half, JUNCTION_X_M, STEM_CENTRE_Y_M + half)
    cross = (JUNCTION_X_M, STEM_CENTRE_Y_M - BRANCH_END_Y_M, JUNCTION_X_M + CORRIDOR_WIDTH_M,
             STEM_CENTRE_Y_M + BRANCH_END_Y_M)
    return Layout(free=(stem, cross))


def crossroads() -> Layout:
    half, arm = CROSS_CORRIDOR_WIDTH_M / 2, CROSS_ARM_LENGTH_M
    return Layout(free=((-arm, -half, arm, half), (-half, -arm, half, arm)))


def doorway() -> Layout:
    return _doorway(DOOR_WIDTH_M)


def _doorway(width_m: float) -> Layout:
    half_room = ROOM_SIZE_M / 2
    room_a = (DOOR_WALL_X_M - ROOM_SIZE_M, -half_room, DOOR_WALL_X_M, half_room)
    room_b_x0 = DOOR_WALL_X_M + WALL_THICKNESS_M
    room_b = (room_b_x0, -half_room, room_b_x0 + ROOM_SIZE_M, half_room)
    divider = (DOOR_WALL_X_M, -half_room, room_b_x0, half_room)
    jamb_low = DOOR_CENTRE_Y_M - width_m / 2
    jamb_high = DOOR_CENTRE_Y_M + width_m / 2
    wall_below = (DOOR_WALL_X_M, -half_room, room_b_x0, jamb_low)
    wall_above = (DOOR_WALL_X_M, jamb_high, room_b_x0, half_room)
    # The divider's footprint counts as inside so the outer walls enclose both rooms at once.
    return Layout(free=(room_a, divider, room_b), obstacles=(wall_below, wall_above))


def lab() -> Layout:
    ex = EXPERIMENTS_SPACE
    lo = LAB_OPENING_CENTRE_Y_M - LAB_OPENING_M / 2
    hi = LAB_OPENING_CENTRE_Y_M + LAB_OPENING_M / 2
    opening = (LAB_DIVIDER_X_M, lo, LAB_DIVIDER_X_M + WALL_THICKNESS_M, hi)
    if not (ex[2] == LAB_DIVIDER_X_M and TEST_DRIVE_SPACE[0] == opening[2]
            and ex[1] <= lo and hi <= ex[3]):
        raise ValueError("lab: the opening must join the Experiments and Test-Drive Spaces")
    return Layout(free=(ex, opening, TEST_DRIVE_SPACE), obstacles=LAB_DESKS + LAB_PILLARS)


def corridor_obstacles() -> Layout:
    return Layout(free=(OBSTACLE_CORRIDOR,), obstacles=CORRIDOR_BOXES)


def corridor_end() -> Layout:
    return Layout(free=(DEAD_END_CORRIDOR,))


def corridor() -> Layout:
    return Layout(free=(PLAIN_CORRIDOR,))


def pillar() -> Layout:
    return Layout(free=(PILLAR_HALL,), obstacles=(PILLAR,))


def doorway_80() -> Layout:
    return _doorway(DOOR_80_WIDTH_M)


def narrow_corridor() -> Layout:
    return Layout(free=(NARROW_ROOM_A, NARROW_CORRIDOR, NARROW_ROOM_B))


def bathroom() -> Layout:
    return Layout(free=(BATH_HALL, BATH_DOOR, BATH_ROOM), obstacles=BATH_FIXTURES)


def kitchen() -> Layout:
    return Layout(free=(KITCHEN_LIVING, KITCHEN_DOOR, KITCHEN_GALLEY),
                  obstacles=KITCHEN_COUNTERS)


def office() -> Layout:
    return Layout(free=(OFFICE_CORRIDOR, OFFICE_DOOR, OFFICE_ROOM), obstacles=OFFICE_FURNITURE)


MAPS: dict[str, Callable[[], Layout]] = {
    "open_hall": open_hall,
    "straight_wall": straight_wall,
    "t_junction": t_junction,
    "crossroads": crossroads,
    "doorway": doorway,
    "lab": lab,
    "corridor_obstacles": corridor_obstacles,
    "corridor_end": corridor_end,
    "corridor": corridor,
    "pillar": pillar,
    "doorway_80": doorway_80,
    "narrow_corridor": narrow_corridor,
    "bathroom": bathroom,
    "kitchen": kitchen,
    "office": office,
}


def build_all(out_dir: Path) -> list[Path]:
    """Write every map as YAML + PGM into out_dir; returns the YAML paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, layout in MAPS.items():
        occ_map = rasterise(layout())
        path = out_dir / f"{name}.yaml"
        save_map(occ_map, path, comment=(
            f"{name}: generated by `python -m walker.worlds.build_maps`; edit that script, "
            "not this file.\nSee README.md in this folder for the frame and suggested poses."
        ))
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Regenerate the maps shipped with walker.")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent,
                        help="output folder (default: the walker.worlds package folder)")
    args = parser.parse_args(argv)
    for path in build_all(args.out):
        m = load_map(path)
        h, w = m.shape
        print(f"{path}: {w}x{h} cells, {m.width_m:g} m x {m.height_m:g} m, "
              f"origin ({m.origin.x_m:g}, {m.origin.y_m:g})")


if __name__ == "__main__":
    main()

