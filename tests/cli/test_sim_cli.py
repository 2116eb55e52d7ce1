"""`walker sim` through the CLI: run, --list, --json, exit codes, battery, log, plot."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from walker.cli.app import app

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, ["sim", *args])


def test_list():
    r = invoke("--list")
    assert r.exit_code == 0
    for name in ("t-junction-left", "near-wall", "forward-slow", "crossroads-left"):
        assert name in r.stdout
    assert "alias t-junction" in r.stdout


def test_run_live_table_and_summary():
    r = invoke("wall-diagonal", "--duration", "5")
    assert r.exit_code in (0, 1)  # 5 s may be too short for the distance criterion
    assert "wall-diagonal (seed 0)" in r.stdout and "states visited" in r.stdout


def test_json_is_one_object_and_exit_code_follows_success():
    r = invoke("t-junction", "--json")
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["scenario"] == "t-junction-left" and d["success"] is True
    assert d["decision"]["branch"] == "left" and d["exit"] == "left_exit"
    short = invoke("forward-slow", "--duration", "2", "--json")
    assert short.exit_code == 1
    assert json.loads(short.stdout)["success"] is False


def test_log_is_a_bag_identify_can_read(tmp_path):
    from walker.learn.recordings import load_recordings

    log = tmp_path / "forward_medium_1"
    r = invoke("forward-medium", "--duration", "4", "--log", str(log), "--json")
    assert r.exit_code in (0, 1), r.stderr
    loaded = load_recordings([log])
    rec = loaded.recordings[0]
    assert rec.movement == "forward" and rec.speed == "medium"
    assert rec.t[-1] > 3.0 and rec.v.max() > 0.2
    again = invoke("forward-medium", "--duration", "1", "--log", str(log))
    assert again.exit_code == 2 and "already exists" in again.stderr


def test_plot(tmp_path):
    fig = tmp_path / "run.png"
    r = invoke("near-wall", "--duration", "6", "--plot", str(fig), "--json")
    assert r.exit_code in (0, 1)
    assert fig.read_bytes()[:4] == b"\x89PNG" and fig.stat().st_size > 20_000


@pytest.mark.parametrize("args, needle", [
    (["t-junctoin"], "did you mean 't-junction'"),
    (["t-junction", "--duration", "-1"], "--duration must be > 0"),
    (["t-junction", "--seed", "-2"], "--seed must be >= 0"),
    (["battery", "wall-diagonal", "--seeds", "0"], "--seeds must be >= 1"),
])
def test_bad_input_is_one_line_exit_2(args, needle):
    r = invoke(*args)
    assert r.exit_code == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_bad_scenario_file(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text("name: mine\nmap: open_hall\nduraton_s: 3\n")
    r = invoke(str(f))
    assert r.exit_code == 2 and "did you mean 'duration_s'" in r.stderr


def test_battery_json_and_table():
    r = invoke("battery", "wall-diagonal", "--seeds", "2", "--jobs", "2", "--json")
    assert r.exit_code == 0, r.stdout + r.stderr
    d = json.loads(r.stdout)
    row = d["scenarios"][0]
    assert row["scenario"] == "wall-diagonal" and row["runs"] == 2 and row["success_rate"] == 1.0
    assert row["collisions"] == 0
    assert d["runs"] == 2 and d["runs_per_min"] == pytest.approx(2 / (d["wall_time_s"] / 60))
    assert 1 <= d["jobs"] <= 2


@pytest.mark.parametrize("args, needle", [
    (["near-wall", "--plot", "/nonexistent/x.png"], "does not exist"),
    (["near-wall", "--gui"], "--gui needs a display"),
    (["record", "--movements", "forwad"], "unknown movement 'forwad'"),
    (["record", "--reps", "0"], "--reps must be >= 1"),
])
def test_refused_before_running(args, needle, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    r = invoke(*args)
    assert r.exit_code == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_record_refuses_a_folder_with_files(tmp_path):
    (tmp_path / "old.csv").write_text("t\n")
    r = invoke("record", "--out", str(tmp_path))
    assert r.exit_code == 2 and "not an empty folder" in r.stderr
