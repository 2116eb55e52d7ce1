"""STYLE: the core loads without pybullet, rich, typer or matplotlib."""

from __future__ import annotations

import subprocess
import sys

CORE = [
    "walker", "walker.core.config", "walker.core.messages", "walker.core.wrench",
    "walker.core.admittance", "walker.core.bundle", "walker.core.grid", "walker.core.clustering",
    "walker.core.selection", "walker.core.shared_control", "walker.core.controller",
    "walker.core.shield", "walker.core.record", "walker.world.maps", "walker.world.raycast",
    "walker.world.plan_cycle",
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
