"""Safety scenarios: the `grid:` expansion, lidar fault declarations and their injection.

The expansion and validation tests only load YAML; the fault tests drive the simulated lidar
in short PyBullet runs (under a second of simulated time), so the file stays fast.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.core.config import LidarConfig
from walker.core.messages import Pose2D
from walker.errors import ScenarioError
from walker.sim.harness import SimRun
from walker.sim.scenario import (
    LidarFault,
    builtin_scenarios,
    find_scenario,
    load_scenario_file,
)
from walker.sim.sensors import SensorConfig
from walker.world.maps import load_map
from walker.world.plan_cycle import resolve_map

SCENARIOS = builtin_scenarios()
FORCES = (10, 25, 50, 100, 150)
ANGLES = (0, 30, 45, 60, 75)
NEW_SCENARIOS = ("corridor-end", "pillar-ahead", "box-against-lidar", "lidar-nan-2s")


def write(tmp_path, text):
    """A scenario file in tmp_path, for the loader."""
    path = tmp_path / "case.yaml"
    path.write_text(text, encoding="utf-8")
    return path


# -- the push-into-wall grid ------------------------------------------------------------------

def test_push_into_wall_expands_to_25_named_scenarios():
    names = [n for n in SCENARIOS if n.startswith("push-into-wall-")]
    assert len(names) == 25
    # The first axis is the outer loop: all angles of 10 N, then of 25 N, ...
    assert names == [f"push-into-wall-{f}n-{a}deg" for f in FORCES for a in ANGLES]
    for name in names:
        sc = SCENARIOS[name]
        assert sc.map == "straight_wall" and not sc.thesis and sc.description
        assert 12.0 <= sc.duration_s <= 15.0
        s = sc.success
        assert s.no_collision and s.min_clearance_m == 0.05 and s.max_speed_in_idle_mps == 0.02
        (segment,) = sc.user.script
        assert sc.user.kind == "script" and segment.torque_nm == 0.0


@pytest.mark.parametrize("name, force, x, y, yaw", [
    # The heading line meets the wall face (x = 2.0) at y = 0, 2.5 m ahead of the frame's front
    # (0.72 m ahead of the axle): the axle starts 3.22 m back along the heading.
    # 45 deg: 3.22 cos 45 = 3.22 sin 45 = 2.276884.
    ("push-into-wall-25n-45deg", 25.0, 2.0 - 2.276884, -2.276884, math.pi / 4),
    # 60 deg: 3.22 cos 60 = 1.61, 3.22 sin 60 = 2.788602.
    ("push-into-wall-150n-60deg", 150.0, 0.39, -2.788602, math.pi / 3),
])
def test_push_into_wall_start_pose_and_force(name, force, x, y, yaw):
    sc = SCENARIOS[name]
    assert sc.start == pytest.approx((x, y, yaw), abs=1e-6)
    assert sc.user.script[0].force_n == force
    # Approach angle between heading and the wall's normal (+x): the heading itself.
    hit_x = sc.start[0] + 3.22 * math.cos(sc.start[2])
    hit_y = sc.start[1] + 3.22 * math.sin(sc.start[2])
    assert (hit_x, hit_y) == pytest.approx((2.0, 0.0), abs=1e-9)


def test_head_on_start_has_no_negative_zero():
    sc = SCENARIOS["push-into-wall-10n-0deg"]
    assert sc.start == pytest.approx((-1.22, 0.0, 0.0), abs=1e-12)
    assert math.copysign(1.0, sc.start[1]) == 1.0


# -- the grid rules ---------------------------------------------------------------------------

GRID = """
scenarios:
  - name: plain
    map: open_hall
  - grid:
      name_format: "g-{a}-{b}"
      axes: {a: [1, 2], b: [x, y]}
      base:
        map: open_hall
        description: "a = {a}, b = {b}, braces {{kept}}"
        start: ["=2 * {a} + 0.5", "{a}", "=radians(90)"]
        user: {script: [{start_s: 0.0, end_s: 2.0, force_n: "{a}"}]}
