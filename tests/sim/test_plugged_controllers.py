"""Plugged controllers in the harness (SPEC 16): a user's own class from their own module, the
baselines, `walker sim compare`, and `walker run --controller` on the simulated clock. Real
PyBullet physics throughout."""

from __future__ import annotations

import json
import textwrap

import pytest
from typer.testing import CliRunner

from walker.cli.app import app

runner = CliRunner()

RECKLESS = textwrap.dedent('''
    from dataclasses import dataclass

    from walker.core.messages import Command


    @dataclass(frozen=True)
    class Record:
        command: Command


    class Reckless:
        """Full speed ahead, whatever the lidar sees: only the safety layer can stop it."""

        def __init__(self, config):
            self.u = config.limits.u_max_mps

        def step(self, left, right, scan, odometry, dt):
            return Record(Command(self.u, 0.0))
''')


@pytest.fixture
def users_module(tmp_path, monkeypatch):
    (tmp_path / "my_controllers.py").write_text(RECKLESS)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_controllers:Reckless"


def _json(result):
    assert result.exit_code in (0, 1), result.output
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_a_reckless_plugged_controller_stops_short_of_the_wall(users_module):
    r = runner.invoke(app, ["sim", "push-into-wall-25n-0deg", "--controller", users_module,
                            "--duration", "8", "--json"])
    d = _json(r)
    assert d["controller"] == users_module
    assert d["collisions"] == 0 and d["min_clearance_m"] > 0.05
    assert d["shield_interventions"] > 0
    assert d["task_success"] and d["success"]
    assert d["distance_m"] > 0.3  # it did drive, full speed, until the shield stopped it


def test_the_baselines_walk_straight_ahead(tmp_path):
    figure = tmp_path / "compare.png"
    r = runner.invoke(app, ["sim", "compare", "forward-medium", "--seeds", "1", "--json",
                            "--duration", "6", "--figure", str(figure)])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout.strip().splitlines()[-1])
    got = {c["controller"]: c for c in d["controllers"]}
    assert list(got) == ["iwalk", "admittance", "dwa"]
    for c in got.values():
        row = c["rows"][0]
        assert row["scenario"] == "forward-medium" and row["runs"] == 1
        assert row["successes"] == 1 and row["collisions"] == 0
        assert row["cycle_ms_median"] > 0 and row["user_effort_ns"] > 0
    # The same scripted user pushes the same forces into free space: the same effort.
    efforts = [c["total"]["user_effort_ns"] for c in got.values()]
    assert max(efforts) - min(efforts) < 0.05 * max(efforts)
    assert got["iwalk"]["total"]["decision_time_median_s"] is None  # no junction here
    assert figure.stat().st_size > 10_000 and d["figure"] == str(figure)


def test_compare_refuses_a_bad_controller_before_running():
    r = runner.invoke(app, ["sim", "compare", "forward-slow", "--controller", "nope:X"])
    assert r.exit_code == 2 and "cannot import module 'nope'" in r.output


def test_walker_run_takes_the_controller_on_the_simulated_clock():
    r = runner.invoke(app, ["run", "--clock", "sim", "--scenario", "forward-slow",
                            "--controller", "dwa", "--duration", "3", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["controller"] == "dwa" and d["cycles"] >= 250
    assert d["max_u_cmd_mps"] > 0.1 and d["safety"]["input_errors"] == 0
