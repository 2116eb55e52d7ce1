"""`walker sim`: run a scenario in the PyBullet harness, list them, run batteries, record demos.

`walker sim SCENARIO` runs one scenario (the group forwards any name that is not a subcommand
to `run`), `walker sim --list` lists them, `walker sim battery` and `walker sim record` are
subcommands.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console, Group
from rich.live import Live
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeRemainingColumn,
)
from rich.table import Table
from typer.core import TyperGroup

from walker.cli.output import CONTROLLER_HELP, TableConsole, checked_controller, echo_json
from walker.core.config import WalkerConfig, apply_params, load_config
from walker.errors import InputError


class SimGroup(TyperGroup):
    """Forwards `walker sim NAME ...` to `walker sim run NAME ...`."""

    def parse_args(self, ctx, args):  # type: ignore[no-untyped-def]
        if args and not args[0].startswith("-") and args[0] not in self.commands:
            args = ["run", *args]
        return super().parse_args(ctx, args)


app = typer.Typer(cls=SimGroup, help="Physics-in-the-loop runs of the controller in PyBullet.",
                  invoke_without_command=True)


def effective_config(config: Path | None, params: Path | None) -> WalkerConfig:
    cfg = load_config(config)
    return apply_params(cfg, params) if params is not None else cfg


@app.callback()
def sim_main(
    ctx: typer.Context,
    list_: Annotated[bool, typer.Option("--list", help="List the shipped scenarios.")] = False,
) -> None:
    """Run scenarios in PyBullet.

    `walker sim SCENARIO [OPTIONS]` runs one (the same as `walker sim run SCENARIO`; see
    `walker sim run --help`), `walker sim --list` lists them, `walker sim battery` runs many
    with randomised users, `walker sim record` writes demonstrations for `walker identify`.
    """
    if list_:
        from walker.sim.scenario import builtin_scenarios

        # One line per scenario, never wrapped, so it can be grepped.
        for sc in builtin_scenarios().values():
            alias = f" (alias {', '.join(sc.aliases)})" if sc.aliases else ""
            mark = " [thesis]" if sc.thesis else ""
            typer.echo(f"{sc.name:<22} {sc.map:<14} {sc.duration_s:>4g} s  "
                       f"{sc.description}{mark}{alias}")
        raise typer.Exit(0)
    if ctx.invoked_subcommand is None:
        typer.echo(ctx.get_help())
        raise typer.Exit(0)


STATE_STYLE = {"normal": "green", "observing": "yellow", "assistive": "magenta", "idle": "red"}
BLIND_MARK = "[bold white on red] BLIND [/]"


def clearance_text(value_m: float, beyond: bool, search_m: float) -> str:
    """A clearance for people: "nothing within 1 m" rather than a number it is not."""
    return f"nothing within {search_m:g} m" if beyond else f"{value_m:.3f} m"


def _shield_text(shield) -> str:  # type: ignore[no-untyped-def]
    """Reason and, when the shield caps the speed, the cap."""
    if shield is None:
        return "-"
    style = "yellow" if shield.intervened else "green"
    limit = (f" ≤ {shield.speed_limit_mps:.2f} m/s"
             if math.isfinite(shield.speed_limit_mps) and shield.intervened else "")
    return f"[{style}]{shield.reason}[/]{limit}"


def _live_clearance(tick) -> str:  # type: ignore[no-untyped-def]
    """What the shield sees and the ground truth (the truth never reaches the controller)."""
    from walker.sim.metrics import CLEARANCE_SEARCH_M

    shield = tick.record.shield
    seen = "none" if shield is None or not math.isfinite(shield.clearance_m) else \
        f"{shield.clearance_m:.2f} m"
    true_m = getattr(tick, "clearance_m", math.inf)
    true = (f"{true_m:.2f} m" if math.isfinite(true_m)
            else f"nothing within {CLEARANCE_SEARCH_M:g} m")
    return f"seen {seen} / true {true}"


def live_table(tick) -> Table:  # type: ignore[no-untyped-def]
    """The live state table of one control tick."""
    r = tick.record
    t = Table(show_header=False, box=None, padding=(0, 1))
    t.add_column(style="cyan")
    t.add_column()
    t.add_column(style="cyan")
    t.add_column()
    style = STATE_STYLE.get(r.state, "white")
    levels = " / ".join(f"R{lv.radius_m:g}: {len(lv.clusters)}" for lv in r.levels) or "-"
    votes = ", ".join(f"{math.degrees(c.phi_rad):+.0f}°:{c.votes:.1f}" for c in r.clusters
                      if c.votes > 0) or "-"
    blind = f" {BLIND_MARK}" if r.blind else ""
    t.add_row("t", f"{tick.t_s:6.2f} s", "state", f"[{style}]{r.state}[/] ({r.mode}){blind}")
    t.add_row("u_d / omega_d", f"{r.u_d:+.2f} m/s {r.omega_d:+.2f} rad/s",
              "u_cmd / omega_cmd", f"{r.command.u_mps:+.2f} m/s {r.command.omega_radps:+.2f} rad/s")
    t.add_row("F_h / tau_h", f"{r.inputs.force_n:+6.1f} N {r.inputs.torque_nm:+5.2f} N·m",
              "damping", f"{r.damping_ns_per_m:.2f} N·s/m")
    t.add_row("clusters", levels, "votes", votes + (" [bold]decided[/]" if r.decided else ""))
    t.add_row("true v / omega", f"{tick.truth.v_mps:+.2f} m/s {tick.truth.omega_radps:+.2f} rad/s",
              "hands on", str(r.inputs.hands_on))
    t.add_row("shield", _shield_text(r.shield), "clearance", _live_clearance(tick))
    return t


def _safety_rows(d: dict) -> list[tuple[str, str]]:  # type: ignore[type-arg]
    """The safety metrics of one run's JSON (walker.sim.metrics), one row each."""
    from walker.sim.metrics import NEAR_MISS_M, NEAR_OBSTACLE_M

    reasons = ", ".join(f"{k} {v:.1f} s" for k, v in d["shield_reasons"].items()) or "-"
    return [
        ("collisions", str(d["collisions"])),
        ("min clearance", clearance_text(d["min_clearance_m"], d["min_clearance_beyond_search"],
                                         d["clearance_search_m"])),
        ("near misses", f"{d['near_misses']} (below {NEAR_MISS_M:g} m for "
                        f"{d['near_miss_time_s']:.1f} s)"),
        ("shield", f"{d['shield_interventions']} intervention(s), {d['shield_time_s']:.1f} s"),
        ("shield reasons", reasons),
        ("blind time", f"{d['blind_time_s']:.1f} s"),
        ("loop gates", ", ".join(f"{k} {v}" for k, v in d.get("gates", {}).items()
                                 if k in ("ft_stale", "lidar_stale", "hands_off")) or "-"),
        ("state switches", f"{d['state_switches']} ({d['state_switches_per_min']:.1f} / min)"),
        ("user overridden", f"{d['override_time_s']:.1f} s"),
        ("max speed near obstacle",
         f"{d['max_speed_near_obstacle_mps']:.2f} m/s (within {NEAR_OBSTACLE_M:g} m for "
         f"{d['near_obstacle_time_s']:.1f} s)"),
        *_people_rows(d),
    ]


