"""`walker sim record`: demonstrations of the unmotorised sim rollator for `walker identify`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from walker.cli.sim_cmd import app


@app.command("record")
def record(
    movements: Annotated[list[str] | None, typer.Option(
        "--movements", "-m", help="Movements to record (repeat the option); default the six "
        "training movements: forward backward back_forth turn360_left turn360_right "
        "left_right.")] = None,
    reps: Annotated[int, typer.Option(help="Repetitions per speed (3 speeds).")] = 3,
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("demos"),
    fmt: Annotated[str, typer.Option("--format", help="csv or mcap.")] = "csv",
    seed: Annotated[int, typer.Option(help="Seed of starts, users and sensor noise.")] = 1,
    jobs: Annotated[int, typer.Option(
        help="Parallel processes, at most one per CPU and per demonstration; the recordings "
        "do not depend on it.")] = 1,
) -> None:
    """Push the unmotorised rollator through the basic movements and write recordings."""
    from walker.sim.record import TRAINING_MOVEMENTS, check_record_options, record_demos

    chosen = tuple(movements) if movements else TRAINING_MOVEMENTS
    check_record_options(out, chosen, reps, fmt, seed)
    console = Console(stderr=True)
    with Progress(TextColumn("recording"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeRemainingColumn(), console=console) as progress:
        task = progress.add_task("demos", total=len(chosen) * 3 * max(reps, 0))
        files = record_demos(out, chosen, reps, fmt, seed,  # type: ignore[arg-type]
                             on_done=lambda _p: progress.advance(task), jobs=jobs)
    console.print(f"{len(files)} recordings written to {out}")
