"""Clusters of free paths per level (SPEC 6, thesis 4.2-4.3, T-22).

Free paths whose indices differ by at most C_sep belong to one cluster, so a single blocked
path (C_sep = 2) does not split an opening. A cluster spanning P_l..P_k has span
W = 2 R sin((phi_k - phi_l)/2); clusters with W <= W_span are too narrow for the robot.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from walker.core.bundle import curvature
from walker.core.record import Cluster


def cluster_span(phi_low: float, phi_high: float, radius_m: float) -> float:
    """Chord between two end points on the circle of radius R (T-22), m."""
    return 2.0 * radius_m * math.sin((phi_high - phi_low) / 2.0)


def group_free_paths(free: NDArray[np.bool_], c_sep: int) -> list[tuple[int, int]]:
    """Index ranges (first, last) of free paths grouped by the C_sep rule, lowest angle first."""
    # A Python pass over the free indices: with ~100 paths a level, numpy's per-call cost
    # (diff, concatenate, fancy indexing) is several times the work.
    groups: list[tuple[int, int]] = []
    first = last = -1
    for i in np.flatnonzero(free).tolist():
        if first < 0:
            first = last = i
        elif i - last > c_sep:
            groups.append((first, last))
            first = last = i
        else:
            last = i
    if first >= 0:
        groups.append((first, last))
    return groups


def find_clusters(
    free: NDArray[np.bool_],
    phis_rad: NDArray[np.float64],
    radius_m: float,
    c_sep: int,
    w_span_m: float,
) -> tuple[Cluster, ...]:
    """Accepted clusters of one level (span above W_span), lowest angle first."""
    clusters = []
    for first, last in group_free_paths(free, c_sep):
        cluster = make_cluster(first, last, phis_rad, radius_m)
        if cluster.span_m > w_span_m:
            clusters.append(cluster)
    return tuple(clusters)


def make_cluster(first: int, last: int, phis_rad: NDArray[np.float64],
                 radius_m: float) -> Cluster:
    """The cluster of paths first..last of a level (T-22 span, T-20 curvatures)."""
    phi_l, phi_k = float(phis_rad[first]), float(phis_rad[last])
    phi_c = 0.5 * (phi_l + phi_k)
    return Cluster(
        level_radius_m=float(radius_m),
        phi_rad=phi_c,
        span_m=cluster_span(phi_l, phi_k, radius_m),
        kappa=curvature(phi_c, radius_m),
        kappa_min=curvature(phi_l, radius_m),
        kappa_max=curvature(phi_k, radius_m),
        first_index=first,
        last_index=last,
    )
