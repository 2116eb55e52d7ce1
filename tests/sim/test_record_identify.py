"""`walker sim record` then `walker identify`: the sim rollator's passive dynamics come back."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from walker.cli.app import app
from walker.sim.record import sensed_dynamics


@pytest.mark.slow
def test_record_then_identify_recovers_the_passive_dynamics(tmp_path):
    runner = CliRunner()
    demos = tmp_path / "demos"
    # Two processes (the recordings are the same whatever their number).
    r = runner.invoke(app, ["sim", "record", "--reps", "1", "--out", str(demos), "--jobs", "2"])
    assert r.exit_code == 0, r.stderr
    files = sorted(p.name for p in demos.glob("*.csv"))
    assert len(files) == 18 and "turn360_left_fast_1.csv" in files
    params = tmp_path / "params.yaml"
    r = runner.invoke(app, ["identify", str(demos), "--json", "--out", str(params)])
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)
    truth = sensed_dynamics()
    assert d["linear"]["mass_kg"] == pytest.approx(truth["mass_kg"], rel=0.05)
    assert d["linear"]["damping_ns_per_m"] == pytest.approx(
        truth["linear_damping_ns_per_m"], rel=0.05)
    assert d["angular"]["inertia_kgm2"] == pytest.approx(truth["inertia_kgm2"], rel=0.05)
    assert d["angular"]["damping_nms"] == pytest.approx(truth["angular_damping_nms"], rel=0.05)
    # The parameters drive the simulator: the run uses them (damping only changes the feel).
    r = runner.invoke(app, ["sim", "t-junction", "--params", str(params), "--json"])
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout)["decision"]["branch"] == "left"