def _people_rows(d: dict) -> list[tuple[str, str]]:  # type: ignore[type-arg]
    """People and deadlock (SPEC 15): the person rows only with people in the scene."""
    rows = []
    if d.get("people"):
        rows += [
            ("people", str(d["people"])),
            ("person collisions", str(d["person_collisions"])),
            ("min person clearance", clearance_text(
                d["min_person_clearance_m"], d["min_person_clearance_beyond_search"],
                d["clearance_search_m"])),
        ]
    if "max_stuck_s" in d:
        rows.append(("stuck while pushing", f"longest {d['max_stuck_s']:.1f} s, in all "
                                            f"{d['stuck_time_s']:.1f} s"))
    return rows


def summary_table(d: dict) -> Table:  # type: ignore[type-arg]
    t = Table(title=f"{d['scenario']} (seed {d['seed']}): "
                    + ("[green]success[/]" if d["success"] else "[red]failed[/]"))
    t.add_column("metric", style="cyan")
    t.add_column("value")
    rtf = d["real_time_factor"]
    rows = [
        ("sim / wall time", f"{d['sim_time_s']:.1f} s / {d['wall_time_s']:.1f} s "
                            f"(real-time factor {'-' if rtf is None else f'{rtf:.1f}'})"),
        *_safety_rows(d),
        ("states visited", " -> ".join(d["states_visited"])),
        ("time in state", ", ".join(f"{k} {v:.1f} s" for k, v in d["time_in_state_s"].items())),
        ("decision", "-" if d["decision"] is None else
         f"{d['decision']['branch']} after {d['decision']['time_s']:.2f} s of observing"),
        ("exit", d["exit"] or "-"),
        ("distance / net turn",
         f"{d['distance_m']:.2f} m / {math.degrees(d['net_yaw_rad']):+.0f}°"),
    ]
    if d["fault"]:
        rows.append(("fault", d["fault"]))
    for f in d["failures"]:
        rows.append(("[red]failed[/]", f))
    for k, v in rows:
        t.add_row(k, v)
    return t


