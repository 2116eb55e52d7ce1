"""The run figure of `walker sim --plot` (SPEC 17.3): what a person looks for in a run.

Left, the map around the run: the true path coloured by state, the robot's footprint every
`FOOTPRINT_EVERY_S`, the scenario's goal regions (the success exit highlighted), the clusters
of the controller's snapshots, where collisions began and near misses started, and the people
(SPEC 15). Right, over time with the controller state as shaded bands: handle force and
torque, speeds, yaw rates and the ground-truth clearance.

The footprint drawn is the body's: the rectangle enclosing the shapes that can touch a wall
(frame box, handle posts and grips, `body_rectangle`), on which collisions and the clearance
are measured. The shield's footprint is the controller's belief about the same body; the
simulator widens it to enclose these shapes (`walker.sim.rollator_params.controller_config`),
so with the default configuration both are the same rectangle, and a larger configured shield
would overstate the body.

Everything drawn is read from the result; the only arithmetic is locating events on the path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker.core.bundle import path_length, path_points
from walker.viz.plotting import LEVEL_COLOURS, draw_map, pyplot, to_map

FOOTPRINT_EVERY_S = 2.0
"""Time between two footprint outlines along the path, s."""
FOOTPRINT_MIN_MOVE_M = 0.05
FOOTPRINT_MIN_TURN_RAD = 0.05
MAP_MARGIN_M = 2.0
"""Free space shown around the path, the start and the goal regions, m (`map_extent`)."""

STATE_COLOURS = {"normal": "tab:green", "observing": "gold", "assistive": "tab:purple",
                 "idle": "tab:red"}
PERSON_COLOUR = "tab:cyan"
BOX_COLOUR = "tab:brown"
EXIT_COLOUR = "tab:green"
GOAL_COLOUR = "0.35"
FOOTPRINT_COLOUR = "0.45"
SELECTED_COLOUR = "magenta"
NEAR_MISS_COLOUR = "darkorange"
COLLISION_COLOUR = "red"
BAND_ALPHA = 0.15


# ---- what to draw where (pure) -------------------------------------------------------------
def body_rectangle(params: Any) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) in the robot frame, m: the rectangle enclosing the frame's
    collision box, the handle posts and the grips of a `RollatorParams` (module doc). Wheels,
    seat and lidar lie inside the frame's footprint."""
    (cx, cy, _), (sx, sy, _) = params.frame_center_m, params.frame_size_m
    hx, d = params.handle_x_m, params.handle_offset_m
    post_x, post_y = params.post_size_m
    grip_rear = hx - params.grip_length_m  # the grip runs backwards from the sensor
    side = d + max(post_y / 2, params.grip_radius_m)
    return (min(cx - sx / 2, hx - post_x / 2, grip_rear), max(cx + sx / 2, hx + post_x / 2),
            min(cy - sy / 2, -side), max(cy + sy / 2, side))


def rectangle_corners(rect: tuple[float, float, float, float]) -> NDArray[np.float64]:
    """The four corners (4, 2) of an (x_min, x_max, y_min, y_max) rectangle, anticlockwise."""
    x0, x1, y0, y1 = rect
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def footprint_indices(t: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64],
                      yaw: NDArray[np.float64], every_s: float = FOOTPRINT_EVERY_S) -> list[int]:
    """Trace indices at which to draw the footprint: the first sample, one every `every_s`
    and the last, leaving out poses that barely differ from the previous one drawn (a robot
    standing still would otherwise darken one outline many times over)."""
    if t.size == 0:
        return []
    ticks = np.floor((t - t[0]) / every_s)
    wanted = [0, *np.flatnonzero(np.diff(ticks) > 0) + 1, t.size - 1]
    kept = [0]
    for i in wanted[1:]:
        j = kept[-1]
        moved = math.hypot(x[i] - x[j], y[i] - y[j])
        turned = abs(math.remainder(yaw[i] - yaw[j], math.tau))
        if i != j and (moved >= FOOTPRINT_MIN_MOVE_M or turned >= FOOTPRINT_MIN_TURN_RAD):
            kept.append(int(i))
    return kept


def episode_starts(t: NDArray[np.float64], values: NDArray[np.float64],
                   threshold: float) -> NDArray[np.float64]:
    """Times at which `values` drops below `threshold`, a first sample below included: the
    episodes `walker.sim.metrics.episodes_below` counts (inf is never below)."""
    below = np.asarray(values, dtype=np.float64) < threshold
    if below.size == 0:
        return np.empty(0)
    start = below & ~np.concatenate(([False], below[:-1]))
    return np.asarray(t, dtype=np.float64)[start]


