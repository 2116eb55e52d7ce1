"""Maps whose map_server origin has a yaw (origin: [x, y, yaw]): extent, off-map message, figure.

The map: 40 rows x 60 columns at 0.1 m, so 6 m along its own u axis (columns) and 4 m along v
(rows), with origin (1, 2) and yaw 90 deg. u then points along map +y and v along map -x, so
the corners are (1, 2), (1, 8), (-3, 8), (-3, 2): the map covers x -3..1, y 2..8, not the
x 1..7, y 2..6 an unrotated reading of the origin gives.
"""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from walker.core.messages import Pose2D
from walker.errors import InputError
from walker.world.maps import OccupancyMap, save_map

CORNERS = [(1.0, 2.0), (1.0, 8.0), (-3.0, 8.0), (-3.0, 2.0)]


def rotated_map() -> OccupancyMap:
    occupied = np.zeros((40, 60), dtype=bool)
    occupied[0, 59] = True  # u 5.9..6, v 0..0.1: map x 0.9..1, y 7.9..8
    return OccupancyMap(occupied=occupied, unknown=np.zeros_like(occupied), resolution_m=0.1,
                        origin=Pose2D(1.0, 2.0, math.pi / 2))


def test_corners_are_rotated_about_the_origin():
    np.testing.assert_allclose(rotated_map().corners_m, CORNERS, atol=1e-12)


def test_a_pose_inside_the_rotated_map_is_located():
    # (-1, 5): u = 5 - 2 = 3, v = 1 - (-1) = 2, so row 20, column 30 (off an unrotated map).
    assert rotated_map().locate(-1.05, 5.05) == (20, 30)
    assert rotated_map().locate(0.95, 7.95) == (0, 59)
    assert rotated_map().is_occupied_at(0.95, 7.95)


def test_the_off_map_message_names_the_rotated_extent():
    # (4, 3) lies inside the unrotated reading (x 1..7, y 2..6) but not in the map: u 1, v -3.
    with pytest.raises(InputError) as err:
        rotated_map().locate(4.0, 3.0)
    msg = str(err.value)
    assert msg == ("pose (4, 3) is off the map, which covers u 0..6 m, v 0..4 m in its grid "
                   "frame (origin (1, 2) rotated by 90 deg), map-frame corners (1, 2), (1, 8), "
                   "(-3, 8), (-3, 2); the pose is at u 1, v -3 m in the grid frame")
    assert "x 1..7" not in msg


def test_an_unrotated_map_keeps_its_xy_bounds():
    m = OccupancyMap(occupied=np.zeros((4, 6), dtype=bool), unknown=np.zeros((4, 6), dtype=bool),
                     resolution_m=0.5, origin=Pose2D(-1.0, 2.0, 0.0))
    assert m.describe_extent() == "x -1..2 m, y 2..4 m"
    with pytest.raises(InputError, match=r"^pose \(5, 3\) is off the map, which covers x -1..2 m, "
                                         r"y 2..4 m$"):
        m.locate(5.0, 3.0)


def _drawn_corners(ax):
    """Map-frame positions of the image's extent corners after the image's own transform."""
    im = ax.images[0]
    x0, x1, y0, y1 = im.get_extent()
    corners = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
    return ax.transData.inverted().transform(im.get_transform().transform(corners))


def test_draw_map_rotates_the_image_about_the_origin():
    pytest.importorskip("matplotlib")
    from walker.viz.plotting import draw_map, pyplot

    plt = pyplot()
    fig, ax = plt.subplots()
    try:
        draw_map(ax, rotated_map())
        ax.set_xlim(-4, 8)
        ax.set_ylim(-4, 9)
        np.testing.assert_allclose(_drawn_corners(ax), CORNERS, atol=1e-9)
        # Cell (0, 59), occupied: its centre (u 5.95, v 0.05) is drawn at map (0.95, 7.95).
        im = ax.images[0]
        x0, _, y0, _ = im.get_extent()
        centre = ax.transData.inverted().transform(
            im.get_transform().transform([(x0 + 5.95, y0 + 0.05)]))
        np.testing.assert_allclose(centre, [(0.95, 7.95)], atol=1e-9)
        assert tuple(np.asarray(im.get_array())[0, 59]) == pytest.approx((0.0, 0.0, 0.0))
    finally:
        plt.close(fig)


def test_the_plan_figure_draws_a_rotated_map_rotated(tmp_path):
    pytest.importorskip("matplotlib")
    from walker.viz.plotting import plan_figure, pyplot
    from walker.world.plan_cycle import plan_on_map

    path = tmp_path / "rotated.yaml"
    save_map(rotated_map(), path)
    report = plan_on_map(path, Pose2D(-1.0, 5.0, 0.0))
    plt = pyplot()
    fig = plan_figure(report)
    try:
        ax = fig.axes[0]
        np.testing.assert_allclose(_drawn_corners(ax), CORNERS, atol=1e-9)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=40)  # the rotated image renders
        assert buf.getvalue()[:4] == b"\x89PNG"
    finally:
        plt.close(fig)
