"""STYLE: the core loads without pybullet, rich, typer or matplotlib."""

from __future__ import annotations

import subprocess
import sys

CORE = [
    "walker", "walker.config", "walker.messages", "walker.wrench", "walker.admittance",
    "walker.bundle", "walker.grid", "walker.clustering", "walker.selection",
    "walker.shared_control", "walker.controller", "walker.maps", "walker.raycast",
    "walker.plan_cycle", "walker.record",
]
FORBIDDEN = ["pybullet", "rich", "typer", "matplotlib", "click"]


def test_core_does_not_import_heavy_or_ui_packages():
    code = (
        "import sys\n"
        f"for m in {CORE!r}: __import__(m)\n"
        f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
