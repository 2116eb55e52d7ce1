"""`walker identify`: learn the admittance parameters from demonstrations (SPEC 4, CONTRACTS.md).

Loads CSV files and ROS bags (progress on stderr), fits the linear and angular mass-damper
models (thesis T-13..T-19), prints the thesis' tables 1-3, the stacked estimates (T-35, T-36)
and the validation per movement and speed; `--json` prints one JSON object on stdout instead.
`--out` never replaces an existing params file without `--force`, and is written last, only
when everything else (fit, figures) succeeded.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer

from walker.cli.output import TableConsole, echo_json
from walker.errors import RecordingError
from walker.learn.identification import (
    EQUALIZE_MODES,
    MODEL_MOVEMENTS,
    IdentificationResult,
    IdentifyOptions,
    ModelFit,
    ValidationRow,
    check_params_target,
    identify,
    write_params,
)
from walker.learn.recordings import MOVEMENTS, SPEEDS, BagTopics, LoadResult, load_recordings

_OPTIONS = IdentifyOptions()
_TOPICS = BagTopics()


class EqualizeChoice(str, Enum):
    """How demonstrations are brought to one length before stacking (thesis 5.4.1)."""

    interpolate = "interpolate"
    sample = "sample"


_DEFAULT_EQUALIZE = EqualizeChoice(_OPTIONS.equalize)


def identify_command(
    recordings: Annotated[
        list[Path],
        typer.Argument(help="CSV files, .bag files, ROS 2 bag folders, or folders of them.",
                       show_default=False),
    ],
    equalize: Annotated[
        EqualizeChoice,
        typer.Option("--equalize", help="Equalise lengths: to the longest (interpolate) or "
                     "the shortest (sample)."),
    ] = _DEFAULT_EQUALIZE,
    window: Annotated[
        int, typer.Option("--window", help="Savitzky-Golay window, samples (odd).")
    ] = _OPTIONS.window,
    polyorder: Annotated[
        int, typer.Option("--polyorder", help="Savitzky-Golay polynomial order.")
    ] = _OPTIONS.polyorder,
    handle_offset: Annotated[
        float, typer.Option("--handle-offset", help="Handle distance d from the rotation axis, "
                            "m (tau_h = (F_R - F_L) d).")
    ] = _OPTIONS.handle_offset_m,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the parameters as params.yaml here "
                                     "(an existing file only with --force).")
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Let --out replace an existing file.")
    ] = False,
    plot: Annotated[
        # typer reads help as rich markup: "\\[" keeps "[plot]" from being taken for a style.
        Path | None, typer.Option("--plot", help="Write a validation figure per recording "
                                     "into this folder (needs walker\\[plot]).")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object on stdout, nothing else.")
    ] = False,
    skip_bad: Annotated[
        bool, typer.Option("--skip-bad", help="Skip unusable recordings (reported on stderr) "
                           "instead of stopping.")
    ] = False,
    left_topic: Annotated[
        str, typer.Option("--left-topic", help="Left handle WrenchStamped topic (bags).")
    ] = _TOPICS.left_wrench,
    right_topic: Annotated[
        str, typer.Option("--right-topic", help="Right handle WrenchStamped topic (bags).")
    ] = _TOPICS.right_wrench,
    odom_topic: Annotated[
        str, typer.Option("--odom-topic", help="Odometry topic (bags).")
    ] = _TOPICS.odom,
    joint_topic: Annotated[
        str | None, typer.Option("--joint-topic", help="JointState topic of the driven "
                                    "wheels, used instead of odometry (bags).")
    ] = None,
    wheel_radius: Annotated[
        float | None, typer.Option("--wheel-radius", help="Wheel radius, m (with "
                                      "--joint-topic).")
    ] = None,
    track: Annotated[
        float | None, typer.Option("--track", help="Distance between the driven wheels, m "
                                      "(with --joint-topic).")
    ] = None,
) -> None:
    """Learn the admittance parameters (m, b_l, J, b_a) from demonstrations (SPEC 4)."""
    if joint_topic and (wheel_radius is None or track is None):
        raise typer.BadParameter("--joint-topic needs --wheel-radius and --track")
    options = IdentifyOptions(window=window, polyorder=polyorder, equalize=equalize.value,
                              handle_offset_m=handle_offset)
    topics = BagTopics(left_wrench=left_topic, right_wrench=right_topic, odom=odom_topic,
                       joint_states=joint_topic, wheel_radius_m=wheel_radius, track_m=track)
    if out is not None:
        check_params_target(out, overwrite=force)  # before the work, not after it
    from rich.console import Console

    err = Console(stderr=True, highlight=False, soft_wrap=True)
    loaded = _load(recordings, topics, skip_bad, options.window, err)
    for path, reason in loaded.skipped:
        err.print(f"[yellow]skipped[/] {_escape(str(path))}: {_escape(reason)}")
    if not loaded.recordings:
        raise RecordingError(f"no usable recordings among {', '.join(map(str, recordings))} "
                             f"({len(loaded.skipped)} skipped)")
    result = identify(loaded.recordings, options)
    for note in result.notes:
        err.print(f"[yellow]note:[/] {_escape(note)}")
    figures = _plot(result, plot, err) if plot is not None else []
    if out is not None:
        write_params(result, out, overwrite=force)
    if as_json:
        data = result.to_json()
        data["skipped"] = [{"file": str(p), "reason": r} for p, r in loaded.skipped]
        data["params_file"] = str(out) if out is not None else None
        data["figures"] = [str(f) for f in figures]
        echo_json(data)
    else:
        _print_tables(result, TableConsole())
    if out is not None:
        err.print(f"wrote {_escape(str(out))}")
    if plot is not None:
        err.print(f"wrote {len(figures)} figure(s) to {_escape(str(plot))}")


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text)


def _load(paths: list[Path], topics: BagTopics, skip_bad: bool, window: int, err: Any
          ) -> LoadResult:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    with Progress(TextColumn("loading"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[name]}"), console=err, transient=True,
                  disable=not err.is_terminal) as bar:  # no stray lines in logs and pipes
        task = bar.add_task("load", total=None, name="")

        def progress(done: int, total: int, path: Path) -> None:
            bar.update(task, completed=done, total=total, name=path.name)

        return load_recordings(paths, topics, skip_bad, min_samples=window, progress=progress)


def _plot(result: IdentificationResult, folder: Path, err: Any) -> list[Path]:
    """Write the validation figures, showing progress on stderr (a bar, or a line each)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from walker.viz.plotting_identify import plot_validation

    rows = result.validation

    def announced() -> Iterator[ValidationRow]:
        for i, row in enumerate(rows, 1):
            err.print(f"figure {i}/{len(rows)}: {_escape(Path(row.file).name)}")
            yield row

    # plot_validation draws each row as it takes it from `validation`, so an iterator that
    # reports as it hands them out shows the progress of the real work.
    if err.is_terminal:
        with Progress(TextColumn("plotting"), BarColumn(), MofNCompleteColumn(),
                      console=err, transient=True) as bar:
            lazy = replace(result, validation=bar.track(rows))  # type: ignore[arg-type]
            return plot_validation(lazy, folder)
    lazy = replace(result, validation=announced())  # type: ignore[arg-type]
    return plot_validation(lazy, folder)


