"""`walker identify` through the CLI (CONTRACTS.md: --json keys, --out, exit codes)."""

from __future__ import annotations

import json
import os
import sys
import warnings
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


# Hostile-tester report on `walker identify` (items 1, 3, 4, 8, 9)


def copy_with(source: Path, target: Path, *, t_scale: float = 1.0,
              cell: tuple[int, str, str] | None = None) -> Path:
    """A copy of a demonstration CSV, its time column scaled, or one (row, column) cell set."""
    lines = source.read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    for row in rows:
        row[0] = repr(float(row[0]) * t_scale)
    if cell is not None:
        index, column, text = cell
        rows[index][header.index(column)] = text
    target.write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n",
                      encoding="utf-8")
    return target


def test_time_in_milliseconds_exits_2_naming_the_period(demo_dir, tmp_path):
    path = copy_with(demo_dir / "forward_slow_1.csv", tmp_path / "forward_slow_1.csv",
                     t_scale=1000.0)
    result = invoke(str(path), "--json")
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert f"{path}: column 't' has a median sample period of 10 (ms?) where 0.01 s" in lines[0]


@pytest.mark.parametrize("text", ["1e300", "inf", "nan"])
def test_a_huge_or_non_finite_cell_exits_2_naming_row_and_column(demo_dir, tmp_path, text):
    path = copy_with(demo_dir / "forward_slow_1.csv", tmp_path / "forward_slow_1.csv",
                     cell=(500, "right_fz", text))  # data row 501: file line 502
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning would fail the run
        result = invoke(str(path))
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert str(path) in lines[0] and "column 'right_fz'" in lines[0]
    assert "line 502 (t=5 s)" in lines[0]
    assert "varied pushes" not in lines[0] and "Warning" not in result.stderr


def test_out_never_replaces_an_existing_file_without_force(demo_dir, tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("admittance: {mass_kg: 30.0}\n", encoding="utf-8")
    files = [str(demo_dir / f"{m}_slow_1.csv") for m in LINEAR_MOVEMENTS]
    refused = invoke(*files, "--out", str(params))
    assert refused.exit_code == 2
    lines = refused.stderr.strip().splitlines()
    assert lines == [f"error: {params}: already exists; pass --force to overwrite it"]
    assert refused.stdout == ""  # refused before any work
    assert params.read_text(encoding="utf-8") == "admittance: {mass_kg: 30.0}\n"
    forced = invoke(*files, "--out", str(params), "--force", "--json")
    assert forced.exit_code == 0, forced.output
    mass = json.loads(forced.stdout)["linear"]["mass_kg"]
    assert apply_params(WalkerConfig(), params).admittance.mass_kg == pytest.approx(mass, rel=1e-12)


def test_a_failed_run_leaves_no_params_file(demo_dir, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    params = tmp_path / "params.yaml"
    result = invoke(str(demo_dir / "forward_slow_1.csv"), "--out", str(params),
                    "--plot", str(tmp_path / "figs"))
    assert result.exit_code == 2
    assert not params.exists()  # the fit is written last, once the figures are made


def test_a_failed_write_keeps_the_old_params_whole(demo_dir, tmp_path, monkeypatch):
    params = tmp_path / "params.yaml"
    params.write_text("admittance: {mass_kg: 30.0}\n", encoding="utf-8")

    def disk_full(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", disk_full)
    result = invoke(str(demo_dir / "forward_slow_1.csv"), "--out", str(params), "--force")
    assert result.exit_code == 2
    error = result.stderr.strip().splitlines()[-1]  # after the note on the angular model
    assert error == f"error: {params}: cannot write (No space left on device)"
    assert params.read_text(encoding="utf-8") == "admittance: {mass_kg: 30.0}\n"
    assert [p.name for p in tmp_path.iterdir()] == ["params.yaml"]


def test_plot_shows_progress_per_figure(demo_dir, tmp_path):
    pytest.importorskip("matplotlib")
    result = invoke(str(demo_dir / "forward_slow_1.csv"), str(demo_dir / "turn360_left_fast_1.csv"),
                    "--plot", str(tmp_path / "figs"), "--json")
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    first = lines.index("figure 1/2: forward_slow_1.csv")
    second = lines.index("figure 2/2: turn360_left_fast_1.csv")
    done = next(i for i, line in enumerate(lines) if line.startswith("wrote 2 figure(s)"))
    assert first < second < done


def test_plot_help_names_the_extra():
    result = runner.invoke(app, ["identify", "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0
    assert "(needs walker[plot])" in result.stdout
