"""The figure of `walker replay` (SPEC 17.1): the log and its replay side by side.

Three panels: the state timelines (logged above, replayed below, one colour per state, each
junction decision marked with its branch), the
commands (u and omega, logged and replayed), and the trajectory (the simulator's true path
when the log has it, else the wheel odometry) with the cycles whose replayed command differs
marked.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from walker.core.record import STATES
from walker.viz.plotting import pyplot

STATE_COLOURS = {"normal": "tab:green", "observing": "tab:blue", "assistive": "tab:orange",
                 "idle": "tab:red"}


def _bands(ax: Any, t: np.ndarray, states: np.ndarray, y: float) -> None:
    """Horizontal state bars at height y: one rectangle per run of equal states."""
    if t.size == 0:
        return
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.01
    edges = np.flatnonzero(np.diff(states)) + 1
    for a, b in zip(np.r_[0, edges], np.r_[edges, t.size], strict=True):
        s = int(states[a])
        if s < 0:
            continue
        ax.broken_barh([(t[a], t[b - 1] - t[a] + step)], (y - 0.35, 0.7),
                       color=STATE_COLOURS[STATES[s]])


def plot_replay(result: Any, run: Any, path: str | Path, title: str = "") -> Path:
    """Write the figure of a `walker.runtime.replay.ReplayResult` of `run` to `path`."""
    plt = pyplot()
    a = result.arrays()
    t = a["t"]
    fig = plt.figure(figsize=(12, 7.5), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, width_ratios=(2.2, 1))
    ax_state = fig.add_subplot(grid[0, 0])
    ax_u = fig.add_subplot(grid[1, 0], sharex=ax_state)
    ax_w = fig.add_subplot(grid[2, 0], sharex=ax_state)
    ax_xy = fig.add_subplot(grid[:, 1])

    _bands(ax_state, t, a["state_logged"], 1.0)
    _bands(ax_state, t, a["state"], 0.0)
    logged_d, replayed_d = result.decisions()
    for decisions, y, colour in ((logged_d, 1.0, "black"), (replayed_d, 0.0, "white")):
        for d in decisions:  # where each decided, and which way
            ax_state.plot([d.t_s, d.t_s], [y - 0.35, y + 0.35], color=colour, lw=2)
            ax_state.annotate(d.branch, (d.t_s, y + 0.38), ha="center", fontsize=8)
    ax_state.set_yticks([0.0, 1.0], ["replayed", "logged"])
    ax_state.set_ylim(-0.6, 1.6)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in STATE_COLOURS.values()]
    ax_state.legend(handles, list(STATE_COLOURS), ncol=4, loc="upper right", fontsize=8)
    ax_state.set_title("state")

    for ax, key, unit in ((ax_u, "u", "u (m/s)"), (ax_w, "omega", "omega (rad/s)")):
        ax.plot(t, a[f"{key}_logged"], color="0.55", lw=2.2, label="logged")
        ax.plot(t, a[key], color="tab:blue", lw=1.0, label="replayed")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    ax_u.set_title("command sent")
    ax_w.set_xlabel("time (s)")

    if run.truth:
        xy = np.array([(x, y) for _, x, y, _ in run.truth])
        label = "true path"
    else:
        xy = np.array([(o.x_m, o.y_m) for o in run.odoms])
        label = "odometry"
    ax_xy.plot(xy[:, 0], xy[:, 1], color="0.3", lw=1.2, label=label)
    differ = np.abs(a["u"] - a["u_logged"]) + np.abs(a["omega"] - a["omega_logged"]) > 0
    if differ.any() and xy.size:
        # Place the differing cycles on the path by time.
        times = (np.array([p[0] for p in run.truth]) if run.truth
                 else np.array([o.stamp_s for o in run.odoms]))
        idx = np.clip(np.searchsorted(times, t[differ]), 0, len(xy) - 1)
        ax_xy.plot(xy[idx, 0], xy[idx, 1], ".", color="tab:red", ms=3,
                   label="command differs")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("x (m)")
    ax_xy.set_ylabel("y (m)")
    ax_xy.grid(alpha=0.3)
    ax_xy.legend(loc="best", fontsize=8)
    ax_xy.set_title("trajectory (recorded)")
    if title:
        fig.suptitle(title)
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
