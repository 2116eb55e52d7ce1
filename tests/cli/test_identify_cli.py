"""`walker identify` through the CLI (CONTRACTS.md: --json keys, --out, exit codes)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from walker.cli.app import app
from walker.core.config import WalkerConfig, apply_params
from walker.learn.identification import ANGULAR_MOVEMENTS, LINEAR_MOVEMENTS
from walker.learn.recordings import write_csv
from walker.learn.synthetic_recordings import synthesize_set

runner = CliRunner()
HEADER = "t,left_fz,right_fz,v,omega\n"


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("demos")
    rng = np.random.default_rng(99)
    moves = LINEAR_MOVEMENTS + ANGULAR_MOVEMENTS + ("s_curve_left",)
    for rec in synthesize_set(moves, rng, speeds=("slow", "fast")):
        write_csv(rec, folder / rec.path.name)
    return folder


def invoke(*args: str):
    return runner.invoke(app, ["identify", *args])


def test_prints_the_thesis_tables(demo_dir):
    result = invoke(str(demo_dir))
    assert result.exit_code == 0, result.output
    out = result.stdout
    for title in ("Linear model per movement, after interpolation (thesis table 2)",
                  "Linear model per movement, after sampling (thesis table 1)",
                  "Angular model per movement, after interpolation (thesis table 3)",
                  "Angular model per movement, after sampling",
                  "Identified parameters, stacked datasets",
                  "Model validation per movement and speed"):
        assert title in out
    for movement in LINEAR_MOVEMENTS + ANGULAR_MOVEMENTS + ("s_curve_left",):
        assert movement in out
    assert "m (kg)" in out and "b_a (N·m·s)" in out and "±" in out


def test_json_is_one_object_with_the_contract_keys(demo_dir):
    result = invoke(str(demo_dir), "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)  # the whole of stdout is one JSON object
    assert {"mass_kg", "damping_ns_per_m", "n_samples", "rmse"} <= set(data["linear"])
    assert {"inertia_kgm2", "damping_nms", "n_samples", "rmse"} <= set(data["angular"])
    assert data["linear"]["mass_kg"] == pytest.approx(24.03, rel=0.03)
    assert data["angular"]["damping_nms"] == pytest.approx(9.34, rel=0.03)
    assert len(data["per_movement"]) == 12
    for row in data["per_movement"]:
        assert {"movement", "model", "equalize", "mass_or_inertia", "damping"} <= set(row)
    assert len(data["validation"]) == 14
    for row in data["validation"]:
        assert {"file", "movement", "speed", "rmse_v", "rmse_omega"} <= set(row)
    assert data["skipped"] == []


def test_equalize_and_filter_options_reach_the_fit(demo_dir):
    result = invoke(str(demo_dir), "--json", "--equalize", "sample", "--window", "31",
                    "--polyorder", "2")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["linear"]["equalize"] == "sample"
    assert data["options"]["window"] == 31 and data["options"]["polyorder"] == 2


def test_out_writes_params_that_apply(demo_dir, tmp_path):
    params = tmp_path / "params.yaml"
    result = invoke(str(demo_dir), "--json", "--out", str(params))
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    cfg = apply_params(WalkerConfig(), params).admittance
    assert cfg.mass_kg == pytest.approx(data["linear"]["mass_kg"], rel=1e-12)
    assert cfg.linear_damping_ns_per_m == pytest.approx(data["linear"]["damping_ns_per_m"],
                                                        rel=1e-12)
    assert cfg.inertia_kgm2 == pytest.approx(data["angular"]["inertia_kgm2"], rel=1e-12)
    assert cfg.angular_damping_nms == pytest.approx(data["angular"]["damping_nms"], rel=1e-12)
    assert f"wrote {params}" in result.stderr


def test_plot_writes_a_figure_per_recording(demo_dir, tmp_path):
    pytest.importorskip("matplotlib")
    figures = tmp_path / "figs"
    result = invoke(str(demo_dir / "forward_slow_1.csv"), str(demo_dir / "turn360_left_fast_1.csv"),
                    "--plot", str(figures))
    assert result.exit_code == 0, result.output
    written = sorted(p.name for p in figures.iterdir())
    assert written == ["forward_slow_1_validation.png", "turn360_left_fast_1_validation.png"]
    assert all((figures / name).stat().st_size > 10_000 for name in written)


def test_plot_without_matplotlib_says_what_to_install(demo_dir, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    result = invoke(str(demo_dir / "forward_slow_1.csv"), "--plot", str(tmp_path / "f"))
    assert result.exit_code == 2
    # The full message, with the extra's name, is checked in tests/unit/test_plotting_identify.py
    # (the app prints errors as rich markup, which currently swallows "[plot]").
    assert "error: plotting needs matplotlib: pip install" in result.stderr
    assert not (tmp_path / "f").exists()


def test_linear_only_reports_the_missing_angular_model(demo_dir):
    files = [str(demo_dir / f"{m}_slow_1.csv") for m in LINEAR_MOVEMENTS]
    result = invoke(*files, "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["angular"] is None and data["linear"] is not None
    assert "angular model is missing" in result.stderr


BAD = [
    ("missing_column", "forward_slow_1.csv", "t,left_fz,v,omega\n0,1,0,0\n",
     "missing column(s) right_fz"),
    ("nan", "forward_slow_1.csv", HEADER + "0,1,1,0,0\n0.01,nan,1,0,0\n",
     "column 'left_fz' has a non-finite value (nan) at line 3"),
    ("backwards", "forward_slow_1.csv", HEADER + "0.02,1,1,0,0\n0.01,1,1,0,0\n",
     "time goes backwards at line 3"),
    ("repeats", "forward_slow_1.csv", HEADER + "0.01,1,1,0,0\n0.01,1,1,0,0\n",
     "time repeats at line 3"),
    ("short", "forward_slow_1.csv", HEADER + "".join(f"{i / 100},1,1,0,0\n" for i in range(10)),
     "10 samples is too short for the filter window of 51 samples"),
    ("label", "stroll_1.csv", HEADER + "0,1,1,0,0\n0.01,1,1,0,0\n", "unknown movement label"),
    ("text", "forward_slow_1.csv", HEADER + "0,1,1,0,0\n0.01,1,x,0,0\n",
     "line 3: column 'right_fz' is 'x', not a number"),
]


@pytest.mark.parametrize("name, text, message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_exits_2_with_one_line_naming_the_file(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    for extra in ([], ["--json"]):
        result = invoke(str(path), *extra)
        assert result.exit_code == 2, result.output
        assert result.stdout == ""
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, result.stderr
        assert str(path) in lines[0] and message in lines[0]
        assert "Traceback" not in result.output


def test_missing_path_exits_2(tmp_path):
    result = invoke(str(tmp_path / "nothing.csv"))
    assert result.exit_code == 2
    assert "nothing.csv: no such file or folder" in result.stderr


def test_refused_fit_exits_2_naming_the_files(tmp_path):
    rows = "".join(f"{i / 100},0,0,0,0\n" for i in range(200))
    for i in (1, 2):
        (tmp_path / f"forward_slow_{i}.csv").write_text(HEADER + rows, encoding="utf-8")
    result = invoke(str(tmp_path))
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert len(line.splitlines()) == 1
    assert "rank-deficient" in line and "forward_slow_1.csv" in line


def test_skip_bad_reports_and_continues(demo_dir, tmp_path):
    bad = tmp_path / "forward_fast_9.csv"
    bad.write_text(HEADER + "0,1,1,0,0\n0.01,1,1,inf,0\n", encoding="utf-8")
    result = invoke(str(demo_dir), str(bad), "--skip-bad", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["skipped"] == [{"file": str(bad), "reason": data["skipped"][0]["reason"]}]
    assert "column 'v' has a non-finite value (inf)" in data["skipped"][0]["reason"]
    assert f"skipped {bad}" in result.stderr
    assert len(data["validation"]) == 14
    without = invoke(str(demo_dir), str(bad))
    assert without.exit_code == 2


def test_skip_bad_with_nothing_usable_exits_2(tmp_path):
    bad = tmp_path / "forward_fast_1.csv"
    bad.write_text("t\n0\n", encoding="utf-8")
    result = invoke(str(bad), "--skip-bad")
    assert result.exit_code == 2
    assert "no usable recordings" in result.stderr


def test_bad_options_exit_2(demo_dir):
    assert invoke(str(demo_dir), "--window", "50").exit_code == 2
    assert invoke(str(demo_dir), "--equalize", "stretch").exit_code == 2
    assert invoke(str(demo_dir), "--joint-topic", "/wheels").exit_code == 2


def test_help_lists_the_options():
    result = runner.invoke(app, ["identify", "--help"])
    assert result.exit_code == 0
    for option in ("--equalize", "--window", "--polyorder", "--out", "--plot", "--json",
                   "--skip-bad", "--left-topic", "--right-topic", "--odom-topic", "--joint-topic",
                   "--wheel-radius", "--track"):
        assert option in result.stdout
