"""`walker plan` and `walker config show` through the CLI (CONTRACTS.md)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from walker.cli.app import app

runner = CliRunner()

EXPECTED = [
    ("open_hall", "0,0,0", "normal"),
    ("open_hall", "9.2,0,0", "idle"),
    ("straight_wall", "0.8,0,45deg", "assistive"),
    ("straight_wall", "1.2,0,0", "idle"),
    ("t_junction", "0.5,0,0", "observing"),
    ("t_junction", "-4,0,0", "normal"),
    ("crossroads", "-5.5,0,0", "normal"),
    ("crossroads", "-2.5,0,0", "observing"),
    ("doorway", "-1.0,0,0", "normal"),
    ("doorway", "-1.0,2.0,0", "assistive"),
    ("corridor_obstacles", "1.0,0,0", "normal"),
    # The levels see no cluster past the boxes (thesis: idle); the tight level's passage is
    # followed (SPEC 6.1).
    ("corridor_obstacles", "6.5,0,0", "assistive"),
    # omega_d = 0.1 gives phi_h = 0.12, which makes the near cluster at +0.22 rad the closer
    # one in the lab, but the user's own arc is free for 4 m: Assistive does not engage
    # (SPEC 13), the state is Normal.
    ("lab", "3,2.5,0", "normal"),
]


def plan_json(*args):
    result = runner.invoke(app, ["plan", *args, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.mark.parametrize("map_name, pose, state", EXPECTED)
def test_plan_json_contract_on_every_shipped_map(map_name, pose, state):
    d = plan_json("--map", map_name, "--pose", pose, "--u-d", "0.4", "--omega-d", "0.1")
    assert set(d) >= {"state", "levels", "selected", "command", "damping"}
    assert d["state"] == state
    assert [lv["radius_m"] for lv in d["levels"]] == [2.0, 4.0]
    for lv in d["levels"]:
        assert set(lv) >= {"radius_m", "n_paths", "n_free", "clusters"}
        assert 0 <= lv["n_free"] <= lv["n_paths"]
        for c in lv["clusters"]:
            assert set(c) >= {"phi_rad", "span_m", "kappa", "kappa_min", "kappa_max"}
    assert set(d["command"]) == {"u_cmd", "omega_cmd"}
    # Idle caps the forward speed at 0.02 m/s (SPEC 13), a tight-space passage at 0.3 m/s
    # (SPEC 6.1).
    narrow = d["tight"] is not None and d["tight"]["narrow"]
    assert d["requested"]["u_cmd"] == pytest.approx(
        0.02 if d["state"] == "idle" else 0.3 if narrow else 0.4)
    assert narrow == ((map_name, pose) in {("corridor_obstacles", "6.5,0,0")})
    # The command is the request unless the shield limits it (SPEC 12: fronts 0.08 m from the
    # wall in open_hall at 9.2 and straight_wall at 1.2 get no forward speed).
    shield = d["shield"]
    expected = shield["speed_limit_mps"] if shield["limited"] else d["requested"]["u_cmd"]
    assert d["command"]["u_cmd"] == pytest.approx(expected)
    damping = {"normal": 26.33, "assistive": 26.33, "observing": 56.33, "idle": 1033.33}
    assert d["damping"]["linear_ns_per_m"] == damping[d["state"]]
    if d["state"] == "idle":
        assert d["selected"] is None
        assert d["requested"]["omega_cmd"] == pytest.approx(0.06)
        assert abs(d["command"]["omega_cmd"]) <= 0.06 + 1e-12
    else:
        assert set(d["selected"]) >= {"level_radius_m", "phi_rad", "span_m", "kappa"}


def test_plan_table_and_plot(tmp_path):
    fig = tmp_path / "plan.png"
    result = runner.invoke(app, ["plan", "--map", "t_junction", "--pose", "0.5,0,0",
                                 "--plot", str(fig)])
    assert result.exit_code == 0, result.output
    assert "observing" in result.stdout and "clusters per level" in result.stdout
    assert fig.stat().st_size > 10_000 and fig.read_bytes()[:4] == b"\x89PNG"


def test_plan_accepts_a_map_path(tmp_path):
    from walker.world.maps import shipped_map

    d = plan_json("--map", str(shipped_map("open_hall")), "--pose", "0,0,0")
    assert d["state"] == "normal"


@pytest.mark.parametrize("args, needle", [
    (["--map", "t_junction", "--pose", "1,2"], "--pose: expected X,Y,YAW"),
    (["--map", "t_junction", "--pose", "a,b,c"], "--pose: expected numbers"),
    (["--map", "nowhere", "--pose", "0,0,0"], "unknown map 'nowhere'"),
    (["--map", "/tmp/definitely/missing.yaml", "--pose", "0,0,0"], "missing.yaml"),
    (["--map", "t_junction", "--pose", "0,0,0", "--u-d", "nan"], "--u-d must be finite"),
])
def test_plan_bad_input_is_one_line_exit_2(args, needle):
    result = runner.invoke(app, ["plan", *args])
    assert result.exit_code == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert "Traceback" not in result.output


def test_plan_bad_config_is_one_line_exit_2(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("bundle:\n  radi_m: [2]\n")
    result = runner.invoke(app, ["plan", "--map", "open_hall", "--pose", "0,0,0", "-c", str(cfg)])
    assert result.exit_code == 2
    assert "did you mean 'radii_m'" in result.stderr


def test_config_show_table_and_yaml():
    result = runner.invoke(app, ["config", "show"])
    assert result.exit_code == 0 and "1033.33" in result.stdout
    result = runner.invoke(app, ["config", "show", "--yaml"])
    import yaml

    data = yaml.safe_load(result.stdout)
    assert data["damping"]["observing_ns_per_m"] == 56.33
    assert data["bundle"]["radii_m"] == [2.0, 4.0]


@pytest.mark.parametrize("pose", ["3,2.5,0", "12,2.5,0"])
def test_lab_straight_intention_is_normal(pose):
    assert plan_json("--map", "lab", "--pose", pose, "--u-d", "0.4")["state"] == "normal"


@pytest.mark.parametrize("args, needle", [
    (["--pose", "100,0,0"], "is off the map"),
    (["--pose", "10.1,0,0"], "is inside an obstacle"),
    (["--pose", "0,0,0", "--plot", "/nonexistent/folder/x.png"], "does not exist"),
    (["--pose", "0,0,0", "--plot", "plan.txt"], "unknown figure format"),
    (["--pose", "0,0,0", "--u-d", "abc"], "Invalid value for '--u-d'"),
])
def test_plan_refuses_bad_poses_and_paths(args, needle):
    result = runner.invoke(app, ["plan", "--map", "open_hall", *args])
    assert result.exit_code == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], result.stderr


def test_unknown_command_is_one_line():
    result = runner.invoke(app, ["bogus"])
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        "error: No such command 'bogus'. (see 'walker --help')"]


@pytest.mark.parametrize("x", [1.55, 1.65, 1.75])
def test_lidar_inside_a_wall_is_blind_and_gives_no_forward_speed(x):
    # straight_wall: wall at x in [2.0, 2.2]; the lidar sits 0.4 m ahead of the axle, so the
    # axle is free at these poses while the lidar is at or inside the wall.
    d = plan_json("--map", "straight_wall", "--pose", f"{x},0,0", "--u-d", "1.0")
    assert d["blind"] and d["mode"] == "blind" and d["shield"]["reason"] == "blind"
    # Blind drops the clusters (idle, whose forward speed is capped at 0.02 m/s, SPEC 13);
    # the shield then allows none.
    assert d["state"] == "idle" and d["requested"]["u_cmd"] == pytest.approx(0.02)
    assert d["command"]["u_cmd"] == 0.0


def test_plan_slows_along_the_arc_before_an_obstacle():
    # pillar: a 0.3 m pillar with its face at x = 4.0 and openings on both sides (observing:
    # the robot steers round it). The front, 0.72 m ahead of the axle at x = 3.52, is 0.48 m
    # from the pillar; the shield slows the command and keeps its arc (SPEC 12.1).
    d = plan_json("--map", "pillar", "--pose", "2.8,0,0", "--u-d", "1.0")
    assert d["state"] == "observing" and d["shield"]["reason"] == "limited"
    req, cmd = d["requested"], d["command"]
    assert 0.0 < cmd["u_cmd"] < req["u_cmd"]
    assert cmd["omega_cmd"] / cmd["u_cmd"] == pytest.approx(req["omega_cmd"] / req["u_cmd"])
    assert d["shield"]["clearance_m"] == pytest.approx(0.48, abs=0.01)


def _rotated_map_yaml(tmp_path):
    """A 6 m x 4 m map (0.1 m cells) with origin (1, 2) and yaw 90 deg: it covers x -3..1,
    y 2..8 (corners (1, 2), (1, 8), (-3, 8), (-3, 2)). Its rows 30..39 (grid v 3..4, map x
    -3..-2) are unknown."""
    import math

    import numpy as np

    from walker.core.messages import Pose2D
    from walker.world.maps import OccupancyMap, save_map

    occupied = np.zeros((40, 60), dtype=bool)
    unknown = np.zeros_like(occupied)
    unknown[30:, :] = True
    path = tmp_path / "rotated.yaml"
    save_map(OccupancyMap(occupied=occupied, unknown=unknown, resolution_m=0.1,
                          origin=Pose2D(1.0, 2.0, math.pi / 2)), path)
    return path


def test_plan_on_a_rotated_map_accepts_a_pose_inside_it(tmp_path):
    # (-1, 5) is inside the rotated map (grid u 3, v 2) though outside x 1..7 of an unrotated one.
    d = plan_json("--map", str(_rotated_map_yaml(tmp_path)), "--pose", "-1,5,0")
    assert d["pose"] == {"x_m": -1.0, "y_m": 5.0, "yaw_rad": 0.0}


def test_plan_off_a_rotated_map_names_its_real_extent(tmp_path):
    path = _rotated_map_yaml(tmp_path)
    result = runner.invoke(app, ["plan", "--map", str(path), "--pose", "4,3,0"])
    assert result.exit_code == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert lines == [f"error: {path}: pose (4, 3) is off the map, which covers u 0..6 m, v 0..4 m "
                     "in its grid frame (origin (1, 2) rotated by 90 deg), map-frame corners "
                     "(1, 2), (1, 8), (-3, 8), (-3, 2); the pose is at u 1, v -3 m in the grid "
                     "frame"], result.stderr


def test_plan_refuses_a_pose_in_unknown_space_unless_allowed(tmp_path):
    path = _rotated_map_yaml(tmp_path)
    # (-2.45, 5.05): grid u 3.05, v 3.45, cell row 34, column 30 (unknown).
    result = runner.invoke(app, ["plan", "--map", str(path), "--pose", "-2.45,5.05,0"])
    assert result.exit_code == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert lines == [f"error: {path}: pose (-2.45, 5.05) is in unknown map space (cell row 34, "
                     "column 30 was never observed); pass --allow-unknown to plan there "
                     "anyway"], result.stderr
    d = plan_json("--map", str(path), "--pose", "-2.45,5.05,0", "--allow-unknown")
    assert d["pose"]["x_m"] == -2.45


def test_plan_plot_on_a_rotated_map(tmp_path):
    pytest.importorskip("matplotlib")
    fig = tmp_path / "rotated.png"
    result = runner.invoke(app, ["plan", "--map", str(_rotated_map_yaml(tmp_path)), "--pose",
                                 "-1,5,0", "--plot", str(fig)])
    assert result.exit_code == 0, result.output
    assert fig.read_bytes()[:4] == b"\x89PNG"


def test_allow_unknown_has_help_text():
    result = runner.invoke(app, ["plan", "--help"])
    assert result.exit_code == 0 and "--allow-unknown" in result.stdout
