"""Figures in the style of the thesis (figs. 3-4, 31-37): map, paths, clusters, shared path.

matplotlib is imported here only, lazily, so the core never needs it (the `plot` extra).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from walker.core.bundle import path_length, path_points
from walker.errors import InputError

if TYPE_CHECKING:
    from walker.world.plan_cycle import PlanReport

LEVEL_COLOURS = ("tab:orange", "tab:blue", "tab:purple", "tab:olive")


PLOT_FORMATS = ("png", "pdf", "svg", "jpg", "jpeg", "eps", "ps", "tif", "tiff")


def check_plot_path(path: str | Path) -> Path:
    """Refuse, before any work, a figure path whose folder is missing or format unknown."""
    out = Path(path)
    ext = out.suffix.lower().lstrip(".")
    if ext not in PLOT_FORMATS:
        raise InputError(
            f"--plot {out}: unknown figure format {out.suffix or '(none)'!r}; use one of "
            + ", ".join("." + f for f in PLOT_FORMATS)
        )
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"--plot {out}: folder {folder} does not exist")
    return out


def pyplot() -> Any:
    """matplotlib.pyplot with a file-only backend, or a clear error naming the extra."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ModuleNotFoundError:
        raise InputError(
            "plotting needs matplotlib: pip install 'walker[plot]'"
        ) from None
    return plt


def to_map(points: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """Robot-frame points (n, 2) into the map frame of a robot at (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([x + c * points[:, 0] - s * points[:, 1],
                     y + s * points[:, 0] + c * points[:, 1]], axis=1)


def map_image_transform(ax: Any, origin: Any) -> Any:
    """Transform that puts a map image, drawn at its unrotated extent from the origin corner,
    where the map is: rotated by the origin's yaw about that corner (map_server's
    `origin: [x, y, yaw]`). Without a yaw it is the axes' data transform itself."""
    if origin.yaw_rad == 0.0:
        return ax.transData
    from matplotlib.transforms import Affine2D

    return Affine2D().rotate_around(origin.x_m, origin.y_m, origin.yaw_rad) + ax.transData


def draw_map(ax: Any, occ_map: Any, fused: bool = False) -> None:
    """Occupied cells in black, unknown in grey, in map coordinates (rotated by the origin's yaw).

    With `fused`, the occupied cells are drawn in blue and labelled: the controller gets them
    as obstacles besides its scan (static-map fusion, SPEC 7).
    """
    img = np.full((*occ_map.occupied.shape, 3), 1.0)
    img[occ_map.unknown] = 0.8
    img[occ_map.occupied] = (0.1, 0.25, 0.8) if fused else (0.0, 0.0, 0.0)
    o = occ_map.origin
    extent = (o.x_m, o.x_m + occ_map.width_m, o.y_m, o.y_m + occ_map.height_m)
    ax.imshow(img, origin="lower", extent=extent, interpolation="nearest",
              transform=map_image_transform(ax, o))
    if fused:  # a legend entry for the cells (imshow has none)
        ax.plot([], [], "s", color=(0.1, 0.25, 0.8), ms=2,
                label="static map, fused into the local grid")


def draw_cluster_paths(ax: Any, plan: Any, pose: Any) -> None:
    """Sampled paths cut at their first collision, coloured by level; cluster paths bold."""
    bundles = plan.grid.geometry.bundles
    for li, (bundle, level) in enumerate(zip(bundles, plan.levels, strict=False)):
        colour = LEVEL_COLOURS[li % len(LEVEL_COLOURS)]
        for p in range(bundle.n_paths):
            n = int(bundle.n_samples[p])
            keep = bundle.arclength_m[p, :n] <= level.reach_m[p] + 1e-9
            pts = to_map(bundle.points_m[p, :n][keep], pose.x_m, pose.y_m, pose.yaw_rad)
            ax.plot(pts[:, 0], pts[:, 1], color=colour if level.free[p] else "0.6",
                    lw=0.6, alpha=0.6 if level.free[p] else 0.4)
        for c in level.clusters:
            s = np.linspace(0, path_length(c.phi_rad, c.level_radius_m), 60)
            pts = to_map(path_points(c.phi_rad, c.level_radius_m, s),
                         pose.x_m, pose.y_m, pose.yaw_rad)
            ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=2.2,
                    label=f"cluster R={c.level_radius_m:g} m, "
                          f"phi={math.degrees(c.phi_rad):+.0f} deg")


def draw_robot(ax: Any, pose: Any, length: float = 0.5) -> None:
    """The robot frame: x (red) and y (green) axes at the rotation axis."""
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    ax.arrow(pose.x_m, pose.y_m, length * c, length * s, color="red", width=0.02, zorder=5)
    ax.arrow(pose.x_m, pose.y_m, -length * s, length * c, color="green", width=0.02, zorder=5)


def plot_plan(report: PlanReport, path: str | Path) -> Path:
    """Write the planning figure of a `walker plan` report to `path` (PNG, PDF, SVG)."""
    plt = pyplot()
    fig = plan_figure(report)
    out = Path(path)
    try:
        fig.savefig(out, dpi=120)
    finally:
        plt.close(fig)
    return out


