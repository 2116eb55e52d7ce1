"""The package layers of README "Architecture", checked with import-linter (pyproject.toml).

`walker.sim` and `walker.cli` live in `sim/` and `cli/` (setuptools package-dir), where the
import graph builder does not look; the check runs on a copy of the three folders laid out as
the installed wheel is.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("importlinter")

ROOT = Path(__file__).resolve().parents[2]


def test_import_linter_contracts_hold(tmp_path):
    site = tmp_path / "site"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "walker", site / "walker", ignore=ignore)
    shutil.copytree(ROOT / "sim", site / "walker" / "sim", ignore=ignore)
    shutil.copytree(ROOT / "cli", site / "walker" / "cli", ignore=ignore)
    env = {**os.environ, "PYTHONPATH": str(site)}
    code = ("import sys; from importlinter.cli import lint_imports_command; "
            "sys.exit(lint_imports_command(['--config', sys.argv[1], '--no-cache']))")
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "pyproject.toml")],
                         capture_output=True, text=True, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "8 kept, 0 broken" in out.stdout, out.stdout
