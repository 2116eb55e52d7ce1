"""Rear-wheel drive through a RoboClaw in packet serial mode: our own codec over pyserial (SPEC 11).

Packet serial (Basicmicro "RoboClaw Series User Manual", "Packet Serial"; the same framing as
Basicmicro's own Python library `basicmicro`):

- A write command is `address (0x80..0x87), command, data..., CRC16` and is acknowledged with
  the single byte 0xFF.
- A read command is only `address, command`: no CRC. The controller answers at once with its
  data and a CRC16 computed over the request's address and command followed by the answer's
  data. Bytes after the command byte are the start of the next packet for every unit on the
  line, so a read must not carry a CRC (SPEC 11.1, resolution 1).

Multi-byte values are big-endian; the CRC is CRC-16/CCITT as the manual computes it (poly
0x1021, init 0, no reflection: the XMODEM variant). The RoboClaw ignores a write with a bad
CRC (no answer), so a missing or corrupted answer is retried.

Commands used:

    37  mixed speed: M1 then M2 signed speeds, int32 each, quadrature pulses per second (qpps)
    35 / 36  speed of M1 / M2 alone (emulator and `set_speed` only)
    78  read encoder counters: M1 and M2 counts, uint32 each (wrapping)
    90  read status: uint32, error flags in the low 16 bits, warning flags in the high 16 bits
    14  set serial timeout: uint8 in 0.1 s; with no valid packet for that long the motors stop

Status (command 90): the error bits are the manual's table plus the two main-battery errors
that Basicmicro's library defines and the manual's table leaves out (0x4000 main battery low,
0x8000 main battery high, latched with hysteresis), so every bit of the low half is an error.
Firmware that answers command 90 with a 16-bit status (an older layout, other bit
meanings) is detected and refused with a message that says so.

Which motor channel drives which wheel, the direction of each and the encoder counts per wheel
revolution are configuration.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any, Literal

from walker.errors import ConfigError, HardwareError
from walker.hardware._deps import device_library
from walker.hardware.interfaces import EncoderReading
from walker.hardware.odometry import EncoderUnwrapper

ACK = 0xFF
CMD_SET_SERIAL_TIMEOUT = 14
CMD_READ_ENCODER_M1 = 16
CMD_READ_ENCODER_M2 = 17
CMD_SPEED_M1 = 35
CMD_SPEED_M2 = 36
CMD_MIXED_SPEED = 37
CMD_READ_ENCODERS = 78
CMD_READ_STATUS = 90

# Status bits of command 90 (current firmware, 32-bit). Errors (low half) stop the motors on the
# controller itself; walker reports them as a fault and stops too. Names after the manual's
# table; 0x4000 and 0x8000 after Basicmicro's library (ERROR_MBATLOW, ERROR_MBATHIGH_HYST).
STATUS_ERRORS = {
    0x0001: "emergency stop",
    0x0002: "temperature error",
    0x0004: "temperature 2 error",
    0x0008: "main battery voltage high",
    0x0010: "logic battery voltage high",
    0x0020: "logic battery voltage low",
    0x0040: "M1 driver fault",
    0x0080: "M2 driver fault",
    0x0100: "M1 speed error limit",
    0x0200: "M2 speed error limit",
    0x0400: "M1 position error limit",
    0x0800: "M2 position error limit",
    0x1000: "M1 current error",
    0x2000: "M2 current error",
    0x4000: "main battery voltage low",
    0x8000: "main battery voltage high (latched)",
}
# Warnings (high half): the manual's names, then Basicmicro's library for the bits the manual's
# table does not list.
STATUS_WARNINGS = {
    0x00010000: "M1 over-current",
    0x00020000: "M2 over-current",
    0x00040000: "main battery voltage high",
    0x00080000: "main battery voltage low",
    0x00100000: "temperature",
    0x00200000: "temperature 2",
    0x00400000: "S4 signal triggered",
    0x00800000: "S5 signal triggered",
    0x01000000: "speed error limit",
    0x02000000: "position error limit",
    0x04000000: "M1 position",
    0x08000000: "M2 position",
    0x10000000: "CAN",
    0x20000000: "boot",
    0x40000000: "M1 over-regeneration",
    0x80000000: "M2 over-regeneration",
}
STATUS_BYTES = 4


def crc16_ccitt(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/CCITT as the RoboClaw manual computes it (XMODEM: check b"123456789" = 0x31C3)."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def encode_packet(address: int, command: int, data: bytes = b"") -> bytes:
    """A complete host-to-RoboClaw write packet with its CRC."""
    body = bytes([address, command]) + data
    return body + struct.pack(">H", crc16_ccitt(body))


def encode_read(address: int, command: int) -> bytes:
    """A read request: address and command only (the manual's `Send: [Address, Cmd]`)."""
    return bytes([address, command])


def describe_status(status: int) -> str | None:
    """Text of the error bits (low half) of a command-90 status word, or None when none is set."""
    errors = [text for bit, text in STATUS_ERRORS.items() if status & bit]
    return ", ".join(errors) if errors else None


def describe_warnings(status: int) -> str | None:
    """Text of the warning bits (high half) of a command-90 status word, or None."""
    warnings = [text for bit, text in STATUS_WARNINGS.items() if status & bit]
    return ", ".join(warnings) if warnings else None


@dataclass(frozen=True)
class RoboClawSettings:
    """Wiring and link settings.

    Attributes:
        counts_per_rev: encoder counts per wheel revolution (quadrature, gearing included).
        address: packet serial address, 0x80..0x87.
        baudrate: serial rate set on the RoboClaw, baud.
        left_channel: motor channel of the left wheel ("M1" or "M2"; the right is the other).
        left_direction, right_direction: +1 or -1 so that positive rolls the robot forward.
        reply_timeout_s: wait for each answer, s.
        retries: extra attempts after a missing or corrupted answer.
    """

    counts_per_rev: float
    address: int = 0x80
    baudrate: int = 38400
    left_channel: Literal["M1", "M2"] = "M1"
    left_direction: int = 1
    right_direction: int = 1
    reply_timeout_s: float = 0.05
    retries: int = 2

    def __post_init__(self) -> None:
        if not self.counts_per_rev > 0:
            raise ConfigError(f"roboclaw.counts_per_rev must be > 0, got {self.counts_per_rev!r}")
        if not 0x80 <= self.address <= 0x87:
            raise ConfigError(f"roboclaw.address must be 0x80..0x87, got {self.address!r}")
        if self.left_channel not in ("M1", "M2"):
            raise ConfigError(f"roboclaw.left_channel must be M1 or M2, got {self.left_channel!r}")
        for name in ("left_direction", "right_direction"):
            if getattr(self, name) not in (1, -1):
                raise ConfigError(f"roboclaw.{name} must be 1 or -1, got {getattr(self, name)!r}")
        if not (isinstance(self.retries, int) and self.retries >= 0):
            raise ConfigError(f"roboclaw.retries must be an integer >= 0, got {self.retries!r}")
        if not self.reply_timeout_s > 0:
            raise ConfigError(f"roboclaw.reply_timeout_s must be > 0, got {self.reply_timeout_s}")


class RoboClawDrive:
    """Both rear wheels on one RoboClaw (a `WheelDrive`).

    Args:
        port: serial device ("/dev/ttyACM0") or a pyserial URL.
        settings: wiring and link settings.

    Attributes:
        crc_errors: answers rejected for a bad CRC.
        timeouts: answers that did not come.
    """

    def __init__(self, port: str, settings: RoboClawSettings) -> None:
        self.port = port
        self.settings = settings
        self._serial: Any = None
        self._lock = threading.Lock()
        self._enabled = False
        self._unwrap = (EncoderUnwrapper(32), EncoderUnwrapper(32))
        self._link_error: str | None = None
        self.crc_errors = 0
        self.timeouts = 0

    @property
    def _where(self) -> str:
        return f"RoboClaw at {self.port} (address 0x{self.settings.address:02X})"

    # ---- lifecycle -------------------------------------------------------------------------
    def open(self) -> None:
        """Open the port and check that the controller answers (reads its status).

        Raises:
            HardwareError: the port cannot be opened or the controller does not answer.
        """
        if self._serial is not None:
            return
        serial = device_library("serial", "pyserial", "RoboClaw wheel drive")
        try:
            self._serial = serial.serial_for_url(self.port, baudrate=self.settings.baudrate,
                                                 timeout=self.settings.reply_timeout_s)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise HardwareError(f"{self._where}: cannot open the serial port: {exc}") from None
        try:
            self.read_status()
        except HardwareError:
            self.close()
            raise

    def close(self) -> None:
        """Stop both motors (best effort) and close the port."""
        if self._serial is None:
            return
        try:
            self._write_command(CMD_MIXED_SPEED, struct.pack(">ii", 0, 0))
        except HardwareError:
            pass
        self._enabled = False
        try:
            self._serial.close()
        finally:
            self._serial = None

    def __enter__(self) -> RoboClawDrive:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- WheelDrive ------------------------------------------------------------------------
    def enable(self) -> None:
        """Accept commands from now on (the RoboClaw has no power stage enable); speed 0."""
        self._write_command(CMD_MIXED_SPEED, struct.pack(">ii", 0, 0))
        self._enabled = True

    def disable(self) -> None:
        """Command speed 0 and refuse further commands until `enable()`."""
        self._enabled = False
        if self._serial is not None:
            self._write_command(CMD_MIXED_SPEED, struct.pack(">ii", 0, 0))

    def command_wheels(self, left_radps: float, right_radps: float) -> None:
        """Both wheel speeds (rad/s, positive forward) in one mixed-speed packet (37).

        Raises:
            HardwareError: not enabled, or no acknowledgement after the retries.
        """
        if not self._enabled:
            raise HardwareError(f"{self._where}: command before enable()")
        if not (math.isfinite(left_radps) and math.isfinite(right_radps)):
            raise HardwareError(f"{self._where}: non-finite wheel command "
                                f"({left_radps}, {right_radps})")
        s = self.settings
        per_rad = s.counts_per_rev / (2.0 * math.pi)
        left = _clamp_i32(round(left_radps * s.left_direction * per_rad))
        right = _clamp_i32(round(right_radps * s.right_direction * per_rad))
        m1, m2 = (left, right) if s.left_channel == "M1" else (right, left)
        self._write_command(CMD_MIXED_SPEED, struct.pack(">ii", m1, m2))

    def set_speed(self, channel: Literal["M1", "M2"], qpps: int) -> None:
        """One channel's speed in raw qpps (commands 35/36), for bring-up and tests."""
        if not self._enabled:
            raise HardwareError(f"{self._where}: command before enable()")
        command = CMD_SPEED_M1 if channel == "M1" else CMD_SPEED_M2
        self._write_command(command, struct.pack(">i", _clamp_i32(qpps)))

    def read_encoders(self) -> EncoderReading:
        """Both wheel angles (rad, continuous) from command 78, stamped at the answer.

        Raises:
            HardwareError: no valid answer after the retries.
        """
        data = self._read_command(CMD_READ_ENCODERS, 8)
        stamp = time.monotonic()
        m1, m2 = struct.unpack(">II", data)
        s = self.settings
        c1, c2 = self._unwrap[0].update(m1), self._unwrap[1].update(m2)
        left_count, right_count = (c1, c2) if s.left_channel == "M1" else (c2, c1)
        per_count = 2.0 * math.pi / s.counts_per_rev
        return EncoderReading(left_rad=left_count * s.left_direction * per_count,
                              right_rad=right_count * s.right_direction * per_count,
                              stamp_s=stamp)

    def read_status(self) -> int:
        """The raw 32-bit status word (command 90): errors low, warnings high.

        Raises:
            HardwareError: no valid answer, or a 16-bit status from older firmware.
        """
        return int(struct.unpack(">I", self._read_command(CMD_READ_STATUS, STATUS_BYTES))[0])

    def fault(self) -> str | None:
        """Error flags of the controller (command 90) or a lost link, or None.

        Asks the controller, so it takes one serial round trip (about 2 ms at 38400 baud).
        """
        if self._serial is None:
            return f"{self._where}: not open"
        try:
            text = describe_status(self.read_status())
        except HardwareError as exc:
            return str(exc)
        return f"{self._where}: {text}" if text else None

    def warnings(self) -> str | None:
        """Warning flags of the controller (command 90, high half), or None; they do not stop."""
        text = describe_warnings(self.read_status())
        return f"{self._where}: warning: {text}" if text else None

    def set_watchdog(self, timeout_s: float) -> None:
        """Serial timeout (command 14): motors stop when no valid packet comes for `timeout_s`.

        Rounded up to 0.1 s steps, at most 25.5 s; 0 disables.
        """
        if not (timeout_s >= 0 and math.isfinite(timeout_s)):
            raise HardwareError(f"{self._where}: watchdog timeout must be >= 0 s, got {timeout_s}")
        tenths = min(255, math.ceil(round(timeout_s * 10.0, 6)))
        self._write_command(CMD_SET_SERIAL_TIMEOUT, bytes([tenths]))

    # ---- transactions ----------------------------------------------------------------------
    def _exchange(self, packet: bytes, answer_len: int, crc: bool) -> bytes:
        """Send a packet and return a complete, CRC-checked answer, retrying lost ones."""
        ser = self._serial
        if ser is None:
            raise HardwareError(f"{self._where}: not open")
        command = packet[1]
        tries = self.settings.retries + 1
        problem = "no answer"
        with self._lock:
            for _ in range(tries):
                try:
                    ser.reset_input_buffer()  # a late answer to a previous try must not count
                    ser.write(packet)
                    answer = self._read_exact(ser, answer_len)
                except Exception as exc:  # noqa: BLE001 - pyserial raises several types
                    raise HardwareError(f"{self._where}: serial link lost: {exc}") from None
                if len(answer) < answer_len:
                    if crc:
                        self._refuse_short_answer(packet[:2], answer, answer_len - 2)
                    self.timeouts += 1
                    problem = "no answer"
                    continue
                if not crc:
                    return answer
                body, received = answer[:-2], struct.unpack(">H", answer[-2:])[0]
                if crc16_ccitt(packet[:2] + body) == received:
                    return body
                self.crc_errors += 1
                problem = "answers with a bad CRC"
        raise HardwareError(f"{self._where}: {problem} to command {command} after {tries} "
                            "tries; check the baud rate, packet serial mode and address")

    def _refuse_short_answer(self, head: bytes, answer: bytes, expected: int) -> None:
        """Raise if a too-short answer is a complete, CRC-valid answer of another length.

        That is firmware speaking another layout (command 90 with the 16-bit status of older
        firmware), not a lost byte: retrying cannot help, and the bits would mean other things.
        """
        if len(answer) < 3 or crc16_ccitt(head + answer[:-2]) != \
                struct.unpack(">H", answer[-2:])[0]:
            return
        got = len(answer) - 2
        if head[1] == CMD_READ_STATUS:
            raise HardwareError(
                f"{self._where}: answers command 90 (read status) with a {got}-byte status "
                f"instead of {expected} bytes: older firmware with another status layout; "
                "update the RoboClaw firmware (Basicmicro Motion Studio)")
        raise HardwareError(f"{self._where}: answers command {head[1]} with {got} data bytes "
                            f"instead of {expected}; check the firmware version")

    def _read_exact(self, ser: Any, n: int) -> bytes:
        """Up to `n` bytes: fewer when the reply timeout passes first."""
        deadline = time.monotonic() + self.settings.reply_timeout_s
        buf = bytearray()
        while len(buf) < n and time.monotonic() <= deadline:
            buf.extend(ser.read(n - len(buf)))
        return bytes(buf)

    def _write_command(self, command: int, data: bytes) -> None:
        packet = encode_packet(self.settings.address, command, data)
        answer = self._exchange(packet, 1, crc=False)
        if answer[0] != ACK:
            raise HardwareError(f"{self._where}: command {command} answered 0x{answer[0]:02X} "
                                "instead of the 0xFF acknowledgement")

    def _read_command(self, command: int, n: int) -> bytes:
        packet = encode_read(self.settings.address, command)
        return self._exchange(packet, n + 2, crc=True)


def _clamp_i32(value: int) -> int:
    return max(-(1 << 31), min((1 << 31) - 1, value))