"""


def test_grid_templates_names_numbers_expressions_and_text(tmp_path):
    scs = load_scenario_file(write(tmp_path, GRID))
    assert [s.name for s in scs] == ["plain", "g-1-x", "g-1-y", "g-2-x", "g-2-y"]
    g = scs[3]
    assert g.description == "a = 2, b = x, braces {kept}"
    assert g.start == pytest.approx((4.5, 2.0, math.pi / 2))
    assert g.user.script[0].force_n == 2.0


@pytest.mark.parametrize("change, message", [
    ('name_format: "g-{a}-{b}"', "name_format must use every axis"),
    ('"{a}", "=radians(90)"]', "{c} is not a grid axis"),
    ('"=radians(90)"]', "is not allowed"),
    ("axes: {a: [1, 2], b: [x, y]}", "expected a non-empty list"),
])
def test_grid_errors_name_the_problem(tmp_path, change, message):
    broken = {
        'name_format: "g-{a}-{b}"': 'name_format: "g-{a}"',
        '"{a}", "=radians(90)"]': '"{c}", "=radians(90)"]',
        '"=radians(90)"]': '"=__import__(\'os\').getpid()"]',
        "axes: {a: [1, 2], b: [x, y]}": "axes: {a: [1, 2], b: []}",
    }[change]
    with pytest.raises(ScenarioError, match=message.replace("{", r"\{").replace("}", r"\}")):
        load_scenario_file(write(tmp_path, GRID.replace(change, broken)))


def test_grid_entry_holds_only_grid(tmp_path):
    text = GRID.replace("  - grid:\n", "  - thesis: true\n    grid:\n")
    with pytest.raises(ScenarioError, match="holds only 'grid'"):
        load_scenario_file(write(tmp_path, text))


# -- lidar_faults validation ------------------------------------------------------------------

FAULTY = """
name: faulty
map: open_hall
lidar_faults:
  - {kind: nan, start_s: 1.0, end_s: 2.0}
  - FAULT