LIVE_HELP = ("Serve the run over the Foxglove WebSocket protocol while it runs (needs the live "
             "extra): the run log's topics, whether or not --log writes them.")
LIVE_HOST_HELP = "Interface the live view listens on (127.0.0.1: this machine only)."
LIVE_PORT_HELP = "Port of the live view (0: any free one)."


@app.command("run")
def run(
    scenario: Annotated[str, typer.Argument(
        help="Scenario name (walker sim --list) or YAML file.")],
    seed: Annotated[int, typer.Option(help="Seed of sensor noise and user; 0 keeps the "
                                      "scenario's scripted user, others randomise it.")] = 0,
    gui: Annotated[bool, typer.Option(
        help="Open the PyBullet window and draw the clusters.")] = False,
    params: Annotated[Path | None, typer.Option(help="Admittance params.yaml "
                                                   "(walker identify --out).")] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c",
                                                   help="Controller configuration YAML.")] = None,
    duration: Annotated[float | None, typer.Option(help="Override the duration, s.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object only.")] = False,
    log: Annotated[Path | None, typer.Option(help="Write the run as a ROS 2 MCAP bag in "
                                                "this new directory.")] = None,
    plot: Annotated[Path | None, typer.Option(help="Write the run figure (.png, .pdf, .svg; "
                                                 "needs the plot extra).")] = None,
    controller: Annotated[str, typer.Option(help=CONTROLLER_HELP)] = "iwalk",
    live: Annotated[bool, typer.Option("--live", help=LIVE_HELP + " Paced to the wall clock "
                                       "unless --no-realtime.")] = False,
    live_host: Annotated[str, typer.Option("--live-host", help=LIVE_HOST_HELP)] = "127.0.0.1",
    live_port: Annotated[int, typer.Option("--live-port", help=LIVE_PORT_HELP)] = 8765,
    realtime: Annotated[bool | None, typer.Option(
        "--realtime/--no-realtime", help="Keep simulated time to the wall clock, to watch it "
        "(default: with --live only; otherwise as fast as it goes). The commands are the same "
        "either way.")] = None,
) -> None:
    """Run one scenario headless (or with --gui) and check its success criteria.

    A plugged controller (--controller other than iwalk) is judged on the outcome (collisions,
    clearance, exit, distance, heading, people), not on the i-Walk states. --live serves the
    run to Foxglove while it runs (SPEC 17.2).
    """
    from walker.sim.battery import randomised
    from walker.sim.harness import SimRun
    from walker.sim.scenario import find_scenario

    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InputError(f"--duration must be > 0 s, got {duration}")
    if seed < 0:
        raise InputError(f"--seed must be >= 0, got {seed}")
    if plot is not None:
        from walker.viz.plotting import check_plot_path

        check_plot_path(plot)
    if log is not None and log.exists():
        raise InputError(f"--log {log}: already exists; choose a new folder for the run log")
    if gui and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise InputError("--gui needs a display (DISPLAY is not set); run without --gui")
    checked_controller(controller)
    sc = find_scenario(scenario)
    if duration is not None:
        sc = sc.with_duration(duration)
    cfg = effective_config(config, params)
    server = start_live_view(live_host, live_port) if live else None  # fails before the sim
    try:
        sim = SimRun(randomised(sc, seed), cfg, seed=seed, gui=gui, controller=controller)
        logger = _open_log(log, sim.occ_map, server, sim_laser_mount(sim.env.rollator_params))
    except BaseException:
        if server is not None:
            server.close()
        raise
    pace = WallClockPace() if (live if realtime is None else realtime) else None
    console = Console(stderr=True)
    stop = threading.Event()
    interrupted = {"yes": False}

    def on_interrupt(signum: int, frame: Any) -> None:
        interrupted["yes"] = True
        stop.set()  # the loop ends after this cycle; what ran is summarised

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, on_interrupt) if main else None
    try:
        if as_json:
            result = sim.run(pace, log=logger, stop=stop)
        else:
            result = _run_live(sim, console, logger, stop, pace)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        if logger is not None:
            logger.close()
    d = result.to_json()
    if interrupted["yes"]:
        console.print(f"interrupted at {result.sim_time_s:.2f} s of simulated time; "
                      "the summary covers the time run")
        d["interrupted"] = True
    if plot is not None:
        from walker.viz.plotting import plot_run

        plot_run(result, plot)
    if as_json:
        echo_json(d)
    else:
        TableConsole().print(summary_table(d))
        if log is not None:
            console.print(f"log written to {log}")
        if plot is not None:
            console.print(f"figure written to {plot}")
    if d["fault"]:
        raise typer.Exit(3)
    if interrupted["yes"]:
        raise typer.Exit(130)
    raise typer.Exit(0 if d["success"] else 1)


