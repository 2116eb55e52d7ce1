"""Device libraries stay out of `import walker.hardware.*` (STYLE: imported only in drivers)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from walker.errors import HardwareError
from walker.hardware import _deps
from walker.hardware.cia402 import CiA402Drive, CiA402Settings, CiA402Wheel
from walker.hardware.sensone import SensONEReader

pytestmark = pytest.mark.timeout(60)

DEVICE_LIBS = ("serial", "can", "canopen", "bota_driver")


def test_importing_drivers_imports_no_device_library():
    code = (
        "import sys\n"
        "import walker.hardware, walker.hardware.interfaces, walker.hardware.odometry\n"
        "import walker.hardware.sensone, walker.hardware.bota, walker.hardware.hokuyo\n"
        "import walker.hardware.cia402, walker.hardware.roboclaw\n"
        f"print(sorted(m for m in {DEVICE_LIBS!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=50, check=True)
    assert out.stdout.strip() == "[]"


def test_missing_library_names_the_extra(monkeypatch):
    def refuse(name, *args, **kwargs):
        raise ImportError(f"No module named {name!r}")

    monkeypatch.setattr(_deps.importlib, "import_module", refuse)
    with pytest.raises(HardwareError, match=r"'pyserial'.*pip install 'walker\[hardware\]'"):
        SensONEReader("/dev/ttyUSB0").open()
    drive = CiA402Drive(CiA402Wheel(1, 4096), CiA402Wheel(2, 4096), CiA402Settings())
    with pytest.raises(HardwareError, match="'python-can'"):
        drive.open()


def test_emulators_share_no_code_with_the_drivers():
    """SPEC 11.1: an emulator that used its driver's encoder or decoder could not catch its bugs."""
    import walker.hardware.emulators as emulators

    folder = Path(emulators.__file__).parent
    for path in sorted(folder.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            elif isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            else:
                continue
            for name in names:
                if name.startswith("walker"):
                    assert name.startswith("walker.hardware.emulators"), f"{path.name}: {name}"
