"""Demonstrations from the simulator: the user pushes the unmotorised rollator (SPEC 4).

`record_demos` runs the thesis' basic movements (the `free_space.yaml` family) with the drives
off, `reps` times per speed from slightly different starts and with differently drawn users,
and writes each as a recording `walker identify` reads: CSV (CONTRACTS.md) or a ROS 2 MCAP bag.
The recorded push is the raw F/T Z reading of each handle (bias included, as on the robot), the
velocity the encoder odometry.

The unmotorised rollator's true passive dynamics are known in closed form from the URDF
(`walker.sim.rollator_params.passive_dynamics`). Demonstrations use `RECORD_ROLLATOR`, tuned so
that the simulated rollator behaves like the first-order model the closed form and SPEC 3
assume:

* the drives' bearing friction is zero: the admittance model has no Coulomb term, so a real
  one would bias the fitted damping by F_c / F;
* the caster swivel damping is 0.013 N·m·s/rad: turning in place swings both casters through
  90 degrees, and with the default 0.002 they snap round and drag, which makes the yaw step
  response faster than J / b_a (a first-order fit gives J = 3.0 instead of 3.99 kg·m²); at
  0.013 the first-order fit of the step response gives J within 1 % of the closed form, and b_a
  within 0.5 %.

What the F/T sensors see is the body beyond them: the grips (2 x `handle_mass_kg`) are on the
user's side, so `sensed_dynamics` subtracts their mass and yaw inertia.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from walker.errors import InputError
from walker.learn.recordings import MOVEMENTS, Recording, write_csv
from walker.sim.battery import randomise_user
from walker.sim.harness import RunResult, SimRun
from walker.sim.parallel import run_tasks, worker_count
from walker.sim.rollator_params import RollatorParams, passive_dynamics
from walker.sim.scenario import find_scenario

TRAINING_MOVEMENTS = ("forward", "backward", "back_forth", "turn360_left", "turn360_right",
                      "left_right")
SPEEDS = ("slow", "medium", "fast")
RECORD_ROLLATOR = RollatorParams(bearing_friction_nm=0.0, swivel_damping_nms=0.013)
RECORD_RATE_HZ = 100.0
START_JITTER_M = 0.3
START_JITTER_RAD = 0.15


def sensed_dynamics(params: RollatorParams = RECORD_ROLLATOR) -> dict[str, float]:
    """Closed-form parameters identification should find from the handle sensors.

    Returns mass (kg), linear damping (N·s/m), yaw inertia (kg·m²) and angular damping
    (N·m·s) of the unmotorised rollator without its grips, which sit beyond the sensors.
    """
    pd = passive_dynamics(params)
    grips = 2 * params.handle_mass_kg
    grip_yaw = grips * (params.handle_x_m ** 2 + params.handle_offset_m ** 2)
    return {
        "mass_kg": pd.equivalent_mass_kg - grips,
        "linear_damping_ns_per_m": pd.linear_damping_ns_per_m,
        "inertia_kgm2": pd.equivalent_yaw_inertia_kgm2 - grip_yaw,
        "angular_damping_nms": pd.angular_damping_nms,
    }


def demo_scenario(movement: str, speed: str, rep: int, seed: int):  # type: ignore[no-untyped-def]
    """The free-space scenario of a movement, unmotorised, with a start and user from the rep."""
    if movement not in MOVEMENTS:
        raise InputError(f"unknown movement {movement!r}; expected one of {', '.join(MOVEMENTS)}")
    sc = find_scenario(f"{movement.replace('_', '-')}-{speed}")
    rng = np.random.default_rng([seed, rep, MOVEMENTS.index(movement), SPEEDS.index(speed)])
    x, y, yaw = sc.start
    start = (x + rng.uniform(-START_JITTER_M, START_JITTER_M),
             y + rng.uniform(-START_JITTER_M, START_JITTER_M),
             yaw + rng.uniform(-START_JITTER_RAD, START_JITTER_RAD))
    user = randomise_user(sc.user, rng) if rep > 0 else sc.user
    return dataclasses.replace(sc, motorised=False, start=start, user=user)


def to_recording(result: RunResult, movement: str, speed: str, path: Path) -> Recording:
    """The trace of a run as a recording (raw push Z, encoder v and omega) at 100 Hz.

    Control ticks fall 2 or 3 physics steps apart (240 Hz clock, 100 Hz average); the robot's
    logger samples on an even 100 Hz clock, so the trace is interpolated onto one.
    """
    tr = result.trace
    t0 = tr["t"][0]
    t = np.arange(0.0, tr["t"][-1] - t0, 1.0 / RECORD_RATE_HZ)
    series = {k: np.interp(t, tr["t"] - t0, tr[k]) for k in (
        "raw_left_fz", "raw_right_fz", "v_odom", "omega_odom", "v_true", "omega_true",
        "user_force", "user_torque")}
    return Recording(
        path=path, movement=movement, speed=speed, t=t,
        left_fz=series["raw_left_fz"], right_fz=series["raw_right_fz"],
        v=series["v_odom"], omega=series["omega_odom"],
        extras={k: series[k] for k in ("v_true", "omega_true", "user_force", "user_torque")},
    )


def check_record_options(out_dir: Path, movements: Sequence[str], reps: int, fmt: str,
                         seed: int = 0) -> None:
    """Refuse bad options before any run: unknown movements, reps < 1, unknown format, or an
    output folder that already holds files (new demonstrations must not mix with old ones)."""
    if reps < 1:
        raise InputError(f"--reps must be >= 1, got {reps}")
    if seed < 0:
        raise InputError(f"--seed must be >= 0, got {seed}")
    if fmt not in ("csv", "mcap"):
        raise InputError(f"--format must be csv or mcap, got {fmt!r}")
    for movement in movements:
        if movement not in MOVEMENTS:
            raise InputError(
                f"unknown movement {movement!r}; expected one of {', '.join(MOVEMENTS)}"
            )
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise InputError(f"--out {out_dir}: already exists and is not an empty folder; "
                         "choose a new one so old and new demonstrations do not mix")


def _record_one(task: tuple[str, str, int, int, str, Path]) -> Path:
    """One demonstration (a worker process's task): run it and write its file."""
    movement, speed, rep, seed, fmt, out_dir = task
    sc = demo_scenario(movement, speed, rep, seed)
    run_seed = int(np.random.default_rng([seed, rep]).integers(1, 2**31))
    name = f"{movement}_{speed}_{rep + 1}"
    if fmt == "csv":
        result = SimRun(sc, seed=run_seed, rollator=RECORD_ROLLATOR).run()
        return write_csv(to_recording(result, movement, speed, out_dir / f"{name}.csv"),
                         out_dir / f"{name}.csv")
    from walker.io.runlog import RunLog

    path = out_dir / name
    run_log = RunLog(path)
    try:
        SimRun(sc, seed=run_seed, rollator=RECORD_ROLLATOR).run(log=run_log)
    finally:
        run_log.close()
    return path


def record_demos(
    out_dir: Path,
    movements: Sequence[str] = TRAINING_MOVEMENTS,
    reps: int = 3,
    fmt: Literal["csv", "mcap"] = "csv",
    seed: int = 1,
    on_done: Callable[[Path], None] | None = None,
    jobs: int = 1,
) -> list[Path]:
    """Record movements x speeds x reps demonstrations into `out_dir`, in up to `jobs`
    processes (each demonstration is the same whatever the number); returns the files."""
    check_record_options(out_dir, movements, reps, fmt, seed)
    tasks = [(movement, speed, rep, seed, fmt, out_dir)
             for movement in movements for speed in SPEEDS for rep in range(reps)]
    worker_count(jobs, len(tasks))  # refuse a bad --jobs before creating the folder
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for path in run_tasks(_record_one, tasks, jobs):
        written.append(path)
        if on_done is not None:
            on_done(path)
    return written
