"""Bota SensONE handle F/T sensor: pure-Python reader of the gen0 binary serial stream (SPEC 2, 11).

Wire format (gen0 "binary" data format, little-endian, 460800 baud 8N1 by default), 37 bytes:

    offset size  field
    0      1     header 0xAA
    1      2     status, uint16: bit0 app took too long (samples skipped), bit1 overrange,
                 bit2 invalid measurements, bit3 raw (uncalibrated) measurements
    3      24    Fx Fy Fz (N), Mx My Mz (N·m), 6 x float32
    27     4     timestamp, uint32, µs on the sensor clock (wraps after 2**32 µs = 71.6 min)
    31     4     temperature, float32, °C
    35     2     CRC-16/X-25 (poly 0x1021 reflected, init 0xFFFF, xorout 0xFFFF) of bytes 1..34,
                 little-endian

Sources: Bota Systems' `bota_serial_example.py` (their python_interface examples: header,
`read(34)` payload, `struct` offsets 0/2..22/26/30 and the X-25 CRC configuration), the status
bit field `DataStatus` of Bota's serial C++ driver, and a check against the vendor's own
`bota-driver` 1.1.16 reading our emulator's frames (tests/hardware).

Start-up (SPEC 11.1, resolution 3): the sensor reboots when its port is opened and ignores
commands until it has booted, which it announces with a line `App Init` (Bota's serial example
waits for it; the vendor driver waits 3 s before `C`). `open()` therefore sends `C` and resends
it every `command_retry_s` (at once when `App Init` arrives) until it is acknowledged, for up to
`boot_timeout_s` (3 s by default). A sensor that did not reboot answers the first `C`.

Configuration subset (ASCII, each command acknowledged with `r,0,<letter>,0`, `r,1,...` is a
refusal): `C` enter config mode (streaming stops); `c,<temp_comp>,<calibration>,<format>,<baud>`
communication setup (format 0 = binary, baud code 4 = 460800); `f,<sinc>,<chop>,<fast>,
<fir_disable>` filter setup (the sample period is sinc x 19.53125 µs: 512 gives the i-Walk's
100 Hz); `R` run (streaming resumes). We send each command LF-terminated, as the vendor C++
driver does. Tare is done on the host (see `SensONEReader.tare`); the controller's own bias
estimator (SPEC 2) works on top of it.

Resynchronisation: the parser looks for 0xAA, checks the CRC of the 37 bytes starting there,
and on a mismatch drops that one byte and searches again, so garbage, a lost byte or a corrupted
frame costs at most the frames it overlaps. Dropped frames are counted from gaps in the sensor
timestamp.
"""

from __future__ import annotations

import struct
import threading
import time
from dataclasses import dataclass
from typing import Any

from walker.core.messages import Wrench
from walker.errors import ConfigError, HardwareError
from walker.hardware._deps import device_library
from walker.hardware.interfaces import SensorCounters

FRAME_HEADER = 0xAA
FRAME_LEN = 37
PAYLOAD_LEN = 34
SINC_TICK_S = 19.53125e-6
BOOT_DONE = b"App Init"  # the sensor's last boot message (Bota's serial example waits for it)

STATUS_APP_TOO_SLOW = 0x1
STATUS_OVERRANGE = 0x2
STATUS_INVALID = 0x4
STATUS_RAW = 0x8
_STATUS_UNUSABLE = STATUS_OVERRANGE | STATUS_INVALID | STATUS_RAW

_PAYLOAD = struct.Struct("<H6fIf")
_CRC = struct.Struct("<H")


def _x25_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_X25 = _x25_table()


