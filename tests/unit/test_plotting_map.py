"""The map layer of the figures (walker.viz.plotting.draw_map): occupied, unknown, fused."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from walker.core.messages import Pose2D  # noqa: E402
from walker.viz.plotting import draw_map, pyplot  # noqa: E402
from walker.world.maps import OccupancyMap  # noqa: E402


def _map():
    occupied = np.zeros((4, 5), dtype=bool)
    unknown = np.zeros((4, 5), dtype=bool)
    occupied[1, 2] = True
    unknown[3, 0] = True
    return OccupancyMap(occupied=occupied, unknown=unknown, resolution_m=0.5,
                        origin=Pose2D(0.0, 0.0, 0.0))


@pytest.mark.parametrize("fused, colour", [(False, (0.0, 0.0, 0.0)), (True, (0.1, 0.25, 0.8))])
def test_occupied_cells_are_black_or_blue_when_fused(fused, colour):
    plt = pyplot()
    fig, ax = plt.subplots()
    try:
        draw_map(ax, _map(), fused=fused)
        img = np.asarray(ax.images[0].get_array())
        assert tuple(img[1, 2]) == pytest.approx(colour)  # row = y cell, column = x cell
        assert tuple(img[3, 0]) == pytest.approx((0.8, 0.8, 0.8))  # unknown
        assert tuple(img[0, 0]) == pytest.approx((1.0, 1.0, 1.0))  # free
        labels = [line.get_label() for line in ax.lines]
        assert ("static map, fused into the local grid" in labels) == fused
        assert ax.images[0].get_extent() == pytest.approx([0.0, 2.5, 0.0, 2.0])
    finally:
        plt.close(fig)
