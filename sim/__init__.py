"""PyBullet physics harness for the rollator (SPEC 10-11); the only package that imports pybullet.

Modules: `engine` (client and fixed-step clock), `world` (floor, walls, friction patches from an
occupancy map), `rollator` (robot, drive, ground truth), `sensors` (handle F/T, odometry, lidar),
`rollator_params` (every physical parameter and the closed-form passive dynamics) and
`rollator_urdf` (the URDF generated from them).
"""

import os as _os
import sys as _sys


def _import_pybullet_quietly() -> None:
    """Import pybullet without its start-up banner.

    PyBullet writes "pybullet build time: ..." from C when it loads; `--json` promises exactly
    one JSON object on stdout and errors are one line on stderr, so the banner goes nowhere.
    """
    if "pybullet" in _sys.modules:
        return
    _sys.stdout.flush()
    _sys.stderr.flush()
    saved = (_os.dup(1), _os.dup(2))
    devnull = _os.open(_os.devnull, _os.O_WRONLY)
    try:
        _os.dup2(devnull, 1)
        _os.dup2(devnull, 2)
        import pybullet  # noqa: F401
    finally:
        _os.dup2(saved[0], 1)
        _os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            _os.close(fd)


_import_pybullet_quietly()
