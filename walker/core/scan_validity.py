"""Scan validity after REP 117, and the blind-lidar monitor (SPEC 12.2).

REP 117 gives every range a meaning: `-inf` is an object too close to measure, `+inf` no
return within range, NaN an invalid reading, and a finite value is a return. We add the two
readings drivers send in practice: a value below `range_min` (0 included) is too close, and a
value at or above `range_max` is no return.

A scan is *blind* when the beams of its forward sector (within `sector_half_angle_rad` of the
robot's heading) are too often uninformative, i.e. fewer than `min_valid_fraction` of them are
returns or no-returns, or when more than `max_too_close_fraction` of them are too close: a
return closer than range_min, or one that lands inside the robot's own footprint (something
against the lidar). Blind means no forward motion (`walker.core.shield`); it clears only after
`blind_clear_s` of good scans, so a flickering lidar does not toggle the robot.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from walker.core.config import GridConfig, ShieldConfig
from walker.core.messages import LaserScan


@dataclass(frozen=True)
class ScanQuality:
    """Per-beam classes of one scan and the forward sector's verdict.

    Attributes:
        returns: finite readings in [range_min, range_max) that land outside the footprint.
        no_return: +inf or readings at/above range_max (free along the whole beam).
        too_close: -inf, readings below range_min, or returns inside the footprint.
        valid_fraction: share of the sector's beams that are returns or no-returns.
        too_close_fraction: share of the sector's beams that are too close.
        blind: the sector fails one of the two tests.
    """

    returns: NDArray[np.bool_] = field(repr=False)
    no_return: NDArray[np.bool_] = field(repr=False)
    too_close: NDArray[np.bool_] = field(repr=False)
    valid_fraction: float
    too_close_fraction: float
    blind: bool

    @property
    def informative(self) -> NDArray[np.bool_]:
        """Beams that tell how far the space is free: returns and no-returns."""
        return self.returns | self.no_return


@functools.lru_cache(maxsize=16)
def _beam_geometry(angle_min: float, increment: float, n: int, grid: GridConfig,
                   shield: ShieldConfig) -> tuple[slice, NDArray[np.float64]]:
    """The forward sector's beams (a slice) and, per beam, where it leaves the footprint."""
    ang = angle_min + grid.lidar_yaw_rad + increment * np.arange(n)
    wrapped = (ang + math.pi) % (2 * math.pi) - math.pi
    inside = np.flatnonzero(np.abs(wrapped) <= shield.sector_half_angle_rad)
    # A lidar's beams sweep in one direction, so the sector is one run of beams (or none).
    sector = slice(int(inside[0]), int(inside[-1]) + 1) if inside.size else slice(0, 0)
    exit_range = footprint_exit_range(ang, grid.lidar_x_m, grid.lidar_y_m, shield)
    exit_range.setflags(write=False)
    return sector, exit_range


def footprint_exit_range(angles_rad: NDArray[np.float64], x0: float, y0: float,
                         shield: ShieldConfig) -> NDArray[np.float64]:
    """Distance from (x0, y0) along each direction to the footprint rectangle's boundary.

    0 where the origin is outside the rectangle (a lidar mounted outside the frame).
    """
    xr, xf, hw = shield.footprint_rear_m, shield.footprint_front_m, shield.footprint_half_width_m
    if not (xr <= x0 <= xf and -hw <= y0 <= hw):
        return np.zeros_like(angles_rad)
    c, s = np.cos(angles_rad), np.sin(angles_rad)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (xf - x0) / c, np.where(c < 0, (xr - x0) / c, np.inf))
        ty = np.where(s > 0, (hw - y0) / s, np.where(s < 0, (-hw - y0) / s, np.inf))
    return np.minimum(tx, ty)


def assess_scan(scan: LaserScan, grid: GridConfig, shield: ShieldConfig) -> ScanQuality:
    """Classify every beam of a scan (REP 117) and judge the forward sector."""
    r = scan.ranges
    sector, exit_range = _beam_geometry(scan.angle_min, scan.angle_increment, scan.n_beams,
                                        grid, shield)
    # Comparisons with NaN are False, and +-inf fall on the right side of both limits.
    no_return = r >= scan.range_max
    too_close = r < scan.range_min
    hit = ~(no_return | too_close | np.isnan(r))
    inside = hit & (r < exit_range)
    too_close |= inside
    returns = hit & ~inside
    n = sector.stop - sector.start
    if n <= 0:
        valid_fraction, close_fraction = 1.0, 0.0
    else:
        valid_fraction = float(np.count_nonzero((returns | no_return)[sector])) / n
        close_fraction = float(np.count_nonzero(too_close[sector])) / n
    blind = (valid_fraction < shield.min_valid_fraction
             or close_fraction > shield.max_too_close_fraction)
    return ScanQuality(returns, no_return, too_close, valid_fraction, close_fraction, blind)


class BlindMonitor:
    """Blind from the first bad scan until `blind_clear_s` of good scans (or no scan at all)."""

    def __init__(self, config: ShieldConfig) -> None:
        self._clear_s = config.blind_clear_s
        self.reset()

    def reset(self) -> None:
        self._last_bad_s: float | None = None
        self.blind = True  # no scan yet: nothing is known ahead
        self._seen = False

    def update(self, quality: ScanQuality, stamp_s: float) -> bool:
        """Feed one scan's verdict; returns whether the lidar counts as blind now."""
        if quality.blind:
            self._last_bad_s = stamp_s
            self.blind = True
        elif not self._seen:
            self.blind = False
        elif self.blind and self._last_bad_s is not None:
            self.blind = stamp_s - self._last_bad_s < self._clear_s
        self._seen = True
        return self.blind