def _run_live(sim, console: Console, logger, stop, pace):  # type: ignore[no-untyped-def]
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                        TextColumn("{task.completed:.1f}/{task.total:.0f} s sim"),
                        TimeRemainingColumn(), console=console)
    task = progress.add_task(sim.scenario.name, total=sim.scenario.duration_s)
    state = {"last": 0.0}
    with Live(Group(Table(), progress), console=console, refresh_per_second=8,
              transient=False) as live:
        def on_tick(tick):  # type: ignore[no-untyped-def]
            now = time.perf_counter()
            if now - state["last"] >= 0.1:
                state["last"] = now
                progress.update(task, completed=tick.t_s)
                live.update(Group(live_table(tick), progress))
            if pace is not None:
                pace(tick)

        result = sim.run(on_tick, log=logger, stop=stop)
        progress.update(task, completed=result.sim_time_s)
    return result


def _open_log(directory: Path | None, occ_map: Any, server: Any = None,  # type: ignore[no-untyped-def]
              laser_mount: Any = None):
    """The run log of --log (a bag folder) and/or --live (the server as an outlet), or None:
    one log, so both get the same messages (SPEC 17.2)."""
    if directory is None and server is None:
        return None
    from walker.io.runlog import RunLog

    return RunLog(directory, occupancy_map=occ_map,  # /map, latched
                  outlets=[server] if server is not None else (), laser_mount=laser_mount)


def sim_laser_mount(params):  # type: ignore[no-untyped-def]
    """The simulated lidar's mount in base_link (the run's `RollatorParams`, None: the
    default rollator), for the run log's /tf_static."""
    from walker.core.messages import Pose2D
    from walker.sim.rollator_params import RollatorParams

    p = params or RollatorParams()
    return Pose2D(p.lidar_x_m, p.lidar_y_m, p.lidar_yaw_rad)


