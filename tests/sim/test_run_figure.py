"""The run figure of `walker sim --plot` (SPEC 17.3) on real short runs: what a person looks
for is drawn (footprints, goal regions, collisions, near misses, state bands, legends, labels,
the map around the path), and the figure is written for people, plugged controllers, runs
stopped before they started and runs without motion."""

from __future__ import annotations

import re
import threading

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.colors import to_rgb  # noqa: E402

from walker.core.config import WalkerConfig  # noqa: E402
from walker.core.record import STATES  # noqa: E402
from walker.sim.harness import CONTROL_HZ, SimRun  # noqa: E402
from walker.sim.metrics import NEAR_MISS_M  # noqa: E402
from walker.sim.rollator_params import RollatorParams, controller_config  # noqa: E402
from walker.sim.scenario import find_scenario  # noqa: E402
from walker.viz.plotting import plot_run, pyplot  # noqa: E402
from walker.viz.run_figure import (  # noqa: E402
    MAP_MARGIN_M,
    STATE_COLOURS,
    body_rectangle,
    footprint_indices,
    run_figure,
    state_runs,
)


def _run(name: str, duration_s: float, **kwargs):
    return SimRun(find_scenario(name).with_duration(duration_s), **kwargs).run()


@pytest.fixture(scope="module")
def near_miss_run():
    """near-wall creeps into the wall while idle: below 0.15 m from about 10.5 s on."""
    return _run("near-wall", 11.0)


@pytest.fixture(scope="module")
def clear_run():
    return _run("near-wall", 6.0)


@pytest.fixture(scope="module")
def junction_run():
    return _run("t-junction", 4.0)


@pytest.fixture(scope="module")
def collision_run():
    """A 100 N push at a wall at 45 degrees: contacts from about 6.9 s on."""
    return _run("push-into-wall-100n-45deg", 7.6)


class _Figure:
    """An open run figure and its panels; closed by the fixture that made it."""

    def __init__(self, result):
        self.fig = run_figure(result)
        self.map, *self.times = self.fig.axes

    def gid(self, ax, gid):
        return [a for a in (*ax.patches, *ax.lines) if a.get_gid() == gid]

    def legend_texts(self, ax):
        return [t.get_text() for t in ax.get_legend().get_texts()]


@pytest.fixture
def figure():
    opened = []

    def make(result):
        f = _Figure(result)
        opened.append(f.fig)
        return f

    yield make
    plt = pyplot()
    for fig in opened:
        plt.close(fig)


def test_the_figure_file_is_written(junction_run, tmp_path):
    out = plot_run(junction_run, tmp_path / "run.png")
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_axis_is_labelled_with_a_unit(junction_run, figure):
    f = figure(junction_run)
    assert len(f.times) == 4  # force and torque, speed, yaw rate, clearance
    for ax in f.fig.axes:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert re.search(r"\(.*(m|s|N|rad).*\)", label), (ax, label)


def test_state_bands_follow_the_state_runs_with_a_legend(near_miss_run, figure):
    tr = near_miss_run.trace
    runs = state_runs(tr["t"], tr["state"], 1.0 / CONTROL_HZ)
    assert {STATES[s] for _, _, s in runs} == {"normal", "idle"}  # two states, so >1 band
    f = figure(near_miss_run)
    for ax in f.times:
        bands = f.gid(ax, "state_band")
        assert len(bands) == len(runs)
        for band, (start, end, s) in zip(bands, runs, strict=True):
            x = band.get_x()  # data coordinates along t
            assert (x, x + band.get_width()) == pytest.approx((start, end))
            assert band.get_facecolor()[:3] == pytest.approx(to_rgb(STATE_COLOURS[STATES[s]]))
    legend = f.fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == list(STATES)


def test_goal_regions_are_drawn_the_exit_highlighted_and_named(junction_run, figure):
    sc = junction_run.scenario
    f = figure(junction_run)
    (exit_patch,) = f.gid(f.map, "exit")
    g = sc.goals[sc.success.exit]
    assert exit_patch.get_xy() == pytest.approx((g.x_min, g.y_min))
    assert exit_patch.get_width() == pytest.approx(g.x_max - g.x_min)
    assert len(f.gid(f.map, "goal")) == len(sc.goals) - 1
    texts = [t.get_text() for t in f.map.texts]
    assert f"exit: {sc.success.exit}" in texts
    assert "exit region (success)" in f.legend_texts(f.map)


def test_footprints_are_drawn_along_the_path(junction_run, figure):
    tr = junction_run.trace
    idx = footprint_indices(tr["t"], tr["x"], tr["y"], tr["yaw"])
    assert len(idx) >= 2  # it moves off in 4 s
    f = figure(junction_run)
    outlines = f.gid(f.map, "footprint")
    assert len(outlines) == len(idx)
    x0, x1, y0, y1 = body_rectangle(RollatorParams())
    for patch, i in zip(outlines, idx, strict=True):
        corners = patch.get_xy()[:4]
        assert np.hypot(*(corners[1] - corners[0])) == pytest.approx(x1 - x0)
        assert np.hypot(*(corners[2] - corners[1])) == pytest.approx(y1 - y0)
        # The rear axle, the robot frame's origin, lies inside its outline at that pose.
        assert patch.get_path().contains_point((tr["x"][i], tr["y"][i]))


def test_the_footprint_is_the_body_the_shield_also_encloses():
    params = RollatorParams()
    shield = controller_config(params, WalkerConfig()).shield
    x0, x1, y0, y1 = body_rectangle(params)
    assert (x0, x1, -y0, y1) == pytest.approx((shield.footprint_rear_m, shield.footprint_front_m,
                                               shield.footprint_half_width_m,
                                               shield.footprint_half_width_m))


