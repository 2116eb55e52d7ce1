"""Scenario files refused at load, not at run time (SPEC 10 bounds, start checks), scenario
files that name their maps and hold several scenarios, and walls passed through."""

from __future__ import annotations

import math

import pytest
from conftest import box_map

from walker.errors import ScenarioError
from walker.sim.env import SimEnv, WallPassage
from walker.sim.rollator_params import RollatorParams
from walker.sim.scenario import find_scenario, load_scenario_file


def write(tmp_path, name, text):
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


@pytest.mark.parametrize("body, needle", [
    ("name: a\nstart: [0, 0, 0]\n", "a: missing key 'map'"),
    ("name: a\nmap: open_hall\nstart: [0, 0, .nan]\n", "a.start: expected a list of finite"),
    ("name: a\nmap: open_hall\nduration_s: .inf\n", "a.duration_s: expected a finite number"),
    ("name: a\nmap: open_hall\nuser: {speed_mps: 1e6}\n", "speed_mps = 1e+06 is beyond"),
    ("name: a\nmap: open_hall\nuser: {kind: script, script: [{start_s: 0, end_s: 5, "
     "force_n: 1e6}]}\n", "force_n = 1e+06 is beyond the physical bound 300"),
    ("name: a\nmap: open_hall\nfloor_friction: 50\n", "floor_friction must be within 0..2"),
])
def test_bad_scenarios_are_refused_at_load_naming_the_key(tmp_path, body, needle):
    path = write(tmp_path, "s.yaml", body)
    with pytest.raises(ScenarioError, match=None) as err:
        load_scenario_file(path)
    assert needle in str(err.value) and str(err.value).startswith("s.yaml: ")


def test_yaml_exponents_without_a_dot_are_numbers(tmp_path):
    path = write(tmp_path, "s.yaml", "name: a\nmap: open_hall\nduration_s: 2e1\n")
    assert load_scenario_file(path)[0].duration_s == 20.0


@pytest.mark.parametrize("start, needle", [
    ("[500, 0, 0]", "footprint off the map at"),
    ("[-6.2, 0.5, 0]", "footprint inside an obstacle at"),
])
def test_a_start_off_the_map_or_in_a_wall_is_refused(tmp_path, start, needle):
    path = write(tmp_path, "s.yaml", f"name: a\nmap: t_junction\nstart: {start}\n")
    with pytest.raises(ScenarioError, match=needle):
        SimEnv(load_scenario_file(path)[0])


def test_map_paths_are_relative_to_the_scenario_file(tmp_path, monkeypatch):
    import shutil

    from walker.world.maps import shipped_map

    src = shipped_map("open_hall")
    for f in (src, src.with_suffix(".pgm")):
        shutil.copy(f, tmp_path / "maps" / f.name) if (tmp_path / "maps").exists() else (
            (tmp_path / "maps").mkdir(), shutil.copy(f, tmp_path / "maps" / f.name))
    path = write(tmp_path, "scen/a.yaml", "name: a\nmap: ../maps/open_hall.yaml\n")
    monkeypatch.chdir(tmp_path / "scen" / "..")  # elsewhere than the scenario's folder
    (sc,) = load_scenario_file(path.relative_to(tmp_path))
    assert sc.map == str(tmp_path.relative_to(tmp_path) / "scen" / "../maps/open_hall.yaml")
    assert SimEnv(sc).occ_map.shape == SimEnv(find_scenario("forward-slow")).occ_map.shape
    missing = write(tmp_path, "scen/b.yaml", "name: b\nmap: nothere.yaml\n")
    with pytest.raises(ScenarioError, match=r"map 'nothere.yaml' not found \(looked for "
                                            r".*scen/nothere.yaml, relative to the scenario"):
        load_scenario_file(missing)


def test_one_scenario_of_a_file_by_name(tmp_path):
    path = write(tmp_path, "many.yaml", "scenarios:\n"
                 "  - {name: a, map: open_hall, duration_s: 1}\n"
                 "  - {name: b, map: open_hall, start: [1, 0, 0], duration_s: 1}\n")
    assert find_scenario(f"{path}:b").start == (1.0, 0.0, 0.0)
    with pytest.raises(ScenarioError, match=r"holds 2 scenarios \(a, b\); run one as .*:NAME"):
        find_scenario(str(path))
    with pytest.raises(ScenarioError, match="no scenario 'c' .*holds a, b"):
        find_scenario(f"{path}:c")


# ---- walls passed through ------------------------------------------------------------------

WALL = (2.0, -2.0, 2.2, 2.0)  # 0.2 m thick, x 2.0..2.2


def passage():
    return WallPassage(box_map([WALL]), RollatorParams(), (0.0, 0.0, 0.0))


def test_driving_in_free_space_and_touching_a_wall_is_not_a_passage():
    w = passage()
    front = RollatorParams().frame_center_m[0] + RollatorParams().frame_size_m[0] / 2
    for x in (0.2, 0.5, 1.0, 2.0 - front):  # the last pose: the frame's front on the wall
        assert not w.check(x, 0.0, 0.0)


def test_a_jump_through_a_wall_between_checks_is_a_passage():
    w = passage()
    assert w.check(3.0, 0.0, 0.0)  # from x 0 to x 3 in one check: through x 2.0..2.2
    assert not w.check(3.1, 0.0, 0.0)  # beyond it, in free space again


def test_a_footprint_inside_a_wall_is_a_passage():
    w = passage()
    # Turned in place by the wall: the frame (y +-0.28 m) now reaches x 1.9 + 0.28 - 0.05 > 2.0.
    assert w.check(1.9, 0.0, math.pi / 2)