def pose_at(trace: dict[str, NDArray[np.float64]],
            times: NDArray[np.float64]) -> NDArray[np.float64]:
    """The true pose (n, 3) at `times`, interpolated on the trace (yaw unwrapped first);
    times outside the trace get its first or last pose."""
    t = trace["t"]
    return np.stack([np.interp(times, t, trace["x"]), np.interp(times, t, trace["y"]),
                     np.interp(times, t, np.unwrap(trace["yaw"]))], axis=1)


def state_runs(t: NDArray[np.float64], states: NDArray[np.float64],
               period_s: float) -> list[tuple[float, float, int]]:
    """(start_s, end_s, state index) of each run of one state; a run lasts until the next
    one begins, the last one for one period past the final sample."""
    if t.size == 0:
        return []
    s = np.asarray(states).astype(int)
    begin = np.flatnonzero(np.concatenate(([True], s[1:] != s[:-1])))
    ends = [*t[begin[1:]], t[-1] + period_s]
    return [(float(t[b]), float(e), int(s[b])) for b, e in zip(begin, ends, strict=True)]


def map_extent(xy: NDArray[np.float64], start: tuple[float, ...],
               boxes: Sequence[tuple[float, float, float, float]],
               map_corners: NDArray[np.float64],
               margin_m: float = MAP_MARGIN_M) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the map region to show, m.

    The bounding box of the path `xy` (n, 2), the start and the goal regions' `boxes`
    (x_min, y_min, x_max, y_max), grown by `margin_m` on every side (the walls a person judges
    the path against are within it), then clipped to the map's bounding box `map_corners`
    (4, 2); if nothing of it were left on the map, unclipped.
    """
    pts = [np.asarray(xy, dtype=np.float64).reshape(-1, 2), np.array([start[:2]], dtype=float)]
    pts += [np.array([[x0, y0], [x1, y1]], dtype=float) for x0, y0, x1, y1 in boxes]
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0) - margin_m, allp.max(axis=0) + margin_m
    mlo, mhi = map_corners.min(axis=0), map_corners.max(axis=0)
    clo, chi = np.maximum(lo, mlo), np.minimum(hi, mhi)
    if not np.all(chi > clo):
        clo, chi = lo, hi
    return float(clo[0]), float(chi[0]), float(clo[1]), float(chi[1])


def level_name(index: int, n_levels: int, radius_m: float) -> str:
    """Legend name of a planning level: near (first) and far (last), as SPEC 5 calls them."""
    if n_levels == 1:
        kind = "level"
    elif index == 0:
        kind = "near level"
    elif index == n_levels - 1:
        kind = "far level"
    else:
        kind = f"level {index + 1}"
    return f"{kind} clusters (R={radius_m:g} m)"


# ---- the map panel ---------------------------------------------------------------------------
def draw_goals(ax: Any, scenario: Any, reached: str | None) -> None:
    """Goal regions as rectangles with their names; the success exit filled and named so."""
    from matplotlib.patches import Rectangle

    exit_name = scenario.success.exit
    for name, g in scenario.goals.items():
        is_exit = name == exit_name
        colour = EXIT_COLOUR if is_exit else GOAL_COLOUR
        ax.add_patch(Rectangle(
            (g.x_min, g.y_min), g.x_max - g.x_min, g.y_max - g.y_min, gid="exit" if is_exit
            else "goal", facecolor=colour, alpha=0.22 if is_exit else 0.08, edgecolor=colour,
            lw=1.6 if is_exit else 1.0, ls="-" if is_exit else "--", zorder=1,
            label="exit region (success)" if is_exit else "other goal region"))
        text = f"exit: {name}" if is_exit else name
        if name == reached:
            text += " (reached)"
        ax.text(g.x_min + 0.1, g.y_max - 0.1, text, fontsize=7, va="top", color=colour,
                weight="bold" if is_exit else "normal", zorder=6,
                bbox={"facecolor": "white", "alpha": 0.7, "lw": 0, "pad": 1})


def draw_path(ax: Any, trace: dict[str, NDArray[np.float64]], start: tuple[float, ...]) -> None:
    """The true path: a thin line with dots coloured by state; the start (where the scenario
    placed the robot, so a run without a trace shows it too) and the end marked."""
    from walker.core.record import STATES

    ax.plot(start[0], start[1], "o", ms=6, mfc="white", mec="black", zorder=7, label="start")
    x, y = trace["x"], trace["y"]
    if x.size == 0:
        return
    ax.plot(x, y, color="black", lw=0.7, alpha=0.8, zorder=3, label="true path (dots: state)")
    states = trace["state"].astype(int)
    for i, name in enumerate(STATES):
        sel = states == i
        if sel.any():
            ax.scatter(x[sel], y[sel], s=2, color=STATE_COLOURS[name], zorder=3)
    ax.plot(x[-1], y[-1], "s", ms=5, color="black", zorder=7,
            label=f"end (t={trace['t'][-1]:.1f} s)")


def draw_footprints(ax: Any, trace: dict[str, NDArray[np.float64]],
                    corners: NDArray[np.float64]) -> None:
    """The body's outline at the poses of `footprint_indices`, light."""
    from matplotlib.patches import Polygon

    t, x, y, yaw = trace["t"], trace["x"], trace["y"], trace["yaw"]
    for n, i in enumerate(footprint_indices(t, x, y, yaw)):
        ax.add_patch(Polygon(to_map(corners, x[i], y[i], yaw[i]), closed=True, fill=False,
                             edgecolor=FOOTPRINT_COLOUR, lw=0.6, alpha=0.8, zorder=2,
                             gid="footprint",
                             label=f"footprint every {FOOTPRINT_EVERY_S:g} s" if n == 0
                             else None))


