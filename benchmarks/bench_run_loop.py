"""Benchmark of the real-time loop (SPEC 1, 11): period jitter and F/T-frame-to-command latency.

`ControlLoop` + `HardwareIO` on `worlds/robots/emulated.yaml` drive the protocol emulators
(SensONE x2 on ptys, SCIP server, RoboClaw on a pty) with a scripted user pushing. By default
each device's emulator runs in a process of its own, as each real device has its own
processor (in one process, the SCIP server's milliseconds of Python per scan would delay the
RoboClaw's answers); `--same-process` runs them all in this process (`EmulatedRobot`), which
adds their threads' interpreter contention to the loop's tail.

Reported per configuration:

- period: cycle start to start, p50/p99/max (ms), and jitter: cycle start minus its deadline;
- work: time spent in a cycle (device round trips included: the RoboClaw answers every
  command and encoder read over its pty);
- overruns: cycles that ended after the next deadline;
- latency, loop: the newest F/T frame's receive stamp (the reader thread's) to its command
  being sent;
- latency, end to end: the emulator writing a frame into its pty to the command computed from
  it being sent (both on CLOCK_MONOTONIC, which is system-wide). This includes the pty, the
  reader thread and the wait for the next cycle.

Configurations: the defaults (cycles aligned 1 ms after the F/T frames' arrival phase, thread
switch interval 0.5 ms) and, for comparison, without alignment and with Python's default 5 ms
switch interval.

Both are measured in the same run as bare 100 Hz loops that do nothing (`time.sleep` to each
deadline; and with the scheduler's spin before it), whose jitter is the machine's floor; the
loop's own share of p99 jitter is its excess over the bare `time.sleep` loop.

Run: `python benchmarks/bench_run_loop.py [--seconds S] [--same-process] [--json]`. Needs
pyserial (the emulators are `walker.hardware.emulators`).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from typing import Any

import numpy as np

from walker.core.controller import Controller
from walker.hardware.emulators import roboclaw, scip, sensone
from walker.runtime.emulation import ROOM_M, EmulatedRobot
from walker.runtime.hardware_io import HardwareIO
from walker.runtime.loop import ControlLoop, CycleStatus
from walker.runtime.loop_config import LoopConfig
from walker.runtime.profile import load_profile

CMD_SET_SERIAL_TIMEOUT = 14


def _sensors(conn: Any, stop: Any, armed: Any, lifetime_s: float) -> None:
    """Child process: both handle sensors and the scripted user (from arming on)."""
    left = sensone.SensONEEmulator(max_lifetime_s=lifetime_s)
    right = sensone.SensONEEmulator(max_lifetime_s=lifetime_s)
    left.record_write_times = True
    with left, right:
        conn.send({"WALKER_FT_LEFT_PORT": left.port, "WALKER_FT_RIGHT_PORT": right.port})
        armed.wait(lifetime_s)
        t0 = time.monotonic()
        while not stop.wait(0.01):  # the user of EmulatedRobot.start_user, in short
            phase = (time.monotonic() - t0) % 6.0
            grip = 8.0 if 0.3 <= phase < 5.0 else 0.0
            push = 15.0 if 0.8 <= phase < 4.0 else 0.0
            left.set_wrench((0.0, grip, push))
            right.set_wrench((0.0, grip, push))
        conn.send(dict(left.frames_written_at))


def _lidar(conn: Any, stop: Any, lifetime_s: float) -> None:
    """Child process: the SCIP server (encoding a scan costs it milliseconds of Python)."""
    with scip.ScipEmulator(lambda t: scip.synthetic_room(t, **ROOM_M),
                           max_lifetime_s=lifetime_s) as lidar:
        conn.send({"WALKER_LIDAR_HOST": str(lidar.host), "WALKER_LIDAR_PORT": str(lidar.port)})
        stop.wait(lifetime_s)


def _drive(conn: Any, stop: Any, armed: Any, lifetime_s: float) -> None:
    """Child process: the RoboClaw; tells the sensors' process when the loop arms."""
    with roboclaw.RoboClawEmulator(max_lifetime_s=lifetime_s) as drive:
        conn.send({"WALKER_DRIVE_PORT": drive.port})
        while not stop.wait(0.005):
            if CMD_SET_SERIAL_TIMEOUT in drive.packets:
                armed.set()


class _TracingIO(HardwareIO):
    """Remembers which left-sensor frame (its device timestamp) each cycle used."""

    used_ts: int | None = None

    def read_wrenches(self):  # type: ignore[no-untyped-def]
        out = super().read_wrenches()
        frame = self._ft[0].latest_frame()  # type: ignore[index, union-attr]
        self.used_ts = frame.frame.timestamp_us if frame is not None else None
        return out


def _pct(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples, dtype=np.float64) * 1e3
    if a.size == 0:
        return {"p50_ms": float("nan"), "p99_ms": float("nan"), "max_ms": float("nan"), "n": 0}
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "n": int(a.size)}


