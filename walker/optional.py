"""Optional dependencies: import one when it is needed, or say what to install (STYLE).

The controller core needs numpy and PyYAML only. Everything else is an extra of the `walker`
distribution (`hardware`: pyserial, python-can, ...; `ros`: rosbags; `plot`: matplotlib) or
comes from outside pip (rclpy from a ROS 2 installation), and is imported by `optional_import`
at the moment it is used, never at import time. A missing one raises the caller's error class
with one line naming what needs it and how to get it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from types import ModuleType

from walker.errors import WalkerError


def optional_import(module: str, *, package: str, needed_for: str, extra: str | None = None,
                    install: str | None = None,
                    error: Callable[[str], Exception] = WalkerError) -> ModuleType:
    """Import `module`, or raise `error(message)` saying what to install.

    Args:
        module: import name, e.g. "serial" or "rosbags.rosbag2".
        package: what provides it, for the message: a PyPI distribution ("pyserial") or
            another name ("rclpy").
        needed_for: what the user is trying to do or use, for the message ("SensONE",
            "writing a run log").
        extra: the walker extra that brings `package` in; the message then says
            `pip install 'walker[extra]'`.
        install: how to get `package` when no extra brings it (e.g. "source a ROS 2
            installation's setup.bash"); used instead of `extra`.
        error: builds the exception from the message (an error class, or a function that
            adds context such as a file name).

    Returns:
        The imported module.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        how = install if install is not None else f"install it with: pip install 'walker[{extra}]'"
        raise error(f"{needed_for} needs the '{package}' package, which is not importable "
                    f"({exc}); {how}") from None
