"""Small PyBullet (DIRECT) simulations for the tests of `walker.sim`."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from walker.core.messages import Pose2D
from walker.sim.engine import EngineConfig, SimEngine
from walker.sim.rollator import ORIGIN_POSE, SimRollator
from walker.sim.sensors import SensorConfig
from walker.sim.world import FrictionPatch, SimWorld
from walker.world.maps import OccupancyMap


def box_map(walls=(), size_m: float = 12.0, res: float = 0.05,
            origin: Pose2D | None = None) -> OccupancyMap:
    """Square map centred on the origin, closed by a border, with extra wall rectangles
    (x0, y0, x1, y1) in metres."""
    n = int(round(size_m / res))
    occ = np.zeros((n, n), dtype=bool)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = True
    half = size_m / 2
    for x0, y0, x1, y1 in walls:
        c0, c1 = int(round((x0 + half) / res)), int(round((x1 + half) / res))
        r0, r1 = int(round((y0 + half) / res)), int(round((y1 + half) / res))
        occ[r0:r1, c0:c1] = True
    return OccupancyMap(occ, np.zeros_like(occ), res, origin or Pose2D(-half, -half, 0.0))


@contextmanager
def simulation(occ_map: OccupancyMap | None = None, pose: Pose2D = ORIGIN_POSE, *,
               patches: tuple[FrictionPatch, ...] = (), sensors: SensorConfig | None = None,
               rng: np.random.Generator | None = None, motorised: bool = True,
               wall_shape: str = "mesh", settle_steps: int = 48,
               engine_config: EngineConfig | None = None) -> Iterator[SimRollator]:
    """Engine + world + robot, settled on the floor; closed on exit."""
    with SimEngine(engine_config) as engine:
        world = SimWorld(engine, occ_map if occ_map is not None else box_map(),
                         patches=patches, wall_shape=wall_shape)  # type: ignore[arg-type]
        robot = SimRollator(engine, world, pose, sensors=sensors, rng=rng, motorised=motorised)
        engine.step(settle_steps)
        yield robot


@pytest.fixture
def sim():
    return simulation


@pytest.fixture
def make_box_map():
    return box_map
