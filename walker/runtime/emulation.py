"""The emulated robot behind `worlds/robots/emulated.yaml`, for `walker run --emulate` (SPEC 11).

The protocol emulators are part of the package (`walker.hardware.emulators`), so this works
from an installed wheel as from a source checkout. The ones used here need only the standard
library and numpy (the drivers talking to them need pyserial, the `hardware` extra).

`EmulatedRobot` starts what `emulated.yaml` expects, in this process:

- two SensONE gen0 emulators on ptys (left, right handle): `WALKER_FT_LEFT_PORT`,
  `WALKER_FT_RIGHT_PORT`;
- a SCIP 2.0 (Hokuyo UST-20LX) server on 127.0.0.1: `WALKER_LIDAR_HOST`, `WALKER_LIDAR_PORT`;
  it scans a 14 m x 8 m rectangular room around the robot (it does not move with the robot);
- a RoboClaw on a pty: `WALKER_DRIVE_PORT`; it integrates the wheel speeds into the encoders
  and has the serial-timeout watchdog.

`environment()` gives the variables for `walker.runtime.profile.load_profile(env=...)`.
`start_user()` runs a scripted user (grip, push, let go, in a 6 s cycle) on the handle
emulators, so that a run without hardware moves the emulated wheels.
"""

from __future__ import annotations

import math
import threading
from typing import Any

from walker.hardware.emulators import roboclaw, scip, sensone

ROOM_M = {"x_min": -2.0, "x_max": 12.0, "y_min": -4.0, "y_max": 4.0}
"""The emulated lidar's room, lidar frame, m: open enough ahead for the Normal state."""


class EmulatedRobot:
    """The emulators of `emulated.yaml`, running in this process (module docstring).

    Args:
        lifetime_s: the emulators stop themselves after this, s (their own safety bound).
    """

    def __init__(self, *, lifetime_s: float = 24 * 3600.0) -> None:
        self.left_ft: Any = sensone.SensONEEmulator(max_lifetime_s=lifetime_s)
        self.right_ft: Any = sensone.SensONEEmulator(max_lifetime_s=lifetime_s)
        self.lidar: Any = scip.ScipEmulator(lambda t: scip.synthetic_room(t, **ROOM_M),
                                            max_lifetime_s=lifetime_s)
        self.drive: Any = roboclaw.RoboClawEmulator(max_lifetime_s=lifetime_s)
        self._user: threading.Thread | None = None
        self._stop_user = threading.Event()

    def start(self) -> EmulatedRobot:
        for emulator in (self.left_ft, self.right_ft, self.lidar, self.drive):
            emulator.start()
        return self

    def stop(self) -> None:
        self._stop_user.set()
        if self._user is not None:
            self._user.join(timeout=1.0)
        for emulator in (self.drive, self.lidar, self.left_ft, self.right_ft):
            emulator.stop()

    def __enter__(self) -> EmulatedRobot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def environment(self) -> dict[str, str]:
        """The variables `emulated.yaml` reads."""
        return {
            "WALKER_FT_LEFT_PORT": self.left_ft.port,
            "WALKER_FT_RIGHT_PORT": self.right_ft.port,
            "WALKER_LIDAR_HOST": str(self.lidar.host),
            "WALKER_LIDAR_PORT": str(self.lidar.port),
            "WALKER_DRIVE_PORT": self.drive.port,
        }

    def set_hands(self, grip_n: float, push_left_n: float, push_right_n: float) -> None:
        """Raw sensor readings of a user (emulated.yaml: grip on fy, push on fz), N."""
        self.left_ft.set_wrench((0.0, grip_n, push_left_n))
        self.right_ft.set_wrench((0.0, grip_n, push_right_n))

    def start_user(self) -> None:
        """Start the scripted user: in each 6 s cycle, hands off until 0.3 s, grip (8 N),
        from 0.8 s push 15 N per handle with a slow left/right torque, from 4 s no push,
        from 5 s hands off. The grip comes before the push so that the controller's online
        grip bias (SPEC 2) captures the grip alone."""
        if self._user is not None:
            return
        self._user = threading.Thread(target=self._script, name="emulated-user", daemon=True)
        self._user.start()

    def _script(self) -> None:
        t = 0.0
        while not self._stop_user.wait(0.01):
            t += 0.01
            phase = t % 6.0
            grip = 8.0 if 0.3 <= phase < 5.0 else 0.0
            push = 15.0 if 0.8 <= phase < 4.0 else 0.0
            turn = 8.0 * math.sin(2 * math.pi * t / 6.0) if push else 0.0
            self.set_hands(grip, push - turn, push + turn)
