"""What the control loop needs from each i-Walk device (SPEC 1 data flow, SPEC 11 hardware).

Three small `typing.Protocol`s, one per device kind, so the 100 Hz loop, the simulator and the
tests can swap a real driver for an emulated or simulated one:

- `ForceTorqueSensor`: a handle F/T sensor (Bota SensONE, 100 Hz).
- `Lidar`: a planar scanner (Hokuyo UST-20LX, 40 Hz).
- `WheelDrive`: the two rear-wheel servo drives with encoders.

Conventions shared by every driver:

- Reads never block: a background reader keeps only the newest sample; `None` means "nothing
  received yet". The age of a sample is the loop's business: compare its stamp with
  `time.monotonic()`.
- Every stamp is `time.monotonic()` seconds on the host, taken when the sample was received
  (or, for the lidar, reconstructed from the device clock, see `walker.hardware.hokuyo`).
- A lost or faulted device raises `walker.errors.HardwareError` with a message a person can act
  on; a driver never returns made-up values.
- Wheel quantities are per wheel, in rad and rad/s, positive when the wheel rolls the robot
  forward (mounting signs are the driver's configuration).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from walker.core.messages import LaserScan, Wrench


@dataclass(frozen=True)
class SensorCounters:
    """Health counters of a streaming sensor since `open()`.

    Attributes:
        frames_ok: frames that passed every check and were kept.
        bad_frames: frames rejected by a checksum (CRC, SCIP line sum) or a status flag.
        dropped_frames: frames the device produced that never arrived intact (gaps in the
            device's own timestamps; a corrupted frame leaves a gap too).
        bytes_discarded: bytes skipped while resynchronising on the stream.
        reconnects: times the driver reopened the link after a loss or a stall.
    """

    frames_ok: int = 0
    bad_frames: int = 0
    dropped_frames: int = 0
    bytes_discarded: int = 0
    reconnects: int = 0


@dataclass(frozen=True)
class EncoderReading:
    """Wheel positions at one instant.

    Attributes:
        left_rad: left wheel angle, rad, continuous (counter wrap already removed).
        right_rad: right wheel angle, rad, continuous.
        stamp_s: host `time.monotonic()` time of the reading, s.
    """

    left_rad: float
    right_rad: float
    stamp_s: float


@runtime_checkable
class ForceTorqueSensor(Protocol):
    """A 6-axis force/torque sensor streaming wrenches."""

    def open(self) -> None:
        """Open the link, configure the device and start receiving. Raises HardwareError."""

    def close(self) -> None:
        """Stop receiving and release the link; safe to call twice."""

    def read_latest(self) -> Wrench | None:
        """Newest valid wrench (sensor frame, N and N·m), stamped on receipt; never blocks.

        Returns None until the first valid frame. Raises HardwareError if the link is lost.
        """

    def counters(self) -> SensorCounters:
        """Frame counters since `open()`."""


@runtime_checkable
class SupportsTare(Protocol):
    """A sensor that can zero its offsets (optional for `ForceTorqueSensor`s)."""

    def tare(self) -> None:
        """Zero the current reading (hands off the handle!). Raises HardwareError."""


@runtime_checkable
class Lidar(Protocol):
    """A planar laser scanner."""

    def open(self) -> None:
        """Connect, read the geometry, sync clocks and start scanning. Raises HardwareError."""

    def close(self) -> None:
        """Stop scanning and disconnect; safe to call twice."""

    def latest_scan(self) -> LaserScan | None:
        """Newest complete scan (metres, lidar frame), never blocks; None before the first."""

    def counters(self) -> SensorCounters:
        """Scan counters since `open()`."""


@runtime_checkable
class WheelDrive(Protocol):
    """The pair of rear-wheel drives (left and right) with encoders."""

    def open(self) -> None:
        """Connect and configure the drives (motors stay disabled). Raises HardwareError."""

    def close(self) -> None:
        """Stop and disable the motors, then disconnect; safe to call twice."""

    def enable(self) -> None:
        """Power the motors with zero speed. Raises HardwareError if a drive refuses."""

    def disable(self) -> None:
        """Command zero speed and remove motor power."""

    def command_wheels(self, left_radps: float, right_radps: float) -> None:
        """Set wheel speed targets, rad/s (positive rolls the robot forward).

        Each call also feeds the device-side watchdog (`set_watchdog`). Raises HardwareError
        when the drives are not enabled, faulted or unreachable.
        """

    def read_encoders(self) -> EncoderReading:
        """Latest wheel positions. Raises HardwareError if no reading is available."""

    def fault(self) -> str | None:
        """A description of the active fault (drive error, lost heartbeat, lost link), or None."""

    def set_watchdog(self, timeout_s: float) -> None:
        """Make the drives stop on their own when commands stop for `timeout_s` seconds.

        0 disables the watchdog. The device rounds to its own resolution.
        """