LAYOUT_FILE = "foxglove_layout.json"
"""The Foxglove layout shipped with walker (package data of walker.viz)."""


def layout_path() -> str:
    """Where the installed Foxglove layout is, for the user to import."""
    from importlib.resources import files

    return str(files("walker.viz").joinpath(LAYOUT_FILE))


def start_live_view(host: str, port: int):  # type: ignore[no-untyped-def]
    """Start the live view's server and say on stderr how to watch it (one line)."""
    from walker.io.live_view import LiveServer, connect_hint

    if not 0 <= port <= 65535:
        raise InputError(f"--live-port must be 0..65535, got {port}")
    server = LiveServer(host, port)
    Console(stderr=True, highlight=False, soft_wrap=True).print(
        escape(connect_hint(server.url, layout_path())))
    return server


class WallClockPace:
    """An on_tick callback that sleeps so simulated time keeps to the wall clock (--realtime).

    The controller runs on the simulated clock, so pacing changes when its outputs appear, not
    what they are. A run that falls behind the wall clock (a slow machine) is not made to catch
    up in a burst: the pace restarts from where it is.
    """

    MAX_LAG_S = 0.25

    def __init__(self) -> None:
        self._origin: float | None = None  # wall time (perf_counter) of simulated time 0

    def __call__(self, tick: Any) -> None:
        now = time.perf_counter()
        if self._origin is None or now - (self._origin + tick.t_s) > self.MAX_LAG_S:
            self._origin = now - tick.t_s
            return
        ahead = self._origin + tick.t_s - now
        if ahead > 0:
            time.sleep(ahead)


BACKEND_HELP = ("Where the runs execute: process (local processes, the default) or ray (a Ray "
                "cluster: a local one of --jobs CPUs, or the one at --address; needs the ray "
                "extra).")
SWEEP_HELP = ("KEY=V1,V2,...: run the battery at each value of a configuration key (a dotted "
              "path as in the configuration file, values as YAML scalars), e.g. "
              "voting.lead_ratio=1.2,1.5,2.0; repeat it for the cross product.")
MAX_FAILURE_LINES = 20
"""Failed runs listed one per line on stderr; beyond, a count (the rest are in --json or
--out)."""


