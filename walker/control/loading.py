"""`--controller`: a built-in name or `package.module:Class`, made into what the loop drives.

Built-in names (SPEC 16): `iwalk` (the i-Walk controller, the default), `admittance` (pure
admittance, no planner) and `dwa` (admittance with a dynamic-window shared controller). The
i-Walk controller runs its own safety layer; any other class runs behind `Shielded`.
"""

from __future__ import annotations

import importlib
import inspect

import numpy as np
from numpy.typing import NDArray

from walker.control.protocol import LoopController
from walker.control.shielded import Shielded
from walker.core.config import WalkerConfig
from walker.core.controller import Controller
from walker.errors import ConfigError

DEFAULT = "iwalk"
BUILTIN: dict[str, str] = {
    "iwalk": "walker.core.controller:Controller",
    "admittance": "walker.control.baselines:PureAdmittance",
    "dwa": "walker.control.dwa:DynamicWindow",
}
"""Short names of the controllers shipped with walker, and their classes."""

_FORM = f"a built-in name ({', '.join(BUILTIN)}) or package.module:Class"


def controller_class(spec: str) -> type:
    """The class `spec` names (module doc), imported; a clear ConfigError if it cannot be."""
    target = BUILTIN.get(spec, spec)
    module_name, sep, class_name = target.partition(":")
    if not sep or not module_name or not class_name or ":" in class_name:
        raise ConfigError(f"--controller {spec!r}: expected {_FORM}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"--controller {spec!r}: cannot import module {module_name!r} "
                          f"({type(exc).__name__}: {exc})") from None
    obj = module
    for part in class_name.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ConfigError(f"--controller {spec!r}: module {module_name!r} has no "
                              f"{class_name!r}")
    if not inspect.isclass(obj):
        raise ConfigError(f"--controller {spec!r}: {class_name!r} is a "
                          f"{type(obj).__name__}, not a class")
    if not callable(getattr(obj, "step", None)):
        raise ConfigError(f"--controller {spec!r}: {class_name} has no step(left, right, "
                          "scan, odometry, dt) method (walker.control.protocol)")
    return obj


def make_controller(spec: str, config: WalkerConfig,
                    static_map_points_m: NDArray[np.float64] | None = None) -> LoopController:
    """The controller `spec` names, ready for the control loop (module doc)."""
    cls = controller_class(spec)
    if cls is Controller:
        return Controller(config, static_map_points_m=static_map_points_m)
    try:
        takes_config = bool(inspect.signature(cls).parameters)
    except (TypeError, ValueError):  # a builtin without a signature: try the documented form
        takes_config = True
    inner = cls(config) if takes_config else cls()
    return Shielded(inner, config, static_map_points_m, name=spec)


def controller_name(spec: str) -> str:
    """A short label: the built-in name, or the class name of `package.module:Class`."""
    return spec if spec in BUILTIN else spec.rpartition(":")[2] or spec
