"""`walker sim compare`: controllers side by side on the same scenarios and users (SPEC 16.4)."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from walker.cli.output import CONTROLLER_HELP, TableConsole, checked_controller, echo_json
from walker.cli.sim_cmd import CLEARANCE_HEADER, app, effective_config
from walker.errors import InputError

DEFAULT_CONTROLLERS = ("iwalk", "admittance", "dwa")


@app.command("compare")
def compare_command(
    scenarios: Annotated[list[str] | None, typer.Argument(
        help="Scenarios (default: every thesis scenario).")] = None,
    controller: Annotated[list[str] | None, typer.Option(
        "--controller", help=CONTROLLER_HELP + " Repeat it; default: iwalk, admittance, "
        "dwa.")] = None,
    seeds: Annotated[int, typer.Option(help="Seeds per scenario (randomised users, the same "
                                       "for every controller).")] = 3,
    jobs: Annotated[int, typer.Option(
        help="Parallel processes, at most one per CPU and per run.")] = 2,
    duration: Annotated[float | None, typer.Option(
        help="Override every scenario's duration, s.")] = None,
    params: Annotated[Path | None, typer.Option(help="Admittance params.yaml.")] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c",
                                                help="Controller configuration YAML.")] = None,
    figure: Annotated[Path | None, typer.Option(
        help="Write the comparison figure here (.png, .pdf, .svg; needs the plot extra); "
        "default: compare.png in the current folder.")] = None,
    no_figure: Annotated[bool, typer.Option("--no-figure", help="Write no figure.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object only.")] = False,
) -> None:
    """Compare controllers: success, collisions, clearance, user effort, override, decision
    and cycle time, a table per controller and a figure.

    Every controller sees the same users (one per seed), noise and physics, and runs behind
    the same shield and gates. Success is judged on the outcome (collisions, clearance, exit,
    distance, heading, people), not on the i-Walk states. Exit 0 once the comparison is made,
    whatever the controllers scored.
    """
    from walker.sim.compare import compare
    from walker.sim.scenario import builtin_scenarios, find_scenario
    from walker.viz.plotting import check_plot_path

    if seeds < 1:
        raise InputError(f"--seeds must be >= 1, got {seeds}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InputError(f"--duration must be > 0 s, got {duration}")
    specs = [checked_controller(c) for c in (controller or DEFAULT_CONTROLLERS)]
    out = None if no_figure else check_plot_path(figure or Path("compare.png"))
    chosen = ([find_scenario(n) for n in scenarios] if scenarios else
              [sc for sc in builtin_scenarios().values() if sc.thesis])
    if duration is not None:
        chosen = [sc.with_duration(duration) for sc in chosen]
    cfg = effective_config(config, params)
    console = Console(stderr=True)
    t0 = time.perf_counter()
    total = len(specs) * len(chosen) * seeds
    with Progress(TextColumn("compare"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeRemainingColumn(), console=console, disable=as_json) as progress:
        task = progress.add_task("runs", total=total)
        result = compare(specs, chosen, seeds, jobs, cfg,
                         on_done=lambda _out: progress.advance(task))
    wall = time.perf_counter() - t0
    if out is not None:
        from walker.viz.plotting_compare import plot_compare

        plot_compare(result, out)
    if as_json:
        echo_json({**result.to_json(), "wall_time_s": wall, "runs": total,
                   "figure": str(out) if out is not None else None})
        raise typer.Exit(0)
    tables = TableConsole()
    for name in result.controllers:
        tables.print(controller_table(f"{name}: {len(chosen)} scenarios x {seeds} seeds",
                                      result.rows[name]))
    tables.print(controller_table(f"all scenarios x {seeds} seeds, per controller",
                                  [result.totals[n] for n in result.controllers],
                                  first="controller", caption=CAPTION))
    console.print(f"{total} runs in {wall:.0f} s"
                  + (f"; figure written to {out}" if out is not None else ""))
    raise typer.Exit(0)


CAPTION = ("success: outcome criteria held; coll.: collisions (summed); effort: ∫|F| dt the "
           "user pushed with, per run; overr.: the user's torque overruled, per run; decision: "
           "median time to decide at a junction; cycle: the controller's step, median / worst "
           "p99.")


def controller_table(title: str, rows, first: str = "scenario",  # type: ignore[no-untyped-def]
                     caption: str | None = None) -> Table:
    """Rows of `CompareRow`s: one controller's scenarios, or every controller's total."""
    table = Table(title=title, pad_edge=False, caption=caption, caption_justify="left")
    table.add_column(first, no_wrap=True, min_width=22)
    for header in ("success", "coll.", CLEARANCE_HEADER, "effort\n(N·s)", "overr.\n(s)",
                   "decision\n(s)", "cycle\n(ms)"):
        table.add_column(header, justify="right", no_wrap=header != CLEARANCE_HEADER)
    for r in rows:
        style = "green" if r.successes == r.runs else "red"
        table.add_row(
            r.controller if first == "controller" else r.scenario,
            f"[{style}]{r.successes}/{r.runs}[/]", str(r.collisions),
            "beyond search" if r.min_clearance_beyond_search else f"{r.min_clearance_m:.3f}",
            f"{r.user_effort_ns:.0f}", f"{r.override_time_s:.1f}",
            "-" if r.decision_time_median_s is None else f"{r.decision_time_median_s:.2f}",
            "-" if r.cycle_ms_median is None else f"{r.cycle_ms_median:.2f} / "
                                                  f"{r.cycle_ms_p99:.2f}",
        )
    return table