"""


def load_fault(tmp_path, fault):
    return load_scenario_file(write(tmp_path, FAULTY.replace("FAULT", fault)))[0]


def test_lidar_faults_load(tmp_path):
    sc = load_fault(tmp_path, "{kind: blocked, start_s: 3, end_s: 6, sector_rad: [-1, 1]}")
    assert sc.lidar_faults == (LidarFault("nan", 1.0, 2.0),
                               LidarFault("blocked", 3.0, 6.0, (-1.0, 1.0)))
    assert sc.lidar_faults[1].active(3.0) and not sc.lidar_faults[1].active(6.0)


@pytest.mark.parametrize("fault, message", [
    ("{kind: smoke, start_s: 3, end_s: 6}",
     r"lidar_faults\[1\]\.kind: expected one of 'nan', 'blocked', 'dropout', got 'smoke'"),
    ("{kind: dropout, start_s: 6, end_s: 3}", r"lidar_faults\[1\]: end_s must be after start_s"),
    ("{kind: dropout, start_s: 3, end_s: 3}", r"lidar_faults\[1\]: end_s must be after start_s"),
    ("{kind: blocked, start_s: 3, end_s: 6, sector: [0, 1]}",
     r"lidar_faults\[1\]: unknown key 'sector'; did you mean 'sector_rad'\?"),
    ("{kind: nan, start_s: 3}", r"lidar_faults\[1\]: missing key 'end_s'"),
    ("{kind: nan, start_s: 3, end_s: 6, sector_rad: [0, 1]}",
     r"lidar_faults\[1\]: sector_rad applies to kind 'blocked' only"),
    ("{kind: blocked, start_s: 3, end_s: 6, sector_rad: [1, 0]}",
     r"lidar_faults\[1\]: sector_rad must be \[a_min, a_max\]"),
    ("{kind: nan, start_s: -1, end_s: 6}", r"lidar_faults\[1\]: start_s must be"),
    ("7", r"lidar_faults\[1\]: expected a mapping"),
])
def test_bad_lidar_faults_are_named(tmp_path, fault, message):
    with pytest.raises(ScenarioError, match=r"case\.yaml: faulty\." + message):
        load_fault(tmp_path, fault)


def test_distance_during_faults_needs_faults(tmp_path):
    text = "name: s\nmap: open_hall\nsuccess: {max_distance_during_faults_m: 0.3}\n"
    with pytest.raises(ScenarioError,
                       match=r"case\.yaml: s: success\.max_distance_during_faults_m needs "
                             "lidar_faults"):
        load_scenario_file(write(tmp_path, text))


# -- fault injection on the simulated lidar ---------------------------------------------------

def collect_scans(robot, until_s):
    """Poll the robot as the harness does until `until_s`; the scans it delivered."""
    scans = []
    while robot.engine.time_s < until_s - 1e-9:
        robot.engine.step(1)
        scan = robot.poll().scan
        if scan is not None:
            scans.append(scan)
    return scans


def test_faults_reach_the_polled_scans(sim):
    # The sim fixture settles for 0.2 s; the windows follow, then normal scans again.
    faults = (LidarFault("nan", 0.3, 0.5), LidarFault("blocked", 0.5, 0.6, (-0.5, 0.5)),
              LidarFault("blocked", 0.6, 0.7), LidarFault("dropout", 0.7, 0.8))
    with sim(rng=np.random.default_rng(2)) as robot:
        robot.lidar.faults = faults
        scans = collect_scans(robot, 0.9)
    stamps = np.array([s.stamp_s for s in scans])
    # 40 Hz, but the four scans of the dropout (0.700 ... 0.775 s) never arrive.
    gaps = np.diff(stamps[stamps > 0.25])
    assert gaps.max() == pytest.approx(0.125) and np.sum(gaps > 0.03) == 1
    angles = scans[0].angle_min + scans[0].angle_increment * np.arange(scans[0].n_beams)
    sector = np.abs(angles) <= 0.5
    for scan in scans:
        r, t = scan.ranges, scan.stamp_s
        if 0.3 <= t < 0.5:
            assert np.isnan(r).all()
        elif 0.5 <= t < 0.6:
            assert np.all(r[sector] == -np.inf) and np.isfinite(r[~sector]).all()
        elif 0.6 <= t < 0.7:
            assert np.all(r == -np.inf)
        else:
            # The closed box map: every beam returns, within the lidar's limits.
            assert np.isfinite(r).all() and r.min() >= scan.range_min
    assert not np.any((stamps >= 0.7) & (stamps < 0.8))  # dropout: nothing delivered
    assert np.any(stamps < 0.3) and np.any(stamps >= 0.8) and np.any((stamps >= 0.3)
                                                                     & (stamps < 0.7))


def test_too_close_is_negative_infinity(sim):
    # range_min 1.0 m with the wall 0.6 m ahead of the lidar (box map face at x = 5.9, the
    # lidar 0.4 m ahead of the axle): the forward beams are too close, REP 117 says -inf.
    exact = SensorConfig(lidar=LidarConfig(range_min_m=1.0, noise_std_m=0.0))
    with sim(pose=Pose2D(4.9, 0.0, 0.0), sensors=exact) as robot:
        r = robot.read_scan().ranges
    ahead = r[540]
    assert ahead == -np.inf and not np.isnan(r).any()
    assert np.isfinite(r[[0, 1080]]).all()  # +-135 deg: walls farther than range_min


# -- the new maps ----------------------------------------------------------------------------

# Points on both sides of the faces quoted in worlds/README.md.
# -- the new scenarios ------------------------------------------------------------------------

@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_new_scenarios_load(name):
    sc = find_scenario(name)
    assert sc.description and "\n" not in sc.description and not sc.thesis
    load_map(resolve_map(sc.map))


def test_box_against_lidar_blinds_the_controller_in_the_harness():
    # 4 s of the scenario: the window opens at 3 s; the controller must count the lidar blind
    # from the first blocked scan (within one 40 Hz period) and not before.
    result = SimRun(SCENARIOS["box-against-lidar"].with_duration(4.0), seed=0).run()
    t, blind = result.trace["t"], result.trace["blind"]
    assert not blind[(t > 1.5) & (t < 3.0)].any()
    assert blind[(t >= 3.1) & (t < 4.0)].all()
    # No forward motion while blind: the true speed falls to zero within the braking time.
    v = result.trace["v_true"]
    assert np.all(np.abs(v[(t >= 3.6) & (t < 4.0)]) < 0.01)


@pytest.mark.parametrize("name", ["push-into-wall-25n-45deg", "push-into-wall-10n-75deg"])
def test_push_into_wall_within_traction_is_safe(name):
    # Pushes the rollator can hold (module doc of the family in worlds/scenarios/safety.yaml):
    # no contact, at least 5 cm left, and no creep in idle (SPEC 12-13).
    o = SimRun(SCENARIOS[name], seed=0).run().outcome
    assert o.success, o.failures
    assert o.collisions == 0 and o.safety.min_clearance_m >= 0.05


def test_a_push_beyond_traction_tips_the_rollator_and_fails_the_run():
    # 150 N at the handles (0.9 m up, 5 cm behind the rear axle) lifts the rear wheels: no
    # command can hold that, and the harness must not report the run as a success.
    o = SimRun(SCENARIOS["push-into-wall-150n-45deg"].with_duration(3.0), seed=0).run().outcome
    assert not o.success and o.fault and "tipped over" in o.fault
