"""PyBullet physics harness for the rollator (SPEC 10-11); the only package that imports pybullet.

Modules: `engine` (client and fixed-step clock), `world` (floor, walls, friction patches from an
occupancy map), `rollator` (robot, drive, ground truth), `sensors` (handle F/T, odometry, lidar),
`rollator_params` (every physical parameter and the closed-form passive dynamics) and
`rollator_urdf` (the URDF generated from them).
"""

import os as _os
import sys as _sys


def _import_pybullet_quietly() -> None:
    """Import pybullet with its C-level start-up banner sent to stderr, not stdout.

    PyBullet prints "pybullet build time: ..." with printf when it loads; `--json` promises
    exactly one JSON object on stdout, so the banner must not land there.
    """
    if "pybullet" in _sys.modules:
        return
    _sys.stdout.flush()
    saved = _os.dup(1)
    try:
        _os.dup2(2, 1)
        import pybullet  # noqa: F401
    finally:
        _os.dup2(saved, 1)
        _os.close(saved)


_import_pybullet_quietly()