@app.command("battery")
def battery(
    scenarios: Annotated[list[str] | None, typer.Argument(
        help="Scenarios to run (default: every thesis scenario).")] = None,
    seeds: Annotated[int, typer.Option(help="Seeds per scenario (randomised users).")] = 5,
    jobs: Annotated[int, typer.Option(
        help="Parallel processes (or CPUs of a local Ray cluster), at most one per CPU and "
             "per run.")] = 2,
    params: Annotated[Path | None, typer.Option(help="Admittance params.yaml.")] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c",
                                                help="Controller configuration YAML.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object only.")] = False,
    duration: Annotated[float | None, typer.Option(
        help="Override every scenario's duration, s.")] = None,
    controller: Annotated[str, typer.Option(help=CONTROLLER_HELP)] = "iwalk",
    sweep: Annotated[list[str] | None, typer.Option(help=SWEEP_HELP)] = None,
    backend: Annotated[str, typer.Option(help=BACKEND_HELP)] = "process",
    address: Annotated[str | None, typer.Option(
        help="Address of a running Ray cluster (with --backend ray), e.g. auto or "
             "ray://host:10001.")] = None,
    out: Annotated[Path | None, typer.Option(
        help="Append every finished run to this new JSONL file as it finishes.")] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue the --out file of a battery that was stopped: run only "
                         "the runs it lacks.")] = False,
) -> None:
    """Run scenarios x seeds with randomised users (per sweep setting); exit 1 if any run
    fails, 130 if interrupted (--resume continues an --out file)."""
    from walker.sim.battery import battery_tasks, summarise_settings
    from walker.sim.battery_file import open_battery_file
    from walker.sim.parallel import BACKENDS
    from walker.sim.scenario import builtin_scenarios, find_scenario
    from walker.sim.sweep import parse_sweep, sweep_settings

    if seeds < 1:
        raise InputError(f"--seeds must be >= 1, got {seeds}")
    if jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {jobs}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InputError(f"--duration must be > 0 s, got {duration}")
    if resume and out is None:
        raise InputError("--resume needs --out FILE.jsonl (the file to continue)")
    if backend not in BACKENDS:
        raise InputError(f"--backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise InputError("--address is the address of a Ray cluster: it needs --backend ray")
    if backend == "ray":
        from walker.sim.ray_backend import check_reachable, import_ray

        import_ray()
        if address is not None:
            check_reachable(address)
    checked_controller(controller)
    axes = parse_sweep(sweep or [])
    chosen = ([find_scenario(n) for n in scenarios] if scenarios else
              [sc for sc in builtin_scenarios().values() if sc.thesis])
    settings = sweep_settings(axes, effective_config(config, params))
    tasks = battery_tasks(chosen, seeds, settings, controller=controller, duration_s=duration)
    notes = Console(stderr=True, highlight=False, soft_wrap=True)  # one line each, for grep
    results = open_battery_file(out, tasks, resume) if out is not None else None
    with results if results is not None else contextlib.nullcontext():
        if results is not None:
            _say_resumed(notes, results, len(tasks))
        session = _run_with_progress(tasks, jobs, backend, address, results, as_json, notes)
    per_setting = summarise_settings(tasks, session.runs)
    ok = len(session.runs) == len(tasks) and all(
        r.successes == r.runs for s in per_setting for r in s.rows)
    if as_json:
        data: dict[str, Any] = {
            "success": ok, "seeds": seeds, "wall_time_s": session.wall_s,
            "runs": len(session.runs), "runs_new": session.new,
            "runs_per_min": session.runs_per_min, "jobs": session.workers, "backend": backend,
            "controller": controller, "duration_s": duration,
            "out": None if out is None else str(out),
            "settings": [s.to_json() for s in per_setting],
        }
        if not axes:  # the one setting's rows, where they were before sweeps existed
            data["scenarios"] = data["settings"][0]["scenarios"]
        echo_json(data)
    else:
        _print_battery(per_setting, session, f"{len(chosen)} scenarios x {seeds} seeds",
                       backend, out, swept=bool(axes))
        _print_failures(notes, per_setting, labelled=bool(axes))
    raise typer.Exit(0 if ok else 1)


@dataclass
class _Session:
    """What one `walker sim battery` invocation ran: every run (old and new) by key, how many
    it ran itself, on how many workers, in how long."""

    runs: dict[Any, dict[str, Any]]
    new: int
    workers: int
    wall_s: float

    @property
    def runs_per_min(self) -> float:
        return self.new / (self.wall_s / 60.0) if self.wall_s > 0 and self.new else 0.0


def _say_resumed(notes: Console, results, n_tasks: int) -> None:  # type: ignore[no-untyped-def]
    """A repaired cut line, and how much of the battery the file already holds."""
    from walker.sim.battery import cut_line_note

    if results.dropped_bytes:
        notes.print(f"{results.path}: {cut_line_note(results.dropped_bytes)}")
    done = len(results.runs)
    if done:
        rest = (f"running the other {n_tasks - done}" if done < n_tasks else
                "nothing left to run")
        notes.print(f"{results.path}: {done} of {n_tasks} runs already done; {rest}")


def _run_with_progress(tasks, jobs: int, backend: str, address: str | None,  # type: ignore[no-untyped-def]
                       results, hidden: bool, notes: Console) -> _Session:
    """The battery's runs under a progress bar (runs done / total, runs per minute of this
    session); Ctrl-C says what is kept and exits 130."""
    from walker.sim.battery import run_battery_tasks

    before = len(results.runs) if results is not None else 0
    state = {"workers": 0, "new": 0, "start": time.perf_counter()}
    t0 = time.perf_counter()
    try:
        with _battery_progress(Console(stderr=True), hidden) as progress:
            waiting = ("battery" if backend != "ray" else
                       "starting Ray" if address is None else "connecting to Ray")
            bar = progress.add_task(waiting, total=len(tasks), completed=before,
                                    rate="- runs/min")

            def on_start(runner) -> None:  # type: ignore[no-untyped-def]
                state["workers"] = runner.workers
                state["start"] = time.perf_counter()
                progress.update(bar, description="battery")

            def on_done(_run) -> None:  # type: ignore[no-untyped-def]
                state["new"] += 1
                minutes = (time.perf_counter() - state["start"]) / 60.0
                progress.update(bar, advance=1, rate=f"{state['new'] / minutes:.1f} runs/min"
                                if minutes > 0 else "")

            runs = run_battery_tasks(tasks, jobs, backend=backend, address=address,
                                     results=results, on_done=on_done, on_start=on_start)
    except KeyboardInterrupt:
        kept = (f"{before + state['new']} of {len(tasks)} runs are in {results.path}; run "
                "the same command with --resume to continue" if results is not None else
                f"{state['new']} of {len(tasks)} runs had finished (--out FILE keeps them)")
        notes.print(f"interrupted: {kept}")
        raise typer.Exit(130) from None
    return _Session(runs, state["new"], state["workers"], time.perf_counter() - t0)


def _print_battery(per_setting, session: _Session, shape: str, backend: str,  # type: ignore[no-untyped-def]
                   out: Path | None, swept: bool) -> None:
    """The tables of each setting; with a sweep, one line per setting after them."""
    where = (f"in {session.workers} processes" if backend == "process" else
             f"on {session.workers} Ray CPUs")
    old = len(session.runs) - session.new
    pace = (f"{session.wall_s:.0f} s wall, {session.runs_per_min:.1f} runs/min {where}"
            + (f", {old} from {out}" if old else "")) if session.new else \
        f"all {len(session.runs)} runs from {out}"
    table_out = TableConsole()
    for s in per_setting:
        head = f"{s.label}: {shape}" if swept else f"battery: {shape} ({pace})"
        for table in battery_tables(s.rows, head):
            table_out.print(table)
    if swept:
        table_out.print(sweep_table(per_setting,
                                    f"sweep: {len(per_setting)} settings x {shape} ({pace})"))


def _battery_progress(console: Console, hidden: bool) -> Progress:
    """Runs done / total and runs per minute of this session (runs read back from --out
    count as done, not in the rate)."""
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[rate]}"), TimeRemainingColumn(), console=console,
                    disable=hidden)