def test_cluster_lines_have_a_legend(junction_run, figure):
    f = figure(junction_run)
    texts = f.legend_texts(f.map)
    assert "near level clusters (R=2 m)" in texts
    assert "far level clusters (R=4 m)" in texts


def test_near_misses_are_marked_where_they_started(near_miss_run, clear_run, figure):
    n = near_miss_run.outcome.safety.near_misses
    assert n >= 1
    f = figure(near_miss_run)
    (marker,) = f.gid(f.map, "near_miss")
    assert len(marker.get_xdata()) == n
    (timed,) = f.gid(f.times[3], "near_miss_t")
    c = near_miss_run.clearance
    first = c["t"][np.flatnonzero(c["clearance_m"] < NEAR_MISS_M)[0]]
    assert timed.get_xdata()[0] == pytest.approx(first)
    tr = near_miss_run.trace
    i = np.searchsorted(tr["t"], first)
    assert marker.get_xdata()[0] == pytest.approx(tr["x"][i], abs=0.01)
    assert marker.get_ydata()[0] == pytest.approx(tr["y"][i], abs=0.01)

    assert clear_run.outcome.safety.near_misses == 0
    g = figure(clear_run)
    assert g.gid(g.map, "near_miss") == [] and g.gid(g.map, "near_miss_footprint") == []
    assert g.gid(g.times[3], "near_miss_t") == []


def test_collisions_are_recorded_and_marked_where_they_began(collision_run, clear_run, figure):
    starts = collision_run.collision_starts
    assert len(starts) == collision_run.outcome.collisions >= 1
    tr = collision_run.trace
    for t, x, y in starts:
        i = np.searchsorted(tr["t"], t)
        assert tr["t"][0] <= t <= tr["t"][-1]
        assert (x, y) == pytest.approx((tr["x"][i], tr["y"][i]), abs=0.05)
    f = figure(collision_run)
    (marker,) = f.gid(f.map, "collision")
    assert list(marker.get_xdata()) == pytest.approx([x for _, x, _ in starts])
    assert list(marker.get_ydata()) == pytest.approx([y for _, _, y in starts])
    assert len(f.gid(f.map, "collision_footprint")) == len(starts)
    assert clear_run.collision_starts == ()
    g = figure(clear_run)
    assert g.gid(g.map, "collision") == []


@pytest.mark.parametrize("run", ["junction_run", "near_miss_run", "collision_run"])
def test_the_map_shows_the_path_with_its_margin_clipped_to_the_map(run, request, figure):
    result = request.getfixturevalue(run)
    f = figure(result)
    tr = result.trace
    (mx0, my0), (mx1, my1) = (result.occ_map.corners_m.min(axis=0),
                              result.occ_map.corners_m.max(axis=0))
    x0, x1 = f.map.get_xlim()
    y0, y1 = f.map.get_ylim()
    m = MAP_MARGIN_M - 1e-9
    assert x0 <= tr["x"].min() - m or x0 == pytest.approx(mx0)
    assert x1 >= tr["x"].max() + m or x1 == pytest.approx(mx1)
    assert y0 <= tr["y"].min() - m or y0 == pytest.approx(my0)
    assert y1 >= tr["y"].max() + m or y1 == pytest.approx(my1)
    assert mx0 - 1e-9 <= x0 and x1 <= mx1 + 1e-9 and my0 - 1e-9 <= y0 and y1 <= my1 + 1e-9


def test_a_large_map_is_not_shown_whole(near_miss_run, figure):
    f = figure(near_miss_run)
    (mx0, _), (mx1, _) = (near_miss_run.occ_map.corners_m.min(axis=0),
                          near_miss_run.occ_map.corners_m.max(axis=0))
    x0, x1 = f.map.get_xlim()
    assert x1 - x0 < 0.5 * (mx1 - mx0)  # a 21 m hall; the run keeps to a few metres of it


def _written(result, tmp_path, figure):
    out = plot_run(result, tmp_path / "run.png")
    assert out.stat().st_size > 10_000
    return figure(result)


def test_a_run_with_people_shows_their_tracks(tmp_path, figure):
    f = _written(_run("person-crossing-close", 6.0), tmp_path, figure)
    assert "people" in f.legend_texts(f.map)
    assert "people" in [t.get_text() for t in f.times[3].get_legend().get_texts()]


def test_a_plugged_controller_has_no_cluster_lines(tmp_path, figure):
    result = _run("t-junction", 3.0, controller="admittance")
    assert all(rec.levels == () for _, rec in result.snapshots)
    f = _written(result, tmp_path, figure)
    assert not [t for t in f.legend_texts(f.map) if "cluster" in t]
    assert "admittance" in f.map.get_title()


def test_a_run_stopped_at_once_still_gets_its_figure(tmp_path, figure):
    stop = threading.Event()
    stop.set()  # Ctrl-C before the first cycle
    result = SimRun(find_scenario("t-junction")).run(stop=stop)
    assert result.sim_time_s < 1.0
    f = _written(result, tmp_path, figure)
    assert "the run ended at" in f.map.get_title()
    assert "start" in f.legend_texts(f.map)


def test_a_run_without_motion_gets_one_footprint(tmp_path, figure):
    f = _written(_run("forward-slow", 0.8), tmp_path, figure)
    assert len(f.gid(f.map, "footprint")) == 1