def crc16_x25(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/X-25 of `data` (check value of b"123456789" is 0x906E)."""
    crc = 0xFFFF
    table = _X25
    for byte in data:
        crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]
    return crc ^ 0xFFFF


@dataclass(frozen=True)
class Gen0Frame:
    """One decoded gen0 frame.

    Attributes:
        status: the raw status word (see the STATUS_* bits).
        force_n: (Fx, Fy, Fz), N, sensor frame.
        torque_nm: (Mx, My, Mz), N·m, sensor frame.
        timestamp_us: sensor clock, µs, wrapping at 2**32.
        temperature_c: board temperature, °C.
    """

    status: int
    force_n: tuple[float, float, float]
    torque_nm: tuple[float, float, float]
    timestamp_us: int
    temperature_c: float

    @property
    def usable(self) -> bool:
        """False when the sensor flags the values as overrange, invalid or uncalibrated."""
        return not self.status & _STATUS_UNUSABLE


def decode_gen0_payload(payload: bytes | bytearray | memoryview) -> Gen0Frame:
    """Decode the 34 bytes between the header and the CRC."""
    status, fx, fy, fz, mx, my, mz, stamp, temp = _PAYLOAD.unpack(payload)
    return Gen0Frame(status, (fx, fy, fz), (mx, my, mz), stamp, temp)


def encode_gen0_frame(frame: Gen0Frame) -> bytes:
    """The 37 bytes a sensor sends for `frame` (for tests and tools)."""
    payload = _PAYLOAD.pack(frame.status, *frame.force_n, *frame.torque_nm,
                            frame.timestamp_us & 0xFFFFFFFF, frame.temperature_c)
    return bytes([FRAME_HEADER]) + payload + _CRC.pack(crc16_x25(payload))


class Gen0StreamParser:
    """Incremental gen0 frame parser with resynchronisation; feed it any chunking of the stream.

    Attributes:
        crc_errors: CRC mismatches where a frame was expected (the stream was in sync).
        bytes_discarded: bytes skipped to find the next valid frame.
        frames: valid frames returned so far.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._consumed = 0  # stream offset of self._buf[0]
        self._boundary: int | None = None  # stream offset where the next frame is due
        self.crc_errors = 0
        self.bytes_discarded = 0
        self.frames = 0

    def feed(self, data: bytes | bytearray) -> list[Gen0Frame]:
        """Append received bytes and return the frames they complete, oldest first."""
        buf = self._buf
        buf.extend(data)
        out: list[Gen0Frame] = []
        while True:
            start = buf.find(FRAME_HEADER)
            if start < 0:
                self._drop(len(buf), discarded=True)
                break
            if start:
                self._drop(start, discarded=True)
            if len(buf) < FRAME_LEN:
                break
            payload = memoryview(buf)[1 : 1 + PAYLOAD_LEN]
            expected = buf[35] | (buf[36] << 8)
            ok = crc16_x25(payload) == expected
            if ok:
                out.append(decode_gen0_payload(payload))
            payload.release()
            if ok:
                self._drop(FRAME_LEN, discarded=False)
                self._boundary = self._consumed
                self.frames += 1
                continue
            if self._consumed == self._boundary:
                # A frame was due exactly here: a corrupted frame, not resync noise. Count it
                # once and expect the next one a frame length later.
                self.crc_errors += 1
                self._boundary += FRAME_LEN
            self._drop(1, discarded=True)
        return out

    def _drop(self, n: int, discarded: bool) -> None:
        if n:
            del self._buf[:n]
            self._consumed += n
            if discarded:
                self.bytes_discarded += n


@dataclass(frozen=True)
class SensONESettings:
    """Serial and filter settings of one SensONE (defaults: the i-Walk's 100 Hz setup).

    Attributes:
        baudrate: serial rate, baud.
        configure: send the configuration commands on open; False reads the stream as it is.
        sinc_length: sinc filter length; sample period = sinc_length x 19.53125 µs.
        chop_enable, fast_enable, fir_disable: the filter flags of the `f` command.
        temperature_compensation: the `c` command's temperature compensation flag.
        use_calibration: stream calibrated N / N·m (False streams raw counts, flagged raw).
        baud_code: the `c` command's baud code (0 9600, 1 57600, 2 115200, 3 230400, 4 460800).
        reply_timeout_s: how long to wait for each acknowledgement after the first, s.
        boot_timeout_s: how long `C` is resent until the sensor, booting after the port
            opened, acknowledges it, s (the vendor driver waits 3 s).
        command_retry_s: resend period of `C` while the sensor boots, s.
        read_timeout_s: serial read timeout of the reader thread, s (bounds `close()`).
    """

    baudrate: int = 460800
    configure: bool = True
    sinc_length: int = 512
    chop_enable: bool = False
    fast_enable: bool = False
    fir_disable: bool = True
    temperature_compensation: bool = False
    use_calibration: bool = True
    baud_code: int = 4
    reply_timeout_s: float = 1.0
    boot_timeout_s: float = 3.0
    command_retry_s: float = 0.25
    read_timeout_s: float = 0.02

    def __post_init__(self) -> None:
        if not (isinstance(self.sinc_length, int) and 1 <= self.sinc_length <= 4096):
            raise ConfigError(f"sensone.sinc_length must be an integer in 1..4096, "
                              f"got {self.sinc_length!r}")
        if self.baud_code not in (0, 1, 2, 3, 4):
            raise ConfigError(f"sensone.baud_code must be 0..4, got {self.baud_code!r}")
        for name in ("baudrate", "reply_timeout_s", "boot_timeout_s", "command_retry_s",
                     "read_timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"sensone.{name} must be > 0, got {getattr(self, name)!r}")

    @property
    def sample_period_s(self) -> float:
        """Nominal time between frames, s."""
        return self.sinc_length * SINC_TICK_S


@dataclass(frozen=True)
class StampedFrame:
    """A frame with its host receive time (`time.monotonic()`, s) and arrival number."""

    frame: Gen0Frame
    stamp_s: float
    sequence: int


class SensONEReader:
    """Reads one SensONE over a serial port in a background thread (a `ForceTorqueSensor`).

    Args:
        port: serial device ("/dev/ttyUSB0") or a pyserial URL.
        settings: serial and filter settings.
        name: label for messages ("left handle").

    Example:
        >>> with SensONEReader("/dev/ttyUSB0", name="left handle") as ft:  # doctest: +SKIP
        ...     wrench = ft.read_latest()
    """

    def __init__(self, port: str, settings: SensONESettings | None = None, *,
                 name: str = "SensONE") -> None:
        self.port = port
        self.settings = settings or SensONESettings()
        self.name = name
        self._serial: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._parser = Gen0StreamParser()
        self._latest: StampedFrame | None = None
        self._latest_wrench: Wrench | None = None
        self._offset: tuple[float, ...] = (0.0,) * 6
        self._error: str | None = None
        self._sequence = 0
        self._status_rejects = 0
        self._dropped = 0
        self._last_ts: int | None = None
        self._period_us: float | None = None

    # ---- lifecycle -------------------------------------------------------------------------
    def open(self) -> None:
        """Open the port, configure the sensor (unless `settings.configure` is False), start.

        Raises:
            HardwareError: the port cannot be opened or the sensor does not acknowledge.
        """
        if self._thread is not None:
            return
        serial = device_library("serial", "pyserial", f"{self.name} (Bota SensONE)")
        s = self.settings
        try:
            self._serial = serial.serial_for_url(self.port, baudrate=s.baudrate,
                                                 timeout=s.read_timeout_s)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise HardwareError(f"{self.name}: cannot open serial port {self.port}: {exc}; "
                                "check the cable, the port name and permissions") from None
        leftover = b""
        try:
            if s.configure:
                self._period_us = s.sample_period_s * 1e6
                self._command("C", "C", window_s=s.boot_timeout_s,
                              resend_every_s=s.command_retry_s)
                self._command(f"c,{int(s.temperature_compensation)},{int(s.use_calibration)},"
                              f"0,{s.baud_code}", "c")
                self._command(f"f,{s.sinc_length},{int(s.chop_enable)},{int(s.fast_enable)},"
                              f"{int(s.fir_disable)}", "f")
                leftover = self._command("R", "R")
        except HardwareError:
            self._serial.close()
            self._serial = None
            raise
        self._stop.clear()
        self._parser = Gen0StreamParser()
        if leftover:
            self._handle(self._parser.feed(leftover.lstrip(b"\r\n")), time.monotonic())
        self._thread = threading.Thread(target=self._reader, name=f"sensone-{self.name}",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the reader thread and close the port."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._serial is not None:
            try:
                self._serial.close()
            except Exception:  # noqa: BLE001 - closing a lost port must not mask the real error
                pass
            self._serial = None

    def __enter__(self) -> SensONEReader:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- reading ---------------------------------------------------------------------------
    def read_latest(self) -> Wrench | None:
        """Newest usable wrench, tare applied, stamped on receipt (`time.monotonic()`, s).

        Raises:
            HardwareError: the serial link was lost.
        """
        if self._error is not None:
            raise HardwareError(self._error)
        return self._latest_wrench

    def latest_frame(self) -> StampedFrame | None:
        """Newest frame as received (any status, no tare), with its stamp and sequence number."""
        return self._latest

    def wait_for_frame(self, after_sequence: int = -1, timeout_s: float = 1.0) -> StampedFrame:
        """Block until a frame with a sequence number above `after_sequence` arrives.

        Raises:
            HardwareError: nothing arrived within `timeout_s` s, or the link was lost.
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                if self._error is not None:
                    raise HardwareError(self._error)
                latest = self._latest
                if latest is not None and latest.sequence > after_sequence:
                    return latest
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise HardwareError(f"{self.name}: no frame from {self.port} within "
                                        f"{timeout_s:.2f} s; is the sensor streaming?")
                self._cond.wait(remaining)

    def counters(self) -> SensorCounters:
        """Frame counters since `open()` (`bad_frames` = CRC errors + unusable status)."""
        p = self._parser
        return SensorCounters(frames_ok=p.frames - self._status_rejects,
                              bad_frames=p.crc_errors + self._status_rejects,
                              dropped_frames=self._dropped, bytes_discarded=p.bytes_discarded)

    def tare(self, n_frames: int = 50, timeout_s: float = 2.0) -> None:
        """Average the next `n_frames` usable frames and subtract that offset from now on.

        Hands must be off the handle. Blocks about n_frames x the sample period.

        Raises:
            HardwareError: not enough usable frames within `timeout_s` s.
        """
        sums = [0.0] * 6
        got = 0
        seq = self._latest.sequence if self._latest else -1
        deadline = time.monotonic() + timeout_s
        while got < n_frames:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise HardwareError(f"{self.name}: tare got {got} of {n_frames} usable frames "
                                    f"in {timeout_s:.1f} s")
            sf = self.wait_for_frame(seq, remaining)
            seq = sf.sequence
            if not sf.frame.usable:
                continue
            for i, v in enumerate((*sf.frame.force_n, *sf.frame.torque_nm)):
                sums[i] += v
            got += 1
        with self._cond:
            self._offset = tuple(v / n_frames for v in sums)

    def clear_tare(self) -> None:
        """Forget the tare offset."""
        with self._cond:
            self._offset = (0.0,) * 6

    # ---- internals -------------------------------------------------------------------------
    def _command(self, command: str, letter: str, *, window_s: float | None = None,
                 resend_every_s: float | None = None) -> bytes:
        """Send one ASCII command, wait for its acknowledgement, return bytes that followed it.

        Args:
            command, letter: the command line and the letter its acknowledgement names.
            window_s: wait for the acknowledgement this long (default `reply_timeout_s`), s.
            resend_every_s: resend this often, and as soon as the sensor prints `App Init`
                (it ignored what came while it booted); None sends once.
        """
        ser = self._serial
        ok, refused = f"r,0,{letter},0".encode(), f"r,1,{letter}".encode()
        window = self.settings.reply_timeout_s if window_s is None else window_s
        sent, booted = 0, False
        try:
            seen = bytearray()
            deadline = time.monotonic() + window
            next_send = time.monotonic()
            while time.monotonic() < deadline:
                if time.monotonic() >= next_send and (sent == 0 or resend_every_s):
                    ser.write(command.encode("ascii") + b"\n")
                    ser.flush()
                    sent += 1
                    next_send = time.monotonic() + (resend_every_s or window)
                seen.extend(ser.read(max(1, ser.in_waiting)))
                at = seen.find(ok)
                if at >= 0:
                    return bytes(seen[at + len(ok):])
                if refused in seen:
                    raise HardwareError(f"{self.name} on {self.port} refused the configuration "
                                        f"command {command!r}")
                at = seen.find(BOOT_DONE)
                if at >= 0:  # booted just now: what it ignored so far must be sent again
                    booted = True
                    del seen[: at + len(BOOT_DONE)]
                    next_send = time.monotonic()
                if len(seen) > 8192:  # a streaming sensor before 'C': keep only the tail
                    del seen[:-64]
        except HardwareError:
            raise
        except Exception as exc:  # noqa: BLE001 - pyserial raises several unrelated types
            raise HardwareError(f"{self.name}: serial error on {self.port} while sending "
                                f"{command!r}: {exc}") from None
        boot = "" if resend_every_s is None else \
            f" (sent {sent} times; {'App Init seen' if booted else 'no App Init seen'})"
        raise HardwareError(f"{self.name} on {self.port} did not acknowledge {command!r} within "
                            f"{window:.1f} s{boot}; check that it is a gen0 SensONE, powered, "
                            f"and at {self.settings.baudrate} baud")

    def _reader(self) -> None:
        ser = self._serial
        while not self._stop.is_set():
            try:
                data = ser.read(max(1, ser.in_waiting))
            except Exception as exc:  # noqa: BLE001 - pyserial raises several unrelated types
                with self._cond:
                    self._error = f"{self.name}: serial link {self.port} lost: {exc}"
                    self._cond.notify_all()
                return
            if data:
                self._handle(self._parser.feed(data), time.monotonic())

    def _handle(self, frames: list[Gen0Frame], stamp: float) -> None:
        if not frames:
            return
        with self._cond:
            for frame in frames:
                self._count_gap(frame.timestamp_us)
                self._sequence += 1
                self._latest = StampedFrame(frame, stamp, self._sequence)
                if not frame.usable:
                    self._status_rejects += 1
                    continue
                o = self._offset
                f, t = frame.force_n, frame.torque_nm
                self._latest_wrench = Wrench(
                    stamp_s=stamp,
                    force_n=(f[0] - o[0], f[1] - o[1], f[2] - o[2]),
                    torque_nm=(t[0] - o[3], t[1] - o[4], t[2] - o[5]),
                )
            self._cond.notify_all()

    def _count_gap(self, ts: int) -> None:
        last, self._last_ts = self._last_ts, ts
        if last is None:
            return
        delta = (ts - last) % (1 << 32)
        if delta == 0:
            return
        if self._period_us is None or delta < 0.5 * self._period_us:
            # Not configured by us: learn the period as the shortest spacing seen.
            self._period_us = float(delta) if self._period_us is None else min(
                self._period_us, float(delta))
            return
        missing = round(delta / self._period_us) - 1
        if missing > 0:
            self._dropped += missing

