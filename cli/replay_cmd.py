"""`walker replay LOG`: a recorded run through the controller again, compared with the log
(SPEC 17.1, `walker.runtime.replay`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from walker.cli.output import CONTROLLER_HELP, TableConsole, checked_controller, echo_json
from walker.errors import InputError


def replay_command(
    log: Annotated[Path, typer.Argument(help="A walker run or sim log folder, or a ROS 1/ROS 2 "
                                        "bag with the wrench, scan and odometry topics.",
                                        show_default=False)],
    config: Annotated[Path | None, typer.Option("--config", "-c", help="Replay with this "
                                                "controller configuration instead of the "
                                                "log's own.")] = None,
    params: Annotated[Path | None, typer.Option(help="Replay with these admittance "
                                                "params.yaml.")] = None,
    controller: Annotated[str | None, typer.Option(
        help=CONTROLLER_HELP + " Default: the log's own.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object only.")] = False,
    plot: Annotated[Path | None, typer.Option(help="Write the timelines and the trajectory "
                                              "(.png, .pdf, .svg).")] = None,
    out: Annotated[Path | None, typer.Option(help="Write the replayed run as a new run log "
                                             "in this new folder.")] = None,
    left_topic: Annotated[str, typer.Option(help="Left handle WrenchStamped topic.")]
    = "/left_ft/wrench",
    right_topic: Annotated[str, typer.Option(help="Right handle WrenchStamped topic.")]
    = "/right_ft/wrench",
    scan_topic: Annotated[str, typer.Option(help="LaserScan topic.")] = "/scan",
    odom_topic: Annotated[str, typer.Option(help="Odometry topic.")] = "/odom",
    cmd_topic: Annotated[str, typer.Option(help="Twist topic of the commands sent, to "
                                           "compare with.")] = "/cmd_vel",
    tare_s: Annotated[float | None, typer.Option(help="A bag without walker's tare: how long "
                                                 "its first frames are hands-off, s "
                                                 "(default 0.5).")] = None,
) -> None:
    """Feed a recorded run through the controller (same tare, gates and shield) and compare:
    states, commands, decisions.

    With the log's own configuration a walker log replays bit for bit; with --config,
    --params or --controller it shows what that controller would have decided on the same
    sensor data (open loop: the recording does not react to the new commands). Exit 0 once
    the comparison is made.
    """
    from walker.cli.sim_cmd import effective_config
    from walker.io.log_reader import ReplayTopics, read_run
    from walker.runtime.replay import replay

    if plot is not None:
        from walker.viz.plotting import check_plot_path

        check_plot_path(plot)
    if out is not None and out.exists():
        raise InputError(f"--out {out}: already exists; choose a new folder for the replayed log")
    if controller is not None:
        checked_controller(controller)
    run = read_run(log, ReplayTopics(left_topic, right_topic, scan_topic, odom_topic,
                                     cmd_topic))
    cfg = effective_config(config, params) if (config or params) else None
    writer = _ReplayLog(out, run, log) if out is not None else None
    try:
        result = replay(run, cfg, controller,
                        on_cycle=writer.cycle if writer is not None else None, tare_s=tare_s)
    finally:
        if writer is not None:
            writer.close()
    summary = {"log": str(log), **result.summary(), "out": str(out) if out else None}
    if plot is not None:
        from walker.viz.plotting_replay import plot_replay

        plot_replay(result, run, plot, title=f"replay of {log}")
        summary["plot"] = str(plot)
    if as_json:
        echo_json(summary)
        return
    TableConsole().print(summary_table(summary))
    if summary["state_differences"]:
        TableConsole().print(differences_table(summary["state_differences"]))
    err = Console(stderr=True, highlight=False)
    if not result.exact_replay:
        err.print("note: not a walker log of this version (no setup, tare or records): "
                  "replayed on 100 Hz cycles from the recorded streams, not bit for bit")
    for what, path in (("figure", plot), ("replayed log", out)):
        if path is not None:
            err.print(f"{what} written to {escape(str(path))}")


def summary_table(s: dict[str, Any]) -> Table:
    """The comparison in one table."""
    verdict = ("[green]identical[/]" if s["identical"] else "[yellow]differs[/]")
    table = Table(title=f"replay of {escape(s['log'])} with {escape(s['controller'])}: "
                        f"{verdict}", show_header=False, pad_edge=False)
    table.add_column("what", style="cyan", no_wrap=True)
    table.add_column("value", justify="right")

    def num(x: float | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    table.add_row("cycles replayed / compared", f"{s['cycles']} / {s['compared_cycles']}")
    table.add_row("commands that differ", str(s["commands_differ"]))
    table.add_row("first difference (s)", num(s["first_difference_s"], ".2f"))
    table.add_row("u: max / RMS difference (m/s)",
                  f"{num(s['u_diff_mps']['max'], '.4f')} / {num(s['u_diff_mps']['rms'], '.4f')}")
    table.add_row("omega: max / RMS difference (rad/s)",
                  f"{num(s['omega_diff_radps']['max'], '.4f')} / "
                  f"{num(s['omega_diff_radps']['rms'], '.4f')}")
    agreement = s["state_agreement"]
    table.add_row("cycles in the same state", "-" if agreement is None else f"{agreement:.1%}")

    def decisions(ds: list[dict[str, Any]]) -> str:
        return ", ".join(f"{d['branch']} at {d['t_s']:.2f} s" for d in ds) or "none"

    table.add_row("decisions logged", decisions(s["decisions_logged"]))
    table.add_row("decisions replayed", decisions(s["decisions_replayed"]))
    gates = s["gates"]
    table.add_row("gates (F/T stale, lidar stale, hands off)",
                  f"{gates['ft_stale']}, {gates['lidar_stale']}, {gates['hands_off']}")
    return table


def differences_table(segments: list[dict[str, Any]], limit: int = 20) -> Table:
    """Where the states differ, the first `limit` stretches."""
    table = Table(title=f"state differences ({len(segments)} stretches"
                        + (f", the first {limit}" if len(segments) > limit else "") + ")",
                  pad_edge=False)
    for header in ("from (s)", "to (s)", "logged", "replayed"):
        table.add_column(header, justify="right" if "(s)" in header else "left")
    for seg in segments[:limit]:
        table.add_row(f"{seg['start_s']:.2f}", f"{seg['end_s']:.2f}", seg["logged"],
                      seg["replayed"])
    return table


class _ReplayLog:
    """The replayed run as a new run log: the recorded sensors, the new records and commands."""

    def __init__(self, directory: Path, run: Any, source: Path) -> None:
        from walker.io.log_reader import LoggedMap
        from walker.io.runlog import RunLog
        from walker.runtime.log_fanout import LogFanOut
        from walker.runtime.replay import ReplayIO

        grid: LoggedMap | None = run.map
        self._log = RunLog(directory, occupancy_map=grid)
        self._fanout = LogFanOut(self, ReplayIO())
        setup = dict(run.setup or {})
        setup["replayed_from"] = str(source)
        first = run.records[0]["stamp"] if run.records else run.left[0].stamp_s
        self._log.setup(first, setup)
        if run.tare is not None:
            self._log.tare(first, *run.tare)

    def put(self, method: str, *args: Any) -> None:  # the LogThread interface, in-line
        getattr(self._log, method)(*args)

    def accepts(self, method: str) -> bool:
        return callable(getattr(self._log, method, None))

    def cycle(self, cycle: Any, outcome: Any) -> None:
        self._fanout.cycle(cycle.k, cycle.t_s, cycle.dt_s, outcome)

    def close(self) -> None:
        self._log.close()


def register(app: typer.Typer) -> None:
    """Add `walker replay` to the root app (called by `walker.cli.app`)."""
    app.command("replay")(replay_command)