def draw_events(ax: Any, poses: NDArray[np.float64], corners: NDArray[np.float64], *,
                colour: str, marker: str, gid: str, label: str) -> None:
    """One kind of event (collision starts, near-miss starts): a marker at the robot's
    position and its footprint outline there, so one sees which side came close."""
    from matplotlib.patches import Polygon

    if poses.size == 0:
        return
    ax.plot(poses[:, 0], poses[:, 1], marker, ls="none", ms=8, mew=1.8, mfc="none",
            color=colour, zorder=8, gid=gid, label=f"{label} ({len(poses)})")
    for x, y, yaw in poses:
        ax.add_patch(Polygon(to_map(corners, x, y, yaw), closed=True, fill=False,
                             edgecolor=colour, lw=1.2, zorder=4, gid=f"{gid}_footprint"))


def draw_clusters(ax: Any, snapshots: Any) -> None:
    """Each snapshot's cluster paths coloured by level, and its selected cluster dashed
    (plugged controllers have neither; SPEC 16)."""
    labelled: set[str] = set()

    def once(name: str) -> str | None:
        if name in labelled:
            return None
        labelled.add(name)
        return name

    for (x, y, yaw), rec in snapshots:
        n = len(rec.levels)
        for li, level in enumerate(rec.levels):
            for c in level.clusters:
                pts = cluster_points(c, x, y, yaw)
                ax.plot(pts[:, 0], pts[:, 1], color=LEVEL_COLOURS[li % len(LEVEL_COLOURS)],
                        lw=0.8, alpha=0.6, zorder=2,
                        label=once(level_name(li, n, level.radius_m)))
        sel = rec.selected
        if sel is not None:
            pts = cluster_points(sel, x, y, yaw)
            ax.plot(pts[:, 0], pts[:, 1], color=SELECTED_COLOUR, lw=1.6, alpha=0.8, ls="--",
                    zorder=2, label=once("selected cluster"))


def cluster_points(cluster: Any, x: float, y: float, yaw: float) -> NDArray[np.float64]:
    """A cluster's path (30, 2) in the map frame, from a robot at (x, y, yaw)."""
    s = np.linspace(0, path_length(cluster.phi_rad, cluster.level_radius_m), 30)
    return to_map(path_points(cluster.phi_rad, cluster.level_radius_m, s), x, y, yaw)


def draw_people(ax: Any, result: Any) -> None:
    """People's tracks (SPEC 15): a line per person, a dot every second, their body where the
    run ended; boxes that appeared, labelled with the time they did."""
    from matplotlib.patches import Circle, Polygon

    people = getattr(result, "people", None) or {}
    xy = people.get("xy")
    if xy is not None and xy.size:
        t = people["t"]
        every = np.flatnonzero(np.diff(np.floor(t), prepend=-1.0) > 0)
        radius = float(getattr(result, "person_radius_m", 0.23))
        for i in range(xy.shape[1]):
            track = xy[:, i, :]
            ax.plot(track[:, 0], track[:, 1], color=PERSON_COLOUR, lw=1.0, alpha=0.8,
                    label="people" if i == 0 else None)
            ax.scatter(track[every, 0], track[every, 1], s=4, color=PERSON_COLOUR)
            ax.add_patch(Circle(tuple(track[-1]), radius, fill=False, color=PERSON_COLOUR))
    for spec in getattr(result.scenario, "obstacles", ()):
        sx, sy, _ = spec.extent_m
        corners = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2
        pts = to_map(corners, float(spec.center[0]), float(spec.center[1]), spec.yaw_rad)
        ax.add_patch(Polygon(pts, closed=True, color=BOX_COLOUR, alpha=0.6))
        ax.annotate(f"box at {spec.at_s:g} s", tuple(pts[2]), fontsize=7, color=BOX_COLOUR)