def _print_failures(console: Console, per_setting,  # type: ignore[no-untyped-def]
                    labelled: bool) -> None:
    """One line per failed run (at most MAX_FAILURE_LINES, then a count)."""
    lines = [f"[red]{escape(s.label + ': ' if labelled else '')}{escape(r.scenario)} seed "
             f"{seed}:[/] {escape(why)}"
             for s in per_setting for r in s.rows for seed, why in r.failures]
    for line in lines[:MAX_FAILURE_LINES]:
        console.print(line)
    if len(lines) > MAX_FAILURE_LINES:
        console.print(f"[red]... and {len(lines) - MAX_FAILURE_LINES} more failed runs[/] "
                      "(--json or --out lists them all)")


def sweep_table(per_setting, title: str) -> Table:  # type: ignore[no-untyped-def]
    """One line per sweep setting, over all its scenarios: successes, collisions, near misses,
    shield interventions and the smallest clearance, to compare the settings at a glance."""
    table = Table(title=title, caption="coll.: collisions with walls and people; counts are "
                                       "sums over the setting's runs", caption_justify="left")
    table.add_column("setting", no_wrap=True)
    for header in ("success", "coll.", "near\nmisses", "shield", CLEARANCE_HEADER):
        table.add_column(header, justify="right", no_wrap=header != CLEARANCE_HEADER)
    for s in per_setting:
        rows = s.rows
        runs = sum(r.runs for r in rows)
        successes = sum(r.successes for r in rows)
        style = "green" if successes == runs else "red"
        beyond = all(r.min_clearance_beyond_search for r in rows)
        search = min((r.clearance_search_m for r in rows), default=0.0)
        clearance = (f"nothing within {search:g} m" if beyond else
                     f"{min(r.min_clearance_m for r in rows):.3f}")
        table.add_row(s.label, f"[{style}]{successes}/{runs}[/]",
                      str(sum(r.collisions + r.person_collisions for r in rows)),
                      str(sum(r.near_misses for r in rows)),
                      str(sum(r.shield_interventions for r in rows)), clearance)
    return table


