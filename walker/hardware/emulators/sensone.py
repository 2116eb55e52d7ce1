"""Bota SensONE gen0 serial emulator on a pty (SPEC 11).

Speaks the gen0 binary stream (37-byte frames: 0xAA, uint16 status, 6 x float32 wrench,
uint32 timestamp in µs, float32 temperature, CRC-16/X-25 little-endian over the 34 payload
bytes) and the ASCII configuration subset the drivers use: `C` (config mode), `c,<temp>,<cal>,
<fmt>,<baud>`, `f,<sinc>,<chop>,<fast>,<fir>`, `s` (save) and `R` (run), each acknowledged with
`r,0,<cmd>,0`. Commands may come bare (as in the vendor's Python example) or LF-terminated
(as the vendor's C++ driver sends them).

Boot: after power-on (`start()`) or `reboot()` the sensor needs `boot_delay_s` to boot. Until
then it ignores every byte it receives and sends nothing; then it prints its boot messages,
the last of which is the line `App Init` (what Bota's serial example waits for), and streams if
its stored configuration is in run mode. The real sensor reboots when its USB port is opened;
here the test decides when (`reboot()`), and the default boot delay is 0.

The driver opens `emulator.port` (the pty's slave path) like a real `/dev/ttyUSB0`.
"""

from __future__ import annotations

import os
import re
import struct
import threading
import time
import tty

from walker.hardware.emulators._lifecycle import PtyEmulator

FRAME_HEADER = 0xAA
SINC_TICK_S = 19.53125e-6  # one sinc-filter tap: sinc 512 gives the 100 Hz default


