"""One exception tree for walker.

Every error a user can cause (bad files, bad options, bad sensor data) is a `WalkerError`,
so the CLI can answer it with one line and exit code 2; anything else is a bug and keeps
its traceback. Children also subclass the matching built-in so callers that catch
`ValueError` or `RuntimeError` keep working.
"""

from __future__ import annotations


class WalkerError(Exception):
    """Root of all errors walker raises on purpose."""


class ConfigError(WalkerError, ValueError):
    """A configuration file, key or value is wrong."""


class InputError(WalkerError, ValueError):
    """A sensor message or a call argument is malformed (scan lengths, NaN wrench, dt <= 0)."""


class MapError(WalkerError, ValueError):
    """A map_server map (YAML or image) cannot be read."""


class ScenarioError(WalkerError, ValueError):
    """A scenario file is malformed or names something that does not exist."""


class RecordingError(WalkerError, ValueError):
    """A demonstration recording is unreadable or unusable for identification."""


class IdentificationError(WalkerError, ValueError):
    """A fit is impossible or meaningless (rank-deficient design, non-positive damping)."""


class HardwareError(WalkerError, RuntimeError):
    """A device failed, timed out or sent data that cannot be trusted."""


class SimulationError(WalkerError, RuntimeError):
    """The physics simulation failed at run time."""
