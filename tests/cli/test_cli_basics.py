"""The `walker` command as a user meets it: usage, version, flags, strict JSON, one-line
errors for bad options, Ctrl-C."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from typer.testing import CliRunner

from walker.cli.app import app
from walker.cli.output import finite_or_none

runner = CliRunner()


def _strict(text: str):  # type: ignore[no-untyped-def]
    def refuse(name: str):  # type: ignore[no-untyped-def]
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_bare_walker_prints_the_usage_and_no_error_line():
    r = subprocess.run([sys.executable, "-m", "walker.cli"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0
    assert "Usage: " in r.stdout and "Commands" in r.stdout
    assert "error" not in r.stderr


def test_version():
    from importlib.metadata import version

    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.stdout.strip() == f"walker {version('walker')}"


def test_flags_show_as_flags_in_the_help():
    r = runner.invoke(app, ["plan", "--help"], env={"COLUMNS": "120"})
    line = next(ln for ln in r.stdout.splitlines() if "--json" in ln)
    assert "<bool>" not in line and "Print one JSON object only." in line


def test_non_finite_numbers_become_null_at_any_depth():
    data = {"a": math.inf, "b": [1.0, -math.inf, {"c": math.nan}], "d": np.float64("nan"),
            "e": np.float32(2.5), "f": "inf", "g": 3}
    assert finite_or_none(data) == {"a": None, "b": [1.0, None, {"c": None}], "d": None,
                                    "e": 2.5, "f": "inf", "g": 3}


def test_plan_json_is_strict_json():
    # Straight down an open hall: nothing ahead within reach, so distances are unbounded.
    r = runner.invoke(app, ["plan", "--map", "open_hall", "--pose", "0,0,0", "--json"])
    assert r.exit_code == 0, r.output
    _strict(r.stdout)
    assert "Infinity" not in r.stdout and "NaN" not in r.stdout


@pytest.mark.parametrize("args, needle", [
    (["sim", "record", "--seed", "-1"], "--seed must be >= 0, got -1"),
    (["run", "--seed", "-5"], "must be >= 0, got -5"),
    (["run", "--map", "open_hal", "--duration", "1"], "did you mean 'open_hall'?"),
    (["sim", "battery", "wall-diagonal", "--jobs", "0"], "--jobs must be >= 1"),
])
def test_bad_options_are_one_line_exit_2(args, needle, tmp_path):
    r = subprocess.run([sys.executable, "-m", "walker.cli", *args], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and needle in lines[0], r.stderr


def test_ctrl_c_ends_walker_sim_with_the_summary_of_what_ran(tmp_path):
    log = tmp_path / "log"
    proc = subprocess.Popen([sys.executable, "-m", "walker.cli", "sim", "t-junction", "--json",
                             "--log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 60
    while not log.exists() and time.monotonic() < deadline:  # the run is about to start
        time.sleep(0.1)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted at" in err
    d = _strict(out)
    assert d["interrupted"] is True and 0 < d["sim_time_s"] < 30.0


def test_tables_fold_values_instead_of_cutting_them(monkeypatch):
    import io

    from rich.table import Table

    from walker.cli.output import PIPED_WIDTH, TableConsole

    table = Table(title="fit")
    for name in ("movement", "inertia J (kg·m²)", "damping b_a (N·m·s)", "R²"):
        table.add_column(name, no_wrap=True)
    table.add_row("turn360_left", "3.891234567", "6.742345678", "0.987654321")
    out = io.StringIO()
    TableConsole(file=out, width=40).print(table)
    text = out.getvalue()
    assert "…" not in text
    body = [ln.split("│")[1:-1] for ln in text.splitlines() if ln.startswith("│")]
    cells = ["".join(row[i].strip() for row in body) for i in range(4)]
    assert cells == ["turn360_left", "3.891234567", "6.742345678", "0.987654321"]  # folded
    monkeypatch.delenv("COLUMNS", raising=False)
    assert TableConsole(file=io.StringIO()).width == PIPED_WIDTH  # not a terminal
