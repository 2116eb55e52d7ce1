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


def plot_run(result: Any, path: str | Path, rollator: Any | None = None) -> Path:
    """Write the run figure of a `walker sim` result to `path` (format by suffix): the map
    around the run with the path, footprints, goal regions, clusters, collisions, near misses
    and people, and the time series with the controller state as bands
    (`walker.viz.run_figure`, SPEC 17.3). `rollator`: the simulated `RollatorParams`, for the
    footprint (the defaults if None)."""
    from walker.viz.run_figure import run_figure

    plt = pyplot()
    fig = run_figure(result, rollator)
    out = Path(path)
    try:
        fig.savefig(out, dpi=110)
    finally:
        plt.close(fig)
    return out
