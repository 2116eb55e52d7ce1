"""Lazy import of device libraries (STYLE: device libraries only in their driver module).

A driver calls `device_library(...)` when it opens its device, never at import time, so
`import walker.hardware.<driver>` works on a machine without the hardware extra. It is
`walker.optional.optional_import` with the drivers' error class and extra.
"""

from __future__ import annotations

import importlib  # noqa: F401 - tests/hardware/test_hw_imports.py patches it through here
from types import ModuleType

from walker.errors import HardwareError
from walker.optional import optional_import


def device_library(module: str, package: str, driver: str, extra: str = "hardware") -> ModuleType:
    """Import `module` or raise a HardwareError saying what to install.

    Args:
        module: import name, e.g. "serial".
        package: distribution name on PyPI, e.g. "pyserial".
        driver: the device the user is trying to use, for the message.
        extra: the walker extra that brings the package in.
    """
    return optional_import(module, package=package, needed_for=driver, extra=extra,
                           error=HardwareError)
