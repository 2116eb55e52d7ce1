"""Model-validation figures of `walker identify` (SPEC 4, thesis 5.4.3 figs 14-21).

One figure per recording: recorded and model velocity (linear above, angular below), each with
its input (F_h, tau_h) on a second axis. The figures only draw what `IdentificationResult`
holds; nothing is computed here. matplotlib is optional (`pip install walker[plot]`) and is
imported only when a figure is made.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from walker.errors import WalkerError
from walker.learn.identification import IdentificationResult, ValidationRow


def _import_figure() -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise WalkerError("plotting needs matplotlib: pip install 'walker[plot]'") from None
    return Figure


def _fmt(x: float | None, unit: str) -> str:
    return "n/a" if x is None else f"{x:.3g} {unit}"


def validation_figure(row: ValidationRow) -> Any:
    """The validation figure of one recording (a `matplotlib.figure.Figure`)."""
    Figure = _import_figure()
    fig = Figure(figsize=(10, 6.5), layout="constrained")
    ax_v, ax_w = fig.subplots(2, 1, sharex=True)
    panels = (
        (ax_v, row.v_recorded, row.v_model, row.force_n, "v (m/s)", "F_h (N)", row.rmse_v, "m/s",
         row.r2_v),
        (ax_w, row.omega_recorded, row.omega_model, row.torque_nm, "omega (rad/s)",
         "tau_h (N·m)", row.rmse_omega, "rad/s", row.r2_omega),
    )
    for ax, recorded, model, effort, label, effort_label, rmse, unit, r2 in panels:
        # The input sits behind the velocities, on its own axis, as in thesis figs 14-21.
        twin = ax.twinx()
        twin.plot(row.t, effort, color="0.7", lw=0.8, label=effort_label.split(" ")[0])
        twin.set_ylabel(effort_label, color="0.45")
        ax.set_zorder(twin.get_zorder() + 1)
        ax.patch.set_visible(False)
        ax.plot(row.t, recorded, color="tab:blue", lw=1.0, label="recorded")
        if model is not None:
            ax.plot(row.t, model, color="tab:red", lw=1.2, label="model")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        r2_text = "" if r2 is None else f", R² {r2:.3f}"
        ax.set_title(f"RMSE {_fmt(rmse, unit)}{r2_text}" if model is not None
                     else "model not identified", fontsize=9, loc="right")
        lines = ax.get_legend_handles_labels()
        extra = twin.get_legend_handles_labels()
        ax.legend(lines[0] + extra[0], lines[1] + extra[1], loc="upper left", fontsize=8)
    ax_w.set_xlabel("t (s)")
    fig.suptitle(f"{Path(row.file).name}: {row.movement}, {row.speed}")
    return fig


def plot_validation(result: IdentificationResult, out_dir: Path | str) -> list[Path]:
    """Write one PNG per validated recording into `out_dir` (created if needed).

    Returns:
        The files written, `<recording name>_validation.png` (a number is appended when two
        recordings share a name).

    Raises:
        WalkerError: matplotlib is missing, or the folder or a file cannot be written.
    """
    _import_figure()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise WalkerError(f"{out}: cannot create the plot folder ({exc.strerror or exc})") from None
    written: list[Path] = []
    used: set[str] = set()
    for row in result.validation:
        stem = Path(row.file).name.removesuffix(".csv").removesuffix(".bag")
        name, k = f"{stem}_validation.png", 1
        while name in used:
            k += 1
            name = f"{stem}_{k}_validation.png"
        used.add(name)
        path = out / name
        try:
            validation_figure(row).savefig(path, dpi=100)
        except OSError as exc:
            raise WalkerError(f"{path}: cannot write the figure ({exc.strerror or exc})") from None
        written.append(path)
    return written
