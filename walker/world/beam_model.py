"""The lidar beam model: from geometric hit distances to reported ranges (SPEC 11, SPEC 12.2).

Both scan sources without a real lidar, the grid ray caster (`walker.world.raycast.cast_scan`, used
by `walker plan` and the unit tests) and the simulated UST-20LX (`walker.sim.sensors.
PlanarLidar`), find per beam the distance to the first obstacle and turn it into what the
device reports with `reported_ranges`, so the two agree beam for beam. The values follow
REP 117, as `walker.core.scan_validity` reads them: `+inf` is no return within range, `-inf` an
object too close to measure, a finite value a return (NaN, an invalid reading, is never made
here; the simulator's faults inject it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from walker.core.config import LidarConfig


def reported_ranges(distance_m: NDArray[np.float64], lidar: LidarConfig,
                    rng: np.random.Generator | None = None) -> NDArray[np.float64]:
    """The ranges a lidar reports for the distances at which its beams hit something.

    Rules, in this order:

    1. No hit (`inf`), or a hit beyond `range_max_m`: `+inf`, no return.
    2. A hit closer than `range_min_m` (0 included: the lidar inside an obstacle): `-inf`, too
       close.
    3. With `rng`, every return gets zero-mean Gaussian noise of standard deviation
       `noise_std_m` and is clipped to [range_min, range_max) (range_max itself reads as no
       return). One draw is taken for every beam,
       returns or not, so the noise stream does not depend on the scene.

    Args:
        distance_m: distance from the lidar to the first hit along each beam, m; `inf` where
            a beam hits nothing. Not modified.
        lidar: range limits and noise.
        rng: noise source; None gives exact ranges.

    Returns:
        A new array of ranges, m, same shape.
    """
    ranges = np.array(distance_m, dtype=np.float64)
    ranges[ranges > lidar.range_max_m] = np.inf
    ranges[ranges < lidar.range_min_m] = -np.inf
    if rng is not None:
        noise = rng.normal(0.0, lidar.noise_std_m, ranges.shape)
        valid = np.isfinite(ranges)
        # Just below range_max: a reading at range_max means "no return" (REP 117, Stage,
        # laser_geometry), and a wall within range must not vanish by its noise.
        ranges[valid] = np.clip(ranges[valid] + noise[valid], lidar.range_min_m,
                                np.nextafter(lidar.range_max_m, 0.0))
    return ranges