def bare_sleep_loop(seconds: float, spin_s: float = 0.0) -> dict[str, Any]:
    """A 100 Hz loop that does nothing: `time.sleep` to each absolute deadline (and, with
    `spin_s`, the scheduler's busy wait for its last part). Its start jitter is the floor the
    machine and the interpreter set; the control loop's excess over it is its own share."""
    period, clock = 0.01, time.monotonic
    t0 = clock() + period
    jitter = []
    for k in range(int(seconds / period)):
        deadline = t0 + k * period
        wait = deadline - clock() - spin_s
        if wait > 0:
            time.sleep(wait)
        while clock() < deadline:
            pass
        jitter.append(clock() - deadline)
    return {"jitter": _pct(jitter)}


def bench(seconds: float, same_process: bool, loop_config: LoopConfig) -> dict[str, Any]:
    procs: list[Any] = []
    if same_process:
        emu = EmulatedRobot(lifetime_s=seconds + 30).start()
        emu.left_ft.record_write_times = True
        env = emu.environment()
    else:
        # One process per device, as each real device has its own processor.
        ctx = multiprocessing.get_context("spawn")
        stop, armed = ctx.Event(), ctx.Event()
        life = seconds + 30
        env = {}
        pipes = []
        for target, args in ((_sensors, (stop, armed, life)), (_lidar, (stop, life)),
                             (_drive, (stop, armed, life))):
            conn, child = ctx.Pipe()
            proc = ctx.Process(target=target, args=(child, *args), daemon=True)
            proc.start()
            procs.append(proc)
            pipes.append(conn)
            env.update(conn.recv())
    uses: list[tuple[int, float]] = []
    try:
        profile = load_profile("emulated", env=env)
        io = _TracingIO(profile)
        last = [None]

        def on_cycle(status: CycleStatus) -> None:
            sent = time.monotonic()  # just after the command went out
            if io.used_ts is not None and io.used_ts != last[0]:
                uses.append((io.used_ts, sent))
                last[0] = io.used_ts

        loop = ControlLoop(io, Controller(profile.controller_config()), safety=profile.safety,
                           limits=profile.limits.base(), loop=loop_config, on_cycle=on_cycle,
                           on_armed=(emu.start_user if same_process else None))
        result = loop.run(seconds)
    finally:
        if same_process:
            written_at = dict(emu.left_ft.frames_written_at)
            emu.stop()
        else:
            stop.set()
            written_at = pipes[0].recv()
            for proc in procs:
                proc.join(timeout=5)
    end_to_end = [sent - written_at[ts] for ts, sent in uses if ts in written_at]
    out = result.to_json()
    return {
        "cycles": result.cycles,
        "period": out["period"], "jitter": out["jitter"], "work": out["work"],
        "overruns": result.overruns,
        "latency_loop": out["latency"],
        "latency_end_to_end": _pct(end_to_end),
        "ft_stale_events": result.safety.ft_stale_events,
        "max_u_cmd_mps": result.max_u_cmd_mps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="run length per config, s")
    parser.add_argument("--same-process", action="store_true",
                        help="run the emulators in this process")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    configs = {
        "default (aligned, switch 0.5 ms)": LoopConfig(),
        "unaligned, switch 5 ms": LoopConfig(align_margin_s=None,
                                             switch_interval_s=sys.getswitchinterval()),
    }
    spin = LoopConfig().spin_s
    floors = {"bare time.sleep loop": bare_sleep_loop(args.seconds),
              f"bare sleep + {spin * 1e3:g} ms spin": bare_sleep_loop(args.seconds, spin)}
    results = {name: bench(args.seconds, args.same_process, cfg) for name, cfg in configs.items()}
    floor_p99 = floors["bare time.sleep loop"]["jitter"]["p99_ms"]
    if args.json:
        print(json.dumps({"same_process": args.same_process, "seconds": args.seconds,
                          "floors": floors, "results": results,
                          "loop_share_of_p99_jitter_ms": {
                              name: r["jitter"]["p99_ms"] - floor_p99
                              for name, r in results.items()}}, indent=2))
        return
    where = "in this process" if args.same_process else "each in a process of its own"
    print(f"walker run loop, 100 Hz, {args.seconds:g} s per configuration, emulators {where}")
    for name, f in floors.items():
        p = f["jitter"]
        print(f"{name:32s} jitter p50 {p['p50_ms']:7.3f} ms  p99 {p['p99_ms']:7.3f} ms  "
              f"max {p['max_ms']:7.3f} ms")
    for name, r in results.items():
        print(f"\n{name}: {r['cycles']} cycles, {r['overruns']} overruns, "
              f"{r['ft_stale_events']} F/T stale events, max u_cmd {r['max_u_cmd_mps']:.2f} m/s")
        for key in ("period", "jitter", "work", "latency_loop", "latency_end_to_end"):
            p = r[key]
            print(f"  {key:20s} p50 {p['p50_ms']:7.3f} ms  p99 {p['p99_ms']:7.3f} ms  "
                  f"max {p['max_ms']:7.3f} ms  (n={p['n']})")
        print(f"  the loop's own share of p99 jitter (over the bare sleep loop): "
              f"{r['jitter']['p99_ms'] - floor_p99:.3f} ms")


if __name__ == "__main__":
    main()
