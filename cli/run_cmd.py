"""`walker run`: the controller in real time on the robot or on the simulator (SPEC 1, 11).

`walker run --hardware --robot PROFILE` drives a real rollator through the robot profile's
devices (`walker.runtime.hardware_io`); `--emulate` starts the protocol emulators
(`walker.hardware.emulators`) in this process and uses `worlds/robots/emulated.yaml`, so the
whole chain can be tried without hardware. Without `--hardware` the same loop runs the
PyBullet rollator in real time with a scripted user walking ahead (`walker.sim.realtime_io`;
PyBullet's GUI when a DISPLAY is set, unless `--headless`); `--scenario NAME` takes a
scenario's map, start and user instead. `--clock sim` runs that loop on simulated time, as fast
as the machine goes: exactly what `walker sim NAME` runs, so both send the same commands bit for
bit for the same seed.

Start-up asks the user to take their hands off the handles before the tare (hardware only);
`--yes` skips the question, and without a terminal on stdin (CI) `--yes` is required. While it
runs, a live table (stderr, on a terminal) shows the state, the desired velocities, the
command, damping, F_h/tau_h, hands-on and the age of the sensor data; at the end a summary of
the loop timing and the safety counters (stdout), or with `--json` exactly one JSON object.
`--live` serves the run to Foxglove over WebSocket while it runs, the run log's topics with or
without `--log` (SPEC 17.2; `--live-host`, `--live-port`).
Ctrl-C and SIGTERM stop the robot and end the run normally (exit 0). Exit codes: 0 done, 2 bad
input (profile, options), 3 runtime fault (a device lost or faulted, the simulation failed).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from walker.cli.output import CONTROLLER_HELP, TableConsole, checked_controller, echo_json
from walker.core.config import WalkerConfig, apply_params
from walker.runtime.loop_config import SafetyConfig

if TYPE_CHECKING:
    from walker.runtime.loop import ControlLoop, LoopResult


def _fmt_ms(stats: Any) -> str:
    if stats is None:
        return "-"
    return f"{stats.p50_ms:.3f} / {stats.p99_ms:.3f} / {stats.max_ms:.3f}"


class LiveView:
    """A rich renderable of the loop's newest cycle, redrawn by rich's own refresh thread so
    the real-time thread only stores a status object."""

    def __init__(self, loop: ControlLoop, title: str) -> None:
        self.loop = loop
        self.title = title

    def __rich__(self) -> Any:
        from rich.table import Table

        table = Table(title=self.title, show_header=False, min_width=60)
        table.add_column(style="cyan")
        table.add_column()
        s = self.loop.status
        if s is None:
            table.add_row("status", "starting: open devices, tare, arm")
            return table
        c = self.loop.counters

        def age(x: float) -> str:
            return "never" if math.isinf(x) else f"{x * 1e3:.0f} ms"

        table.add_row("time", f"{s.t_s:.1f} s (cycle {s.cycle})")
        table.add_row("state / mode", f"[bold]{s.state}[/] / {s.mode}")
        table.add_row("u_d / omega_d", f"{s.u_d:+.3f} m/s / {s.omega_d:+.3f} rad/s")
        table.add_row("command", f"{s.command.u_mps:+.3f} m/s / {s.command.omega_radps:+.3f} "
                                 f"rad/s" + (f"  [yellow]({s.gate})[/]" if s.gate else ""))
        table.add_row("damping", "-" if math.isnan(s.damping_ns_per_m)
                      else f"{s.damping_ns_per_m:.2f} N·s/m")
        table.add_row("F_h / tau_h", f"{s.force_n:+.2f} N / {s.torque_nm:+.2f} N·m")
        table.add_row("hands on", "[green]yes[/]" if s.hands_on else "[red]no[/]")
        clear = "nothing near" if math.isinf(s.clearance_m) else f"{s.clearance_m:.2f} m"
        table.add_row("shield / clearance", ("[bold red]BLIND[/] " if s.blind else "")
                      + f"{s.shield} / {clear}")
        table.add_row("F/T age / scan age", f"{age(s.ft_age_s)} / {age(s.lidar_age_s)}")
        table.add_row("stale F/T / lidar", f"{c.ft_stale_events} / {c.lidar_stale_events}")
        table.add_row("dropped NaN / over-range", f"{c.ft_dropped_nan} / "
                                                  f"{c.ft_dropped_over_range}")
        return table


def render_summary(result: LoopResult, title: str, log: Path | None, console: Any) -> None:
    """The end-of-run tables: timing, safety counters, what the controller did."""
    from rich.table import Table

    t = Table(title=title, show_header=False)
    t.add_column(style="cyan")
    t.add_column()
    reason = result.stop_reason if result.fault is None else \
        f"[bold red]fault[/]: {_escape(result.fault)}"
    t.add_row("stopped by", reason)
    t.add_row("duration / cycles", f"{result.duration_s:.2f} s / {result.cycles} at "
                                   f"{result.rate_hz:g} Hz")
    t.add_row("period p50 / p99 / max", _fmt_ms(result.period) + " ms")
    t.add_row("jitter p50 / p99 / max", _fmt_ms(result.jitter) + " ms")
    t.add_row("work p50 / p99 / max", _fmt_ms(result.work) + " ms")
    t.add_row("F/T frame -> command", _fmt_ms(result.latency) + " ms")
    t.add_row("overruns", str(result.overruns))
    s = result.safety
    t.add_row("F/T dropped NaN / over-range", f"{s.ft_dropped_nan} / {s.ft_dropped_over_range}")
    t.add_row("F/T stale events (cycles)", f"{s.ft_stale_events} ({s.ft_stale_cycles})")
    t.add_row("lidar stale events (cycles)", f"{s.lidar_stale_events} ({s.lidar_stale_cycles})")
    t.add_row("hands-off stops", str(s.hands_off_stops))
    t.add_row("safety stops", str(s.safety_stops))
    if s.input_errors or s.log_errors:
        t.add_row("input / log errors", f"{s.input_errors} / {s.log_errors}")
    t.add_row("shield interventions (time)", f"{s.shield_interventions} "
                                             f"({s.shield_cycles / result.rate_hz:.1f} s)")
    t.add_row("blind lidar", f"{s.blind_cycles / result.rate_hz:.1f} s")
    minutes = result.duration_s / 60.0
    t.add_row("state switches", f"{s.state_switches}"
              + (f" ({s.state_switches / minutes:.1f} per min)" if minutes > 0 else ""))
    t.add_row("min clearance (lidar)", f"nothing within {result.clearance_reach_m:.2f} m"
              if math.isinf(result.min_lidar_clearance_m)
              else f"{result.min_lidar_clearance_m:.3f} m")
    t.add_row("states", " -> ".join(result.states_visited) or "-")
    t.add_row("u_cmd min..max", f"{result.min_u_cmd_mps:+.3f}..{result.max_u_cmd_mps:+.3f} m/s")
    t.add_row("|omega_cmd| max", f"{result.max_abs_omega_cmd_radps:.3f} rad/s")
    t.add_row("shutdown", ", ".join(result.shutdown))
    if log is not None:
        t.add_row("log", f"{_escape(str(log))} "
                         f"({sum(result.log_counts.values())} messages)")
    console.print(t)


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text)


def _confirm_hands_off(flag: dict[str, bool]) -> None:
    from rich.console import Console

    Console(stderr=True).print("[bold]Take your hands off both handles[/] (tare), then press "
                               "Enter; Ctrl-C aborts.")
    flag["prompting"] = True
    try:
        sys.stdin.readline()
    finally:
        flag["prompting"] = False


def run_command(
    hardware: Annotated[bool, typer.Option("--hardware", help="Drive the real robot of "
                                           "--robot (default: the simulator).")] = False,
    robot: Annotated[str | None, typer.Option("--robot", help="Robot profile YAML, or a "
                                              "shipped one (iwalk, emulated).")] = None,
    emulate: Annotated[bool, typer.Option("--emulate", help="With --hardware: start the "
                                          "protocol emulators in this process and use "
                                          "emulated.yaml.")] = False,
    params: Annotated[Path | None, typer.Option("--params", help="Admittance params.yaml "
                                                "(walker identify --out).")] = None,
    log: Annotated[Path | None, typer.Option("--log", help="Write a run log (ROS 2 bag, "
                                             "MCAP) into this new folder.")] = None,
    overwrite_log: Annotated[bool, typer.Option("--overwrite-log", help="Replace an existing "
                                                "run log folder.")] = False,
    duration: Annotated[float | None, typer.Option("--duration", help="Stop after this many "
                                                   "seconds (default: until Ctrl-C).")] = None,
    yes: Annotated[bool, typer.Option("--yes", "-y", help="Do not ask for hands off before "
                                      "the tare (needed without a terminal).")] = False,
    headless: Annotated[bool, typer.Option("--headless", help="Simulator: no GUI even when "
                                           "a DISPLAY is set.")] = False,
    map_name: Annotated[str, typer.Option("--map", help="Simulator: shipped map name or map "
                                          "YAML.")] = "open_hall",
    seed: Annotated[int, typer.Option("--seed", help="Simulator: seed of the noise and, "
                                      "with --scenario, of the randomised user (as walker "
                                      "sim --seed).")] = 0,
    scenario: Annotated[str | None, typer.Option("--scenario", help="Simulator: run this "
                                                 "scenario's map, start and user (walker sim "
                                                 "--list) instead of --map.")] = None,
    clock: Annotated[str, typer.Option("--clock", help="Simulator: 'real' paces it to the "
                                       "wall clock; 'sim' runs on simulated time as fast as "
                                       "it goes, the loop walker sim runs (needs "
                                       "--scenario).")] = "real",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout, "
                                          "nothing else.")] = False,
    controller: Annotated[str, typer.Option("--controller", help=CONTROLLER_HELP)] = "iwalk",
    live: Annotated[bool, typer.Option("--live", help="Serve the run over the Foxglove "
                                       "WebSocket protocol while it runs (needs the live "
                                       "extra): the run log's topics, with or without "
                                       "--log.")] = False,
    live_host: Annotated[str, typer.Option("--live-host", help="Interface the live view "
                                           "listens on (127.0.0.1: this machine only).")
                         ] = "127.0.0.1",
    live_port: Annotated[int, typer.Option("--live-port", help="Port of the live view (0: any "
                                           "free one).")] = 8765,
) -> None:
    """Run the controller in real time on the robot (--hardware) or on the simulator."""
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise typer.BadParameter("must be a positive number of seconds", param_hint="--duration")
    if clock not in ("real", "sim"):
        raise typer.BadParameter(f"must be 'real' or 'sim', got {clock!r}", param_hint="--clock")
    if hardware and (scenario is not None or clock != "real"):
        raise typer.BadParameter("--scenario and --clock are for the simulator, not --hardware",
                                 param_hint="--scenario" if scenario else "--clock")
    if clock == "sim" and scenario is None:
        raise typer.BadParameter("--clock sim needs --scenario NAME (walker sim --list)",
                                 param_hint="--clock")
    if seed < 0:
        raise typer.BadParameter(f"must be >= 0, got {seed}", param_hint="--seed")
    if emulate and not hardware:
        raise typer.BadParameter("--emulate needs --hardware", param_hint="--emulate")
    if robot is not None and not hardware:
        raise typer.BadParameter("--robot needs --hardware (the simulator has its own robot)",
                                 param_hint="--robot")
    if hardware and robot is None and not emulate:
        raise typer.BadParameter("--hardware needs --robot PROFILE (or --emulate)",
                                 param_hint="--robot")
    if hardware and not yes and not sys.stdin.isatty():
        raise typer.BadParameter("the tare needs the hands off the handles: confirm it on a "
                                 "terminal, or pass --yes when nobody touches them (e.g. in CI)",
                                 param_hint="--yes")
    checked_controller(controller)
    from rich.console import Console

    err = Console(stderr=True, highlight=False, soft_wrap=True)
    config = WalkerConfig()
    if params is not None:
        config = apply_params(config, params)

    emulated: Any = None
    make_loop: Any = None
    occ_map: Any = None  # the simulator's map, for the run log's /map
    laser: Any = None  # the lidar's mount, for the run log's /tf_static
    server: Any = None
    if live:
        from walker.cli.sim_cmd import start_live_view

        server = start_live_view(live_host, live_port)  # before anything is powered
    try:
        if hardware:
            from walker.runtime.hardware_io import HardwareIO
            from walker.runtime.profile import load_profile

            env: dict[str, str] = dict(os.environ)
            if emulate:
                from walker.runtime.emulation import EmulatedRobot

                emulated = EmulatedRobot(lifetime_s=(duration or 24 * 3600.0) + 60.0).start()
                env.update(emulated.environment())
            profile = load_profile(robot or "emulated", env=env)
            config = profile.controller_config(config)
            io: Any = HardwareIO(profile)
            safety = profile.safety
            title = f"walker run: {profile.name}"
            if emulate:
                title += " (emulators in this process)"
        elif clock == "sim":
            from walker.cli.sim_cmd import sim_laser_mount
            from walker.sim.battery import randomised
            from walker.sim.env import SimEnv
            from walker.sim.harness import SIM_SAFETY, build_sim_loop
            from walker.sim.scenario import find_scenario

            sc = randomised(find_scenario(scenario or ""), seed)
            env = SimEnv(sc)
            occ_map = env.occ_map
            laser = sim_laser_mount(env.rollator_params)

            def make_loop(log: Any, on_armed: Any) -> ControlLoop:
                return build_sim_loop(env, config, seed, log=log, on_armed=on_armed,
                                      controller=controller)[2]

            io = None
            safety = SIM_SAFETY
            map_name = sc.map
            title = f"walker run: simulator, {sc.name} on simulated time"
        else:
            from walker.sim.realtime_io import SimIO

            gui = bool(os.environ.get("DISPLAY")) and not headless
            sc = None
            if scenario is not None:
                from walker.sim.battery import randomised
                from walker.sim.scenario import find_scenario

                sc = randomised(find_scenario(scenario), seed)
                map_name = sc.map
            from walker.world.maps import load_map
            from walker.world.plan_cycle import resolve_map

            # Here, not in the simulation thread: a wrong --map is one line with a
            # suggestion, as in `walker plan`.
            occ_map = load_map(resolve_map(map_name))
            from walker.sim.rollator_params import RollatorParams, controller_config

            config = controller_config(RollatorParams(), config)  # the simulated robot's facts
            io = SimIO(map_name=map_name, gui=gui, seed=seed, scenario=sc)
            safety = SafetyConfig()
            title = f"walker run: simulator ({sc.name if sc else map_name})"
        if laser is None:
            laser = _laser_mount(config)
        result = _run(io, config, safety, log, overwrite_log, duration, yes or not hardware,
                      emulated, title, as_json, err, make_loop=make_loop, occ_map=occ_map,
                      controller=controller, server=server, laser_mount=laser)
    finally:
        if server is not None:
            server.close()  # the run log closed it already, unless start-up failed
        if emulated is not None:
            emulated.stop()

    data = {"mode": "hardware" if hardware else "sim",
            "robot": (robot or "emulated") if hardware else None,
            "emulated": bool(emulate), "log": str(log) if log is not None else None,
            "controller": controller,
            **result.to_json()}
    if not hardware:
        data["sim"] = {"map": map_name, "seed": seed, "scenario": scenario, "clock": clock}
        if clock == "real":
            data["sim"].update(slip_s=io.slip_s, physics_rate=io.real_time_factor())
    if as_json:
        echo_json(data)
    else:
        render_summary(result, title, log, TableConsole())
    if result.stop_reason == "fault":
        err.print(f"[bold red]error:[/] {_escape(result.fault or 'fault')}")
        raise typer.Exit(3)


def _run(io: Any, config: WalkerConfig, safety: SafetyConfig, log_dir: Path | None,
         overwrite: bool, duration: float | None, yes: bool, emulated: Any, title: str,
         as_json: bool, err: Any, make_loop: Any = None, occ_map: Any = None,
         controller: str = "iwalk", server: Any = None, laser_mount: Any = None) -> LoopResult:
    """Run the loop (`make_loop(log, on_armed)` builds it; default: over `io`, with the
    `--controller` named) with signals and the live view. One run log takes --log's folder
    and --live's server (`server`, an outlet), so both get the same messages."""
    from walker.control.loading import make_controller

    run_log = None
    if log_dir is not None or server is not None:
        from walker.io.runlog import RunLog

        run_log = RunLog(log_dir, overwrite=overwrite, occupancy_map=occ_map,
                         outlets=[server] if server is not None else (),
                         laser_mount=laser_mount)
    live: Any = None

    def on_armed() -> None:
        nonlocal live
        if emulated is not None:
            emulated.start_user()
        if not as_json and err.is_terminal:
            from rich.live import Live

            live = Live(LiveView(loop, title), console=err, refresh_per_second=5,
                        transient=True)
            live.start()

    if make_loop is not None:
        loop = make_loop(run_log, on_armed)
    else:
        from walker.runtime.loop import ControlLoop

        loop = ControlLoop(io, make_controller(controller, config), safety=safety, log=run_log,
                           on_armed=on_armed, describe={"controller": controller, "clock": "real",
                                                        "title": title})
    stop = threading.Event()
    flag = {"prompting": False}

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()
        if flag["prompting"]:
            raise KeyboardInterrupt  # leave the prompt; nothing is powered yet

    main = threading.current_thread() is threading.main_thread()
    previous = {}
    if main:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    try:
        confirm = None if yes else (lambda: _confirm_hands_off(flag))
        try:
            return loop.run(duration, stop=stop, confirm_tare=confirm)
        except KeyboardInterrupt:
            err.print("aborted before the drives were enabled")
            raise typer.Exit(1) from None
    finally:
        if live is not None:
            live.stop()
        if run_log is not None:
            run_log.close()  # the loop closed it already unless start-up failed
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _laser_mount(config: WalkerConfig) -> Any:
    """The lidar's mount in base_link from the controller's configuration (the robot
    profile's, or the simulated robot's)."""
    from walker.core.messages import Pose2D

    grid = config.grid
    return Pose2D(grid.lidar_x_m, grid.lidar_y_m, grid.lidar_yaw_rad)


def register(app: typer.Typer) -> None:
    """Add `walker run` to the root app (picked up by `walker.cli.app`)."""
    app.command("run")(run_command)