def _scenario_table(title: str, columns: tuple[str, ...], caption: str | None = None,
                    wrap: tuple[str, ...] = ()) -> Table:
    """A table with a scenario column that never wraps; headers carry their own line breaks
    and numbers never wrap (a number split over two lines misreads), text in `wrap` may."""
    table = Table(title=title, caption=caption, caption_justify="left", pad_edge=False)
    table.add_column("scenario", no_wrap=True, min_width=22)
    for header in columns:
        table.add_column(header, justify="right", no_wrap=header not in wrap)
    return table


CLEARANCE_HEADER = "min\nclearance\n(m)"


def battery_tables(rows, title: str) -> tuple[Table, ...]:  # type: ignore[no-untyped-def]
    """Outcome and safety, one line per scenario each: two narrow tables rather than one
    that wraps on an 80-column terminal; a third for people (SPEC 15) when any scenario has
    them."""
    outcome = _scenario_table(
        title, ("success", "coll.", "gates", CLEARANCE_HEADER, "decision\nmed/p90 (s)", "RTF"),
        wrap=(CLEARANCE_HEADER,))
    safety = _scenario_table(
        "safety",
        ("near\nmisses", "shield", "blind\n(s)", "switch/\nmin", "overr.\n(s)", "v near\n(m/s)"),
        caption="coll.: collisions; near misses: episodes below 0.15 m; shield: "
                "interventions; gates: stops by the loop's gates (stale F/T or lidar, hands "
                "off); switch/min: state switches per minute, median/max; overr.: "
                "the user's torque overruled; v near: max speed within 0.5 m. Counts and "
                "times are sums over the runs.")
    for r in rows:
        style = "green" if r.successes == r.runs else "red"
        outcome.add_row(
            r.scenario, f"[{style}]{r.successes}/{r.runs}[/]", str(r.collisions), str(r.gate_stops),
            f"nothing within {r.clearance_search_m:g} m" if r.min_clearance_beyond_search
            else f"{r.min_clearance_m:.3f}",
            "-" if r.decision_time_median_s is None else
            f"{r.decision_time_median_s:.2f}/{r.decision_time_p90_s:.2f}",
            "-" if r.real_time_factor is None else f"{r.real_time_factor:.1f}",
        )
        safety.add_row(
            r.scenario, str(r.near_misses), str(r.shield_interventions), f"{r.blind_time_s:.1f}",
            f"{r.state_switches_per_min_median:.1f}/{r.state_switches_per_min_max:.1f}",
            f"{r.override_time_s:.1f}", f"{r.max_speed_near_obstacle_mps:.2f}",
        )
    if not any(getattr(r, "people", 0) for r in rows):
        return outcome, safety
    people = _scenario_table(
        "people", ("people", "person\ncoll.", "min person\nclearance (m)", "stuck max\n(s)"),
        caption="person coll.: contacts with a person (summed); stuck max: the longest time "
                "the user pushed while the rollator stood, before the exit (any run).")
    for r in rows:
        people.add_row(
            r.scenario, str(r.people), str(r.person_collisions),
            f"nothing within {r.clearance_search_m:g} m" if r.min_person_clearance_beyond_search
            else f"{r.min_person_clearance_m:.3f}", f"{r.max_stuck_s:.1f}")
    return outcome, safety, people


def register(root: typer.Typer) -> None:
    """Add `walker sim` to the root app."""
    from walker.cli import compare_cmd, record_cmd  # noqa: F401  (add `compare`, `record`)

    root.add_typer(app, name="sim")
