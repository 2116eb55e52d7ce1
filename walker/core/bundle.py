"""Arc-line path bundles (SPEC 5, thesis 4.1, T-20/T-21).

A level of radius R holds paths indexed by the polar angle phi of their end point on the
circle of radius R. For |phi| < pi/4 a path is a pure arc of curvature 2 sin(phi)/R; for
|phi| >= pi/4 it is a quarter arc of radius R cos(phi) (curvature 1/(R cos phi)), ending where
its tangent is parallel to the robot's y axis, continued by a straight line parallel to y up
to the circle. Everything here is geometry in the robot frame (x forward, y left, origin on
the rear axle), computed once; the per-cycle collision test lives in `walker.core.grid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

_QUARTER = math.pi / 4


def kappa_from_phi(phi: ArrayLike, radius_m: float) -> NDArray[np.float64]:
    """Curvature (1/m) of the path ending at angle phi (rad) on a circle of radius R (T-20)."""
    phi = np.asarray(phi, dtype=np.float64)
    arc = 2.0 * np.sin(phi) / radius_m
    # Only the |phi| >= pi/4 branch divides by cos(phi); guard the unused lanes.
    cos_phi = np.where(np.abs(phi) >= _QUARTER, np.cos(phi), 1.0)
    line = np.sign(phi) / (radius_m * cos_phi)
    return np.where(np.abs(phi) < _QUARTER, arc, line)


def curvature(phi: float, radius_m: float) -> float:
    """Scalar T-20, for the few per-cluster values where numpy's call overhead dominates."""
    if abs(phi) < _QUARTER:
        return 2.0 * math.sin(phi) / radius_m
    return math.copysign(1.0, phi) / (radius_m * math.cos(phi))


def phi_from_kappa(kappa: ArrayLike, radius_m: float) -> NDArray[np.float64]:
    """Inverse of T-20 (T-21 with the acos branch, SPEC 5 Resolution).

    Curvatures up to sqrt(2)/R map to the pure-arc branch asin(kappa R / 2); larger ones to
    acos(1 / (|kappa| R)) with the sign of kappa. Curvatures beyond 1/(R cos(pi/2)) do not
    exist, so every finite kappa has an angle in (-pi/2, pi/2).
    """
    kappa = np.asarray(kappa, dtype=np.float64)
    k_abs = np.abs(kappa) * radius_m
    first = np.arcsin(np.clip(kappa * radius_m / 2.0, -1.0, 1.0))
    second = np.sign(kappa) * np.arccos(np.clip(1.0 / np.maximum(k_abs, 1e-300), -1.0, 1.0))
    return np.where(k_abs <= math.sqrt(2.0), first, second)


def path_length(phi: float, radius_m: float) -> float:
    """Arc length (m) of the path from the origin to its end point on the circle."""
    a = abs(phi)
    if a < 1e-12:
        return radius_m
    if a < _QUARTER:
        return radius_m * a / math.sin(a)  # arc of angle 2 phi and radius R / (2 sin phi)
    r = radius_m * math.cos(a)
    return 0.5 * math.pi * r + (radius_m * math.sin(a) - r)


def path_points(phi: float, radius_m: float, s: ArrayLike) -> NDArray[np.float64]:
    """Points (m, robot frame) at arc lengths `s` along the path of angle phi; shape (n, 2)."""
    s = np.asarray(s, dtype=np.float64)
    a = abs(phi)
    sign = 1.0 if phi >= 0 else -1.0
    if a < 1e-12:
        return np.stack([s, np.zeros_like(s)], axis=1)
    k = float(kappa_from_phi(a, radius_m))
    if a < _QUARTER:
        x = np.sin(k * s) / k
        # 2 sin^2(x/2) is 1 - cos(x) without the cancellation that zeroes it for tiny k.
        y = 2.0 * np.sin(0.5 * k * s) ** 2 / k
    else:
        r = 1.0 / k
        s_arc = 0.5 * math.pi * r
        on_arc = s <= s_arc
        sa = np.minimum(s, s_arc)
        x = np.where(on_arc, np.sin(sa / r) * r, r)
        y = np.where(on_arc, 2.0 * np.sin(0.5 * sa / r) ** 2 * r, r + (s - s_arc))
    return np.stack([x, sign * y], axis=1)


@dataclass(frozen=True)
class PathBundle:
    """The sampled paths of one level.

    Attributes:
        radius_m: level radius R.
        phis_rad: end-point angle of each path, ascending, shape (n_paths,).
        kappas: curvature of each path (T-20), shape (n_paths,).
        lengths_m: full arc length of each path, shape (n_paths,).
        points_m: sample points, shape (n_paths, n_max, 2), padded with the end point.
        arclength_m: arc length of each sample, shape (n_paths, n_max), padded with the length.
        n_samples: number of real samples per path (the last one is the end point).
        reach_before: shape (n_paths, n_max + 1); entry j is the arc length of the last sample
            before sample j (0 for j = 0), so a path first blocked at sample j reaches
            `reach_before[p, j]`, and a free path (j = n_samples) its full length.
    """

    radius_m: float
    phis_rad: NDArray[np.float64] = field(repr=False)
    kappas: NDArray[np.float64] = field(repr=False)
    lengths_m: NDArray[np.float64] = field(repr=False)
    points_m: NDArray[np.float64] = field(repr=False)
    arclength_m: NDArray[np.float64] = field(repr=False)
    n_samples: NDArray[np.int64] = field(repr=False)
    reach_before: NDArray[np.float64] = field(repr=False)

    @property
    def n_paths(self) -> int:
        return int(self.phis_rad.size)


def make_bundle(
    radius_m: float, phi_max_rad: float, endpoint_spacing_m: float, sample_step_m: float
) -> PathBundle:
    """Sample a level's bundle: end points `endpoint_spacing_m` apart on the circle (SPEC 5).

    The number of paths is round(2 phi_max R / spacing) + 1 (odd, so phi = 0 is a path).
    """
    n_paths = int(round(2.0 * phi_max_rad * radius_m / endpoint_spacing_m)) + 1
    if n_paths % 2 == 0:
        n_paths += 1
    phis = np.linspace(-phi_max_rad, phi_max_rad, n_paths)
    lengths = np.array([path_length(p, radius_m) for p in phis])
    n_samples = np.ceil(lengths / sample_step_m).astype(np.int64) + 1
    n_max = int(n_samples.max())
    points = np.empty((n_paths, n_max, 2))
    arclength = np.empty((n_paths, n_max))
    for i, (phi, length, n) in enumerate(zip(phis, lengths, n_samples, strict=False)):
        s = np.minimum(np.arange(n_max) * sample_step_m, length)
        s[n - 1 :] = length
        arclength[i] = s
        points[i] = path_points(float(phi), radius_m, s)
    return PathBundle(
        radius_m=float(radius_m),
        phis_rad=phis,
        kappas=kappa_from_phi(phis, radius_m),
        lengths_m=lengths,
        points_m=points,
        arclength_m=arclength,
        n_samples=n_samples,
        reach_before=np.concatenate([np.zeros((n_paths, 1)), arclength], axis=1),
    )
