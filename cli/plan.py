"""`walker plan`: one planning cycle on a scan cast from a map (CONTRACTS.md, SPEC 5 and 12).

The pose is checked against the map before planning: off the map (named with the map's extent,
in its own grid frame when the map_server origin has a yaw), or in unknown map space unless
`--allow-unknown`, is refused as a typo or a wrong map rather than planned in.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from walker.cli.output import TableConsole, echo_json
from walker.core.config import load_config
from walker.core.messages import Pose2D
from walker.errors import InputError

if TYPE_CHECKING:
    from walker.world.plan_cycle import PlanReport


def parse_pose(text: str) -> Pose2D:
    """Parse `X,Y,YAW` (metres, yaw in radians, or degrees with a `deg` suffix)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 3:
        raise InputError(f"--pose: expected X,Y,YAW (3 numbers), got {text!r}")
    try:
        x, y = float(parts[0]), float(parts[1])
        yaw_text = parts[2].lower()
        yaw = math.radians(float(yaw_text[:-3])) if yaw_text.endswith("deg") else float(yaw_text)
    except ValueError:
        raise InputError(
            f"--pose: expected numbers X,Y,YAW (yaw in rad, or e.g. 45deg), got {text!r}"
        ) from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise InputError(f"--pose: values must be finite, got {text!r}")
    return Pose2D(x, y, yaw)


def render(report: PlanReport, console: Console) -> None:
    """Rich tables: the decision, then the clusters of each level and of the tight-space
    level (SPEC 6.1)."""
    d = report.to_json()
    head = Table(title=f"walker plan: {report.map_path}", show_header=False)
    head.add_column(style="cyan")
    head.add_column()
    p = report.pose
    head.add_row("pose", f"x {p.x_m:.2f} m, y {p.y_m:.2f} m, yaw {math.degrees(p.yaw_rad):.1f} deg")
    head.add_row("intention", f"u_d {report.u_d:.3f} m/s, omega_d {report.omega_d:.3f} rad/s, "
                              f"phi_h {report.phi_h:.3f} rad")
    head.add_row("state", f"[bold]{d['state']}[/]")
    sel = report.plan.selected
    head.add_row("selected", "none" if sel is None else
                 f"R {sel.level_radius_m:g} m, phi {sel.phi_rad:+.3f} rad "
                 f"({math.degrees(sel.phi_rad):+.1f} deg), span {sel.span_m:.2f} m")
    head.add_row("command", f"u_cmd {report.command.u_mps:.3f} m/s, "
                            f"omega_cmd {report.command.omega_radps:+.3f} rad/s")
    sh = report.decision.shield
    req = report.decision.requested
    lidar = (f"[bold red]BLIND[/] ({d['scan']['valid_fraction']:.0%} valid, "
             f"{d['scan']['too_close_fraction']:.0%} too close in the forward sector)"
             if report.plan.blind else f"ok ({d['scan']['valid_fraction']:.0%} valid ahead)")
    head.add_row("lidar", lidar)
    clear = "nothing within reach" if sh.clearance_m == math.inf else f"{sh.clearance_m:.3f} m"
    limit = "" if sh.speed_limit_mps == math.inf else f", limit {sh.speed_limit_mps:.3f} m/s"
    head.add_row("shield", f"{sh.reason}{limit}; clearance {clear}; requested "
                           f"u {req.u_mps:.3f} m/s, omega {req.omega_radps:+.3f} rad/s")
    head.add_row("alpha / beta", f"{report.angular.alpha:.2f} / {report.angular.beta:.0f}")
    head.add_row("damping", f"{report.damping_ns_per_m:.2f} N·s/m")
    if report.plan.blind:
        head.add_row("note", "blind: no forward motion until the lidar sees again "
                             "(docs/SPEC.md 12.2)")
    elif report.plan.state == "idle":
        head.add_row("note", "idle: from the next step this damping holds u_d near F/b, "
                             "so the user can only turn in place")
    console.print(head)
    table = Table(title="clusters per level")
    for col in ("level R (m)", "paths", "free", "phi_C (deg)", "span (m)", "kappa (1/m)",
                "kappa min..max"):
        table.add_column(col, justify="right")
    levels = [(f"{lv.radius_m:g}", lv) for lv in report.plan.levels]
    if report.tight is not None:
        used = ("followed" if report.plan.narrow else "consulted" if report.plan.tight
                else "not needed")
        levels.append((f"tight {report.tight.radius_m:g} ({used})", report.tight))
    for label, lv in levels:
        if not lv.clusters:
            table.add_row(label, str(lv.n_paths), str(lv.n_free), "-", "-", "-", "-")
        for i, c in enumerate(lv.clusters):
            table.add_row(label if i == 0 else "", str(lv.n_paths) if i == 0 else "",
                          str(lv.n_free) if i == 0 else "",
                          f"{math.degrees(c.phi_rad) + 0.0:+.1f}",
                          f"{c.span_m:.2f}", f"{c.kappa:+.3f}",
                          f"{c.kappa_min:+.3f}..{c.kappa_max:+.3f}")
    console.print(table)


def plan(
    map_: Annotated[str, typer.Option("--map", "-m", help="Map YAML path, or a shipped map name "
                                      "(open_hall, t_junction, doorway, lab, bathroom, ... "
                                      "listed in worlds/README.md).")],
    pose: Annotated[str, typer.Option(help="Robot pose in the map: X,Y,YAW (m, m, rad; or "
                                      "e.g. 45deg).")],
    u_d: Annotated[float, typer.Option("--u-d", help="Desired linear speed u_d, m/s.")] = 0.0,
    omega_d: Annotated[float, typer.Option("--omega-d", help="Desired yaw rate omega_d, "
                                           "rad/s (positive = left).")] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object only.")] = False,
    plot: Annotated[Path | None, typer.Option(help="Write a figure of the map, paths and "
                                                 "clusters (.png, .pdf, .svg; needs the plot "
                                                 "extra).")] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c",
                                                   help="Configuration YAML.")] = None,
    allow_unknown: Annotated[bool, typer.Option(
        "--allow-unknown", help="Plan from a pose in unknown map space (cells the map never "
        "observed, grey in a map_server image); refused by default.")] = False,
) -> None:
    """One controller planning cycle on a lidar scan cast from a map at a pose."""
    for name, value in (("--u-d", u_d), ("--omega-d", omega_d)):
        if not math.isfinite(value):
            raise InputError(f"{name} must be finite, got {value}")
    if plot is not None:
        from walker.viz.plotting import check_plot_path

        check_plot_path(plot)
    from walker.world.plan_cycle import plan_on_map  # the planner: only when planning

    report = plan_on_map(map_, parse_pose(pose), u_d, omega_d, load_config(config),
                         allow_unknown=allow_unknown)
    if plot is not None:
        from walker.viz.plotting import plot_plan

        plot_plan(report, plot)
    if as_json:
        echo_json(report.to_json())
        return
    console = TableConsole()
    render(report, console)
    if plot is not None:
        Console(stderr=True).print(f"figure written to {plot}")