def crc16_x25_bitwise(data: bytes) -> int:
    """CRC-16/X-25, bit by bit (independent of the driver's table version)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc ^ 0xFFFF


def encode_frame(status: int, wrench: tuple[float, ...], timestamp_us: int,
                 temperature_c: float, corrupt_crc: bool = False) -> bytes:
    """One gen0 frame as the sensor sends it."""
    payload = struct.pack("<H6fIf", status, *wrench, timestamp_us & 0xFFFFFFFF, temperature_c)
    crc = crc16_x25_bitwise(payload)
    if corrupt_crc:
        crc ^= 0x5A5A
    return bytes([FRAME_HEADER]) + payload + struct.pack("<H", crc)


_CMD_COMM = re.compile(rb"^c,(\d),(\d),(\d),(\d)")
_CMD_FILTER = re.compile(rb"^f,(\d+),(\d),(\d),(\d)")


class SensONEEmulator(PtyEmulator):
    """A SensONE streaming gen0 frames into a pty, with fault injection.

    Args:
        rate_hz: frame rate, Hz (a later `f,<sinc>,...` command overrides it).
        force_n, torque_nm: initial wrench, N and N·m.
        temperature_c: reported temperature, °C.
        start_timestamp_us: first sensor timestamp, µs (wraps at 2**32).
        streaming: start in run mode (a powered sensor streams with its stored config).
        boot_delay_s: time from power-on (or `reboot()`) to `App Init`, s; commands that
            arrive before are ignored (the real sensor takes up to about 3 s).
        max_lifetime_s: the emulator thread stops itself after this, s.

    Attributes:
        commands: commands understood, in order (not those ignored while booting).
        ignored_bytes: bytes received while booting, dropped unread.
    """

    thread_name = "sensone-emulator"

    def __init__(self, *, rate_hz: float = 100.0,
                 force_n: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 temperature_c: float = 25.0, start_timestamp_us: int = 0,
                 streaming: bool = True, boot_delay_s: float = 0.0,
                 max_lifetime_s: float = 30.0) -> None:
        self._period_s = 1.0 / rate_hz
        self._wrench = (*force_n, *torque_nm)
        self._temperature = temperature_c
        self._timestamp_us = start_timestamp_us
        self._running_mode = streaming
        self._stored_streaming = streaming
        self._boot_delay_s = boot_delay_s
        self._boot_until: float | None = None  # set at power-on (the thread's start)
        self._max_lifetime_s = max_lifetime_s
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline: a raw byte pipe like a UART
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        # Fault injection state, consumed by the emulator thread.
        self._bad_crc = 0
        self._garbage: list[bytes] = []
        self._stall_until = 0.0
        self._drop = 0
        self._status = 0
        self.commands: list[str] = []
        self.ignored_bytes = 0
        self.frames_sent = 0
        self.frames_written_at: dict[int, float] = {}  # sensor timestamp -> monotonic write time
        self.record_write_times = False

    # ---- control -------------------------------------------------------------------------

    def set_wrench(self, force_n: tuple[float, float, float],
                   torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        with self._lock:
            self._wrench = (*force_n, *torque_nm)

    def set_status(self, status: int) -> None:
        """Status word of the next frames (bit0 too slow, 1 overrange, 2 invalid, 3 raw)."""
        with self._lock:
            self._status = status

    def inject_bad_crc(self, n: int = 1) -> None:
        with self._lock:
            self._bad_crc += n

    def inject_garbage(self, data: bytes) -> None:
        with self._lock:
            self._garbage.append(bytes(data))

    def stall(self, duration_s: float) -> None:
        """Send nothing for `duration_s` (the timestamp keeps counting, like a USB hiccup)."""
        with self._lock:
            self._stall_until = time.monotonic() + duration_s

    def drop_frames(self, n: int) -> None:
        """Skip `n` frames on the wire while the sensor clock advances."""
        with self._lock:
            self._drop += n

    def reboot(self, boot_delay_s: float | None = None) -> None:
        """Restart the firmware (as when the port is opened): silent for the boot delay, then
        `App Init` and the stored mode."""
        with self._lock:
            delay = self._boot_delay_s if boot_delay_s is None else boot_delay_s
            self._boot_until = time.monotonic() + delay
            self._running_mode = self._stored_streaming

    @property
    def booting(self) -> bool:
        until = self._boot_until
        return until is None or time.monotonic() < until

    @property
    def in_run_mode(self) -> bool:
        return self._running_mode

    # ---- thread --------------------------------------------------------------------------
    def _write(self, data: bytes) -> bool:
        try:
            os.write(self._master, data)
            return True
        except (BlockingIOError, OSError):
            return False  # nobody reads: a UART would lose the bytes too

    def _handle_commands(self, buf: bytearray) -> None:
        while buf:
            if buf[:1] in (b"\n", b"\r", b" "):
                del buf[:1]
                continue
            head = bytes(buf[:1])
            if head in (b"C", b"R", b"s"):
                del buf[:1]
                cmd = head.decode()
                self.commands.append(cmd)
                if cmd == "C":
                    self._running_mode = False
                elif cmd == "R":
                    self._running_mode = True
                self._write(f"r,0,{cmd},0\r\n".encode())
                continue
            if head in (b"c", b"f"):
                pattern = _CMD_COMM if head == b"c" else _CMD_FILTER
                m = pattern.match(bytes(buf))
                if m is None:
                    if len(buf) > 32:  # cannot become a command: drop it
                        del buf[:1]
                        continue
                    return  # wait for more bytes
                del buf[: m.end()]
                self.commands.append(m.group(0).decode())
                if self._running_mode:
                    self._write(f"r,1,{head.decode()},0\r\n".encode())
                    continue
                if head == b"f":
                    self._period_s = int(m.group(1)) * SINC_TICK_S
                self._write(f"r,0,{head.decode()},0\r\n".encode())
                continue
            del buf[:1]  # unknown byte

    def _boot_step(self, rx: bytearray, announced: bool) -> bool:
        """While booting drop what arrives; once booted, print `App Init` once.

        Returns whether the boot messages are out (the sensor is up).
        """
        if self.booting:
            self.ignored_bytes += len(rx)
            rx.clear()
            return False
        if not announced:
            self._write(b"\r\nBota Systems SensONE\r\nApp Init\r\n")
        return True

    def _run(self) -> None:
        deadline = time.monotonic() + self._max_lifetime_s
        if self._boot_until is None:  # power-on
            self.reboot()
        boot_until = self._boot_until
        announced = False
        next_frame = time.monotonic()
        rx = bytearray()
        while not self._stop.is_set() and time.monotonic() < deadline:
            timeout = max(0.0, min(next_frame - time.monotonic(), 0.01))
            got = self._read_into(rx, timeout)
            if got is None:
                return
            if self._boot_until != boot_until:  # rebooted: announce again when up
                boot_until, announced = self._boot_until, False
            up = self._boot_step(rx, announced)
            announced = announced or up
            if up and got:
                self._handle_commands(rx)
            now = time.monotonic()
            if now < next_frame:
                continue
            next_frame += self._period_s
            if next_frame < now - self._period_s:  # fell far behind: do not burst
                next_frame = now + self._period_s
            period_us = round(self._period_s * 1e6)
            with self._lock:
                stamp = self._timestamp_us & 0xFFFFFFFF
                self._timestamp_us += period_us
                if not up or not self._running_mode or now < self._stall_until:
                    continue
                if self._drop > 0:
                    self._drop -= 1
                    continue
                garbage = b"".join(self._garbage)
                self._garbage.clear()
                corrupt = self._bad_crc > 0
                if corrupt:
                    self._bad_crc -= 1
                frame = encode_frame(self._status, self._wrench, stamp, self._temperature,
                                     corrupt_crc=corrupt)
            if garbage:
                self._write(garbage)
            if self.record_write_times:
                self.frames_written_at[stamp] = time.monotonic()
            if self._write(frame):
                self.frames_sent += 1