def plan_figure(report: PlanReport) -> Any:
    """The planning figure of a `walker plan` report, as an open matplotlib Figure.

    The map is drawn where it lies in the map frame, rotated by its origin's yaw
    (`draw_map`); paths, scan returns and the robot are in map coordinates around the pose.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 8))
    pose = report.pose
    draw_map(ax, report.occ_map)
    hits = np.isfinite(report.scan.ranges)
    if hits.any():
        from walker.core.grid import scan_endpoints

        pts = to_map(scan_endpoints(report.scan, report.plan.grid.geometry.config),
                     pose.x_m, pose.y_m, pose.yaw_rad)
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color="tab:red", label="scan returns")
    draw_cluster_paths(ax, report.plan, pose)
    sel = report.plan.selected
    if sel is not None:
        s = np.linspace(0, path_length(sel.phi_rad, sel.level_radius_m), 60)
        pts = to_map(path_points(sel.phi_rad, sel.level_radius_m, s), pose.x_m, pose.y_m,
                     pose.yaw_rad)
        ax.plot(pts[:, 0], pts[:, 1], color="tab:green", lw=4, alpha=0.7, label="selected cluster")
        phi_s = report.angular.phi_shared
        if report.plan.state == "normal" and abs(phi_s) < math.pi / 2:
            R = sel.level_radius_m
            s = np.linspace(0, path_length(phi_s, R), 60)
            pts = to_map(path_points(phi_s, R, s), pose.x_m, pose.y_m, pose.yaw_rad)
            ax.plot(pts[:, 0], pts[:, 1], "--", color="black", lw=2,
                    label=f"shared path (alpha={report.angular.alpha:.2f})")
    draw_robot(ax, pose)
    r = max(lv.radius_m for lv in report.plan.levels) + 1.0
    ax.set_xlim(pose.x_m - r, pose.x_m + r)
    ax.set_ylim(pose.y_m - r, pose.y_m + r)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"state: {report.plan.state}, damping {report.damping_ns_per_m:.2f} N·s/m")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    return fig




STATE_COLOURS = {"normal": "tab:green", "observing": "gold", "assistive": "tab:purple",
                 "idle": "tab:red"}


PERSON_COLOUR = "tab:cyan"
BOX_COLOUR = "tab:brown"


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


def plot_run(result: Any, path: str | Path) -> Path:
    """The thesis' run figure for a `walker sim` result: trajectory with cluster snapshots on the
    map (and the people's tracks and appearing boxes, SPEC 15), force and torque, and velocities
    (admittance vs command vs real) over time."""
    from walker.core.record import STATES

    plt = pyplot()
    tr = result.trace
    fig = plt.figure(figsize=(13, 8))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.1, 1.0))
    ax_map = fig.add_subplot(grid[:, 0])
    fused = bool(getattr(result.scenario, "fuse_map", False))
    draw_map(ax_map, result.occ_map, fused=fused)
    states = tr["state"].astype(int)
    for i, name in enumerate(STATES):
        sel = states == i
        if sel.any():
            ax_map.scatter(tr["x"][sel], tr["y"][sel], s=2, color=STATE_COLOURS[name], label=name)
    for pose, rec in result.snapshots:
        x, y, yaw = pose
        for li, level in enumerate(rec.levels):
            for c in level.clusters:
                s = np.linspace(0, path_length(c.phi_rad, c.level_radius_m), 30)
                pts = to_map(path_points(c.phi_rad, c.level_radius_m, s), x, y, yaw)
                ax_map.plot(pts[:, 0], pts[:, 1], color=LEVEL_COLOURS[li % 4], lw=0.8, alpha=0.6)
    draw_people(ax_map, result)
    pad = 1.5
    ax_map.set_xlim(tr["x"].min() - pad - 2, tr["x"].max() + pad + 2)
    ax_map.set_ylim(tr["y"].min() - pad - 2, tr["y"].max() + pad + 2)
    ax_map.set_aspect("equal")
    note = "; the static map (blue) is fused into the local grid (SPEC 7)" if fused else ""
    ax_map.set_title(f"{result.scenario.name} (seed {result.seed}): trajectory, clusters every "
                     f"second and at state changes{note}", fontsize=9, wrap=True)
    ax_map.legend(loc="upper right", fontsize=7, markerscale=4)
    t = tr["t"]
    ax_f = fig.add_subplot(grid[0, 1])
    ax_f.plot(t, tr["force"], label="F_h (N)")
    ax_f.plot(t, tr["torque"], label="tau_h (N·m)")
    ax_f.set_ylabel("input")
    ax_f.legend(fontsize=7)
    ax_v = fig.add_subplot(grid[1, 1], sharex=ax_f)
    ax_v.plot(t, tr["u_d"], label="u_d admittance")
    ax_v.plot(t, tr["u_cmd"], "--", label="u_cmd command")
    ax_v.plot(t, tr["v_true"], ":", label="v real")
    ax_v.set_ylabel("m/s")
    ax_v.legend(fontsize=7)
    ax_w = fig.add_subplot(grid[2, 1], sharex=ax_f)
    ax_w.plot(t, tr["omega_d"], label="omega_d admittance")
    ax_w.plot(t, tr["omega_cmd"], "--", label="omega_cmd command")
    ax_w.plot(t, tr["omega_true"], ":", label="omega real")
    ax_w.set_ylabel("rad/s")
    ax_w.set_xlabel("t (s)")
    ax_w.legend(fontsize=7)
    for ax in (ax_f, ax_v, ax_w):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