_UNITS = {
    "linear": ("m (kg)", "b_l (N·s/m)", "m/s"),
    "angular": ("J (kg·m²)", "b_a (N·m·s)", "rad/s"),
}
_THESIS_TABLE = {("linear", "sample"): 1, ("linear", "interpolate"): 2,
                 ("angular", "interpolate"): 3}


def _num(x: float | None, digits: int = 2) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _pm(value: float, se: float) -> str:
    return f"{value:.2f} ± {_num(se, 3)}"


def _table(title: str, columns: list[tuple[str, str]], caption: str | None = None) -> Any:
    from rich import box
    from rich.table import Table

    # A light box and no edge padding keep the widest table inside 80 columns.
    table = Table(title=title, caption=caption, box=box.SIMPLE_HEAD, pad_edge=False)
    for i, (name, justify) in enumerate(columns):
        table.add_column(name, justify=justify, no_wrap=True,  # type: ignore[arg-type]
                         style="cyan" if i == 0 else None)
    return table


def _print_tables(result: IdentificationResult, console: Any) -> None:
    for model in MODEL_MOVEMENTS:
        for mode in EQUALIZE_MODES:
            rows = [f for f in result.per_movement if f.model == model and f.equalize == mode]
            if not rows:
                continue
            mass, damp, unit = _UNITS[model]
            number = _THESIS_TABLE.get((model, mode))
            ref = f" (thesis table {number})" if number else ""
            after = "interpolation" if mode == "interpolate" else "sampling"
            table = _table(
                f"{model.capitalize()} model per movement, after {after}{ref}",
                [("movement", "left"), (mass, "right"), (damp, "right"), ("rec", "right"),
                 ("samples", "right"), (f"RMS {unit}", "right"), ("cond", "right")],
            )
            for f in rows:
                table.add_row(f.movement, _pm(f.mass_or_inertia, f.stderr_mass_or_inertia),
                              _pm(f.damping, f.stderr_damping), str(f.n_recordings),
                              str(f.n_samples), f"{f.residual_rms:.4f}",
                              f"{f.condition_number:.3g}")
            console.print(table)

    table = _table(
        f"Identified parameters, stacked datasets, equalize={result.options.equalize} "
        "(thesis T-35, T-36)",
        [("parameter", "left"), ("value", "right"), ("std error", "right"), ("unit", "left"),
         ("rec", "right"), ("samples", "right"), ("residual RMS", "right"), ("cond", "right")],
        caption="std errors assume independent residuals: lower bounds for smoothed data",
    )
    fits: tuple[tuple[str, ModelFit | None, tuple[tuple[str, str], tuple[str, str]], str], ...] = (
        ("linear", result.linear, (("m", "kg"), ("b_l", "N·s/m")), "m/s"),
        ("angular", result.angular, (("J", "kg·m²"), ("b_a", "N·m·s")), "rad/s"),
    )
    for name, fit, ((mname, munit), (bname, bunit)), unit in fits:
        if fit is None:
            table.add_row(f"{mname}, {bname}", "missing", "", "", "0", "", f"no {name} data", "")
            continue
        shared = (str(fit.n_recordings), str(fit.n_samples), f"{fit.residual_rms:.4f} {unit}",
                  f"{fit.condition_number:.3g}")
        table.add_row(mname, f"{fit.mass_or_inertia:.2f}", _num(fit.stderr_mass_or_inertia, 3),
                      munit, *shared)
        table.add_row(bname, f"{fit.damping:.2f}", _num(fit.stderr_damping, 3), bunit,
                      "", "", "", "")
    console.print(table)

    table = _table(
        "Model validation per movement and speed (mean over recordings)",
        [("movement", "left"), ("speed", "left"), ("n", "right"), ("RMSE v", "right"),
         ("NRMSE", "right"), ("R² v", "right"), ("RMSE ω", "right"), ("NRMSE", "right"),
         ("R² ω", "right")],
        caption="RMSE in m/s and rad/s; NRMSE by the recorded range. R² means little where "
        "the recorded signal is only noise (ω in straight pushes, v in turns).",
    )

    def mean(values: list[float | None]) -> float | None:
        good = [v for v in values if v is not None and math.isfinite(v)]
        return sum(good) / len(good) if good else None

    for movement in MOVEMENTS:
        for speed in SPEEDS:
            group = [r for r in result.validation if r.movement == movement and r.speed == speed]
            if not group:
                continue
            table.add_row(
                movement, speed, str(len(group)),
                *(_num(mean([getattr(r, f"{metric}_{key}") for r in group]), digits)
                  for key in ("v", "omega")
                  for metric, digits in (("rmse", 4), ("nrmse", 3), ("r2", 3))),
            )
    console.print(table)


def register(app: typer.Typer) -> None:
    """Add `walker identify` to the root app (called by `walker.cli.app`)."""
    app.command("identify")(identify_command)
