"""The figure of `walker sim compare` (SPEC 16.4): controllers side by side.

Six panels, one bar per controller over all scenarios (its total row), with each scenario's
value as a dot on the bar so a single bad scenario shows: outcome success rate, collisions,
minimum clearance, user effort, override time and the controller's cycle time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from walker.viz.plotting import pyplot

PANELS: tuple[tuple[str, str, str], ...] = (
    ("success_rate", "success (outcome criteria)", "fraction of runs"),
    ("collisions", "collisions", "count (summed)"),
    ("min_clearance_m", "minimum clearance", "m"),
    ("user_effort_ns", "user effort, ∫|F| dt", "N·s per run"),
    ("override_time_s", "override time", "s per run"),
    ("cycle_ms_median", "controller cycle", "ms (median)"),
)


def _value(row: Any, key: str) -> float:
    value = getattr(row, key)
    return float("nan") if value is None else float(value)


def plot_compare(comparison: Any, path: str | Path) -> Path:
    """Write the figure of a `walker.sim.compare.Comparison` to `path` (format by suffix)."""
    plt = pyplot()
    names = list(comparison.controllers)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), constrained_layout=True)
    x = np.arange(len(names))
    for ax, (key, title, unit) in zip(axes.ravel(), PANELS, strict=True):
        totals = [_value(comparison.totals[n], key) for n in names]
        ax.bar(x, totals, color=[f"C{i}" for i in range(len(names))], alpha=0.6)
        for i, n in enumerate(names):
            per = [_value(r, key) for r in comparison.rows[n]]
            ax.plot(np.full(len(per), i), per, "k.", markersize=4, alpha=0.6)
        ax.set_ylim(bottom=0.0)  # every quantity is >= 0; all-zero panels stay readable
        ax.set_xticks(x, names)
        ax.set_title(title)
        ax.set_ylabel(unit)
        ax.grid(axis="y", alpha=0.3)
    n_sc = len(next(iter(comparison.rows.values()), ()))
    fig.suptitle(f"{len(names)} controllers on {n_sc} scenarios x {comparison.seeds} seeds "
                 "(bars: all runs; dots: per scenario)")
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
