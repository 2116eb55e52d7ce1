"""The planner's paths as line strips for a viewer: what `/walker/paths` draws (SPEC 6, 17.2).

At each planning step (`ControllerRecord.planned`) the run log and the live view draw the
cluster paths (SPEC 5-6) of every level, each as the arc-line path of its cluster angle
`phi_C` out to the level's circle, in the robot frame (`base_link`, x forward, y left, metres),
the way `walker sim --gui` draws them in the PyBullet window. The near level is orange, the far
one blue, the tight-space level (SPEC 6.1, when it was consulted) magenta; the selected
cluster's path (SPEC 8) is drawn again over them, wider and green. This module only computes
the strips; `walker.io.runlog.RunLog.paths` turns them into a `visualization_msgs/MarkerArray`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from walker.core.bundle import path_length, path_points
from walker.core.record import Cluster, ControllerRecord

SAMPLES = 12
"""Points per path: arc-line paths are smooth; 12 points draw them without visible corners."""
LEVEL_RGBA = ((1.0, 0.5, 0.0, 0.9), (0.1, 0.4, 1.0, 0.9))
"""Near level, far level (alternating beyond two levels)."""
TIGHT_RGBA = (0.85, 0.2, 0.85, 0.9)
SELECTED_RGBA = (0.1, 0.8, 0.2, 1.0)
LINE_WIDTH_M = 0.03
SELECTED_WIDTH_M = 0.08


@dataclass(frozen=True)
class PathStrip:
    """One path to draw.

    Attributes:
        namespace: marker namespace: `level0`, `level1`, ... (near level first), `tight` or
            `selected`.
        index: the cluster's index in its level (0 for `selected`).
        points: (n, 2) points along the path, robot frame, m.
        rgba: colour, each in [0, 1].
        width_m: line width, m.
    """

    namespace: str
    index: int
    points: NDArray[np.float64]
    rgba: tuple[float, float, float, float]
    width_m: float


def cluster_points(cluster: Cluster, samples: int = SAMPLES) -> NDArray[np.float64]:
    """(samples, 2) points along a cluster's path from the robot out to its level's circle, m."""
    phi, radius = cluster.phi_rad, cluster.level_radius_m
    return path_points(phi, radius, np.linspace(0.0, path_length(phi, radius), samples))


def plan_strips(rec: ControllerRecord) -> list[PathStrip]:
    """The strips of one record's latest plan: every cluster of every level, the tight
    level's clusters when it was consulted, then the selected cluster (none when nothing is
    selected)."""
    strips = [PathStrip(f"level{li}", ci, cluster_points(c), LEVEL_RGBA[li % len(LEVEL_RGBA)],
                        LINE_WIDTH_M)
              for li, level in enumerate(rec.levels) for ci, c in enumerate(level.clusters)]
    if rec.tight is not None:
        strips += [PathStrip("tight", ci, cluster_points(c), TIGHT_RGBA, LINE_WIDTH_M)
                   for ci, c in enumerate(rec.tight.clusters)]
    if rec.selected is not None:
        strips.append(PathStrip("selected", 0, cluster_points(rec.selected), SELECTED_RGBA,
                                SELECTED_WIDTH_M))
    return strips
