"""Helpers for running the real-time loop against the protocol emulators (test_run_loop*.py).

`EmulatedRobot` (walker.runtime.emulation) starts the emulators of `emulated.yaml` in this
process; `run_loop` runs `ControlLoop` + `HardwareIO` on it for a while, firing scripted
actions (hands, fault injection) at given times since arming from the loop's own cycle hook,
and keeps every cycle's status with the emulated drive's wheel speeds right after the command.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from walker.core.controller import Controller
from walker.runtime.emulation import EmulatedRobot
from walker.runtime.hardware_io import HardwareIO
from walker.runtime.loop import ControlLoop, CycleStatus, LoopResult
from walker.runtime.profile import RobotProfile, load_profile, profile_from_dict

GRIP_N = 8.0
PUSH_N = 15.0
CPR = 4096  # emulated.yaml: encoder counts per wheel revolution
WHEEL_RADIUS_M = 0.10


def walk_script(emu: EmulatedRobot, grip_at: float = 0.1, push_at: float = 0.4
                ) -> list[tuple[float, Callable[[], None]]]:
    """Grip, then push (the grip bias is captured before the push, SPEC 2)."""
    return [(0.0, lambda: emu.set_hands(0.0, 0.0, 0.0)),
            (grip_at, lambda: emu.set_hands(GRIP_N, 0.0, 0.0)),
            (push_at, lambda: emu.set_hands(GRIP_N, PUSH_N, PUSH_N))]


def emulated_profile(emu: EmulatedRobot, data_patch: Callable[[dict], None] | None = None,
                     **safety: Any) -> RobotProfile:
    """emulated.yaml for these emulators, with a short tare and optional changes."""
    if data_patch is None:
        profile = load_profile("emulated", env=emu.environment())
    else:
        import yaml

        from walker.runtime.profile import resolve_profile_path

        data = yaml.safe_load(resolve_profile_path("emulated").read_text())
        data_patch(data)
        profile = profile_from_dict(data, "emulated.yaml:", emu.environment())
    return dataclasses.replace(profile, safety=dataclasses.replace(
        profile.safety, tare_s=0.2, **safety))


@dataclass
class Cycle:
    t_s: float
    status: CycleStatus
    speeds_qpps: tuple[int, int]


@dataclass
class Run:
    result: LoopResult
    cycles: list[Cycle]
    fired: dict[float, float]  # scheduled time -> loop time the action ran, s

    def after(self, t_s: float) -> list[Cycle]:
        return [c for c in self.cycles if c.t_s >= t_s]

    def first(self, predicate: Callable[[Cycle], bool], after: float) -> float:
        return next(c.t_s for c in self.after(after) if predicate(c))


def run_loop(emu: EmulatedRobot, duration_s: float | None,
             script: list[tuple[float, Callable[[], None]]], *,
             profile: RobotProfile | None = None, stop: Any = None,
             **loop_kwargs: Any) -> Run:
    """Run the loop on the emulators; `script` is (time since arming s, action) pairs."""
    profile = profile or emulated_profile(emu)
    io = HardwareIO(profile)
    pending = sorted(script, key=lambda e: e[0])
    cycles: list[Cycle] = []
    fired: dict[float, float] = {}

    def on_cycle(status: CycleStatus) -> None:
        while pending and status.t_s >= pending[0][0]:
            t, action = pending.pop(0)
            action()
            fired[t] = status.t_s
        cycles.append(Cycle(status.t_s, status, tuple(emu.drive.speeds)))

    emu.set_hands(0.0, 0.0, 0.0)
    loop = ControlLoop(io, Controller(profile.controller_config()), safety=profile.safety,
                       limits=profile.limits.base(), on_cycle=on_cycle, **loop_kwargs)
    return Run(loop.run(duration_s, stop=stop), cycles, fired)


def wheel_qpps(u_mps: float, omega_radps: float, track_m: float = 0.5) -> tuple[int, int]:
    """What emulated.yaml's RoboClaw receives for a command (no wheel speed limit reached)."""
    per_rad = CPR / (2 * math.pi)
    left = (u_mps - omega_radps * track_m / 2) / WHEEL_RADIUS_M
    right = (u_mps + omega_radps * track_m / 2) / WHEEL_RADIUS_M
    return round(left * per_rad), round(right * per_rad)