def event_poses(result: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(collision starts, near-miss starts), each (n, 3) true poses; empty without a trace."""
    from walker.sim.metrics import NEAR_MISS_M

    tr = result.trace
    if tr["t"].size == 0:
        return np.empty((0, 3)), np.empty((0, 3))
    starts = np.array(getattr(result, "collision_starts", ()), dtype=float).reshape(-1, 3)
    hits = np.column_stack([starts[:, 1:], pose_at(tr, starts[:, 0])[:, 2]])  # recorded x, y
    c = result.clearance
    near = (episode_starts(c["t"], c["clearance_m"], NEAR_MISS_M) if c.get("t") is not None
            else np.empty(0))
    return hits, pose_at(tr, near)


def map_panel(ax: Any, result: Any, corners: NDArray[np.float64]) -> None:
    """The map around the run (module doc)."""
    tr = result.trace
    sc = result.scenario
    fused = bool(getattr(sc, "fuse_map", False))
    draw_map(ax, result.occ_map, fused=fused)
    draw_goals(ax, sc, result.outcome.exit)
    draw_footprints(ax, tr, corners)
    draw_clusters(ax, result.snapshots)
    draw_path(ax, tr, sc.start)
    hits, near = event_poses(result)
    draw_events(ax, near, corners, colour=NEAR_MISS_COLOUR, marker="o", gid="near_miss",
                label="near miss starts (< 0.15 m)")
    draw_events(ax, hits, corners, colour=COLLISION_COLOUR, marker="X", gid="collision",
                label="collision starts")
    draw_people(ax, result)
    xy = np.stack([tr["x"], tr["y"]], axis=1)
    boxes = [(g.x_min, g.y_min, g.x_max, g.y_max) for g in sc.goals.values()]
    x0, x1, y0, y1 = map_extent(xy, sc.start, boxes, result.occ_map.corners_m)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, map frame)")
    ax.set_ylabel("y (m, map frame)")
    ax.set_title(map_title(result, fused), fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.07), ncol=3, fontsize=7,
              markerscale=1.0, frameon=False)


def map_title(result: Any, fused: bool) -> str:
    """Scenario, seed, controller and outcome; the safety counts; how the run ended."""
    o, sc = result.outcome, result.scenario
    verdict = "success" if o.success else "failed"
    s = o.safety
    clearance = (f"{s.min_clearance_m:.2f} m" if math.isfinite(s.min_clearance_m)
                 else f"> {s.clearance_search_m:g} m")
    lines = [f"{sc.name} (seed {result.seed}, {result.controller}): {verdict}",
             f"collisions {s.collisions}, near misses {s.near_misses}, "
             f"min clearance {clearance}; clusters every second and at state changes"]
    if result.sim_time_s < sc.duration_s - 0.05:
        lines.append(f"the run ended at {result.sim_time_s:.1f} s of {sc.duration_s:g} s")
    if fused:
        lines.append("the static map (blue) is fused into the local grid (SPEC 7)")
    return "\n".join(lines)


# ---- the time panels -------------------------------------------------------------------------
def draw_state_bands(ax: Any, runs: list[tuple[float, float, int]]) -> None:
    """The controller state as shaded bands behind a time series."""
    from walker.core.record import STATES

    for start, end, s in runs:
        ax.axvspan(start, end, color=STATE_COLOURS[STATES[s]], alpha=BAND_ALPHA, lw=0,
                   zorder=0, gid="state_band")


def state_legend(fig: Any) -> None:
    """One legend for the state colours of the bands and of the path's dots."""
    from matplotlib.patches import Patch

    from walker.core.record import STATES

    handles = [Patch(color=STATE_COLOURS[n], alpha=0.5, label=n) for n in STATES]
    fig.legend(handles=handles, loc="outside upper right", ncol=len(handles), fontsize=8,
               title="controller state (bands, path dots)", title_fontsize=8)


def clearance_panel(ax: Any, result: Any, hits_t: NDArray[np.float64]) -> None:
    """Ground-truth clearance to walls (and people), the near-miss line and the events."""
    from walker.sim.metrics import NEAR_MISS_M

    c = result.clearance
    t, m = c.get("t", np.empty(0)), c.get("clearance_m", np.empty(0))
    # inf means no wall within the search radius: a gap, not a value.
    ax.plot(t, np.where(np.isfinite(m), m, np.nan), color="black", lw=1.0, label="walls")
    people = getattr(result, "people", None) or {}
    if people.get("clearance_t") is not None and people["clearance_t"].size:
        pm = people["clearance_m"]
        ax.plot(people["clearance_t"], np.where(np.isfinite(pm), pm, np.nan),
                color=PERSON_COLOUR, lw=1.0, label="people")
    ax.axhline(NEAR_MISS_M, color=NEAR_MISS_COLOUR, ls="--", lw=1.0,
               label=f"near miss below {NEAR_MISS_M:g} m")
    near = episode_starts(t, m, NEAR_MISS_M)
    if near.size:
        ax.plot(near, np.interp(near, t, m), "o", mfc="none", color=NEAR_MISS_COLOUR, ms=6,
                gid="near_miss_t", label="near miss starts")
    if hits_t.size:
        ax.plot(hits_t, np.zeros_like(hits_t), "X", color=COLLISION_COLOUR, ms=7,
                gid="collision_t", label="collision starts")
    ax.set_ylim(bottom=min(0.0, float(np.nanmin(m, initial=0.0))) - 0.02,
                top=result.outcome.safety.clearance_search_m * 1.05)
    ax.set_ylabel("clearance (m)")


def time_panels(fig: Any, grid: Any, result: Any) -> list[Any]:
    """Force and torque, speeds, yaw rates and clearance over time, state bands behind."""
    from walker.sim.harness import CONTROL_HZ

    tr = result.trace
    t = tr["t"]
    axes = [fig.add_subplot(grid[0, 1])]
    axes += [fig.add_subplot(grid[i, 1], sharex=axes[0]) for i in (1, 2, 3)]
    ax_f, ax_v, ax_w, ax_c = axes
    ax_f.plot(t, tr["force"], label="F_h (N)")
    ax_f.plot(t, tr["torque"], label="tau_h (N·m)")
    ax_f.set_ylabel("F_h (N), tau_h (N·m)")
    ax_v.plot(t, tr["u_d"], label="u_d admittance")
    ax_v.plot(t, tr["u_cmd"], "--", label="u_cmd command")
    ax_v.plot(t, tr["v_true"], ":", label="v real")
    ax_v.set_ylabel("speed (m/s)")
    ax_w.plot(t, tr["omega_d"], label="omega_d admittance")
    ax_w.plot(t, tr["omega_cmd"], "--", label="omega_cmd command")
    ax_w.plot(t, tr["omega_true"], ":", label="omega real")
    ax_w.set_ylabel("yaw rate (rad/s)")
    hits_t = np.array([h[0] for h in getattr(result, "collision_starts", ())], dtype=float)
    clearance_panel(ax_c, result, hits_t)
    runs = state_runs(t, tr["state"], 1.0 / CONTROL_HZ)
    for ax in axes:
        draw_state_bands(ax, runs)
        ax.set_xlabel("t (s)", fontsize=8, labelpad=1)
        ax.grid(alpha=0.3)
        # Above the panel (right, clear of a tick multiplier), so no legend hides a curve
        # or an event marker.
        ax.legend(fontsize=6.5, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=5,
                  frameon=False, borderaxespad=0.1, handlelength=1.5)
    # The whole run, from the reset on (the trace begins after the tare).
    ax_f.set_xlim(0.0, max(result.sim_time_s, float(t[-1]) if t.size else 0.0, 0.1))
    return axes


def run_figure(result: Any, rollator: Any | None = None) -> Any:
    """The run figure of a `walker.sim.harness.RunResult`, as an open matplotlib Figure.

    Args:
        result: the run.
        rollator: the `RollatorParams` the run simulated (the defaults if None), for the
            footprint.
    """
    from walker.sim.rollator_params import RollatorParams

    plt = pyplot()
    corners = rectangle_corners(body_rectangle(rollator or RollatorParams()))
    fig = plt.figure(figsize=(14, 9), layout="constrained")
    grid = fig.add_gridspec(4, 2, width_ratios=(1.15, 1.0))
    map_panel(fig.add_subplot(grid[:, 0]), result, corners)
    time_panels(fig, grid, result)
    state_legend(fig)
    return fig
