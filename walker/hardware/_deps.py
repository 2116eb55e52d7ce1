"""Lazy import of device libraries (STYLE: device libraries only in their driver module).

A driver calls `device_library(...)` when it opens its device, never at import time, so
`import walker.hardware.<driver>` works on a machine without the hardware extra.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from walker.errors import HardwareError


def device_library(module: str, package: str, driver: str, extra: str = "hardware") -> ModuleType:
    """Import `module` or raise a HardwareError saying what to install.

    Args:
        module: import name, e.g. "serial".
        package: distribution name on PyPI, e.g. "pyserial".
        driver: the device the user is trying to use, for the message.
        extra: the walker extra that brings the package in.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise HardwareError(
            f"{driver} needs the '{package}' package, which is not importable ({exc}); "
            f"install it with: pip install 'walker[{extra}]'"
        ) from None
