"""RoboClaw packet-serial emulator on a pty with encoders and the serial-timeout watchdog (SPEC 11).

Understands commands 14 (serial timeout, 0.1 s units), 16/17 (read one encoder: count + status
byte), 20 (reset encoders), 35/36/37 (speeds in qpps), 78 (read both encoders) and 90 (status,
32 bit). A packet with a bad CRC is ignored, as the controller does. Speeds integrate into 32-bit
wrapping encoder counts. When a serial timeout is set and no valid packet arrives for that long,
both motors stop (`watchdog_trips` counts it).

Faults: `set_status(bits)`, `drop_answers(n)`, `corrupt_answers(n)`.
"""

from __future__ import annotations

import os
import struct
import threading
import time
import tty

from walker.hardware.emulators._lifecycle import PtyEmulator

_DATA_LEN = {14: 1, 16: 0, 17: 0, 20: 0, 35: 4, 36: 4, 37: 8, 78: 0, 90: 0}


def crc16_xmodem(data: bytes) -> int:
    """CRC-16 poly 0x1021, init 0 (table-free, independent of the driver)."""
    crc = 0
    for byte in data:
        x = ((crc >> 8) ^ byte) & 0xFF
        x ^= x >> 4
        crc = ((crc << 8) ^ (x << 12) ^ (x << 5) ^ x) & 0xFFFF
    return crc


class RoboClawEmulator(PtyEmulator):
    """A RoboClaw on a pty.

    Args:
        address: packet serial address.
        start_counts: initial (M1, M2) encoder registers (uint32).
        max_lifetime_s: the emulator thread stops itself after this, s.
    """

    thread_name = "roboclaw-emulator"

    def __init__(self, *, address: int = 0x80, start_counts: tuple[int, int] = (0, 0),
                 max_lifetime_s: float = 30.0) -> None:
        self.address = address
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._max_lifetime_s = max_lifetime_s
        self.speeds = [0, 0]  # qpps, M1 and M2
        self._counts = [float(start_counts[0]), float(start_counts[1])]
        self.timeout_s = 0.0
        self.status = 0
        self.last_packet_at = time.monotonic()
        self.watchdog_trips = 0
        self.packets: list[int] = []  # commands received with a valid CRC
        self.bad_packets = 0
        self._drop = 0
        self._corrupt = 0


    def counts(self) -> tuple[int, int]:
        with self._lock:
            return (int(self._counts[0]) % (1 << 32), int(self._counts[1]) % (1 << 32))

    def set_status(self, status: int) -> None:
        with self._lock:
            self.status = status

    def drop_answers(self, n: int) -> None:
        """Leave the next `n` answers out (0 cancels)."""
        with self._lock:
            self._drop = n

    def corrupt_answers(self, n: int) -> None:
        """Send the next `n` CRC-carrying answers with a wrong CRC (0 cancels)."""
        with self._lock:
            self._corrupt = n

    # ---- protocol --------------------------------------------------------------------------
    def _reply(self, data: bytes, with_crc: bool, head: bytes) -> None:
        with self._lock:
            if self._drop > 0:
                self._drop -= 1
                return
            corrupt = self._corrupt > 0
            if corrupt:
                self._corrupt -= 1
        if with_crc:
            crc = crc16_xmodem(head + data) ^ (0x0F0F if corrupt else 0)
            data = data + struct.pack(">H", crc)
        try:
            os.write(self._master, data)
        except OSError:
            pass

    def _execute(self, cmd: int, data: bytes, head: bytes) -> None:
        with self._lock:
            self.last_packet_at = time.monotonic()
            self.packets.append(cmd)
            if cmd == 14:
                self.timeout_s = data[0] / 10.0
            elif cmd == 20:
                self._counts = [0.0, 0.0]
            elif cmd in (35, 36):
                self.speeds[cmd - 35] = struct.unpack(">i", data)[0]
            elif cmd == 37:
                self.speeds = list(struct.unpack(">ii", data))
            counts = [int(c) % (1 << 32) for c in self._counts]
            status, speeds = self.status, list(self.speeds)
        if cmd in (14, 20, 35, 36, 37):
            self._reply(b"\xff", False, head)
        elif cmd in (16, 17):
            i = cmd - 16
            flags = 0x02 if speeds[i] < 0 else 0x00  # bit1: counting backwards
            self._reply(struct.pack(">IB", counts[i], flags), True, head)
        elif cmd == 78:
            self._reply(struct.pack(">II", *counts), True, head)
        elif cmd == 90:
            self._reply(struct.pack(">I", status), True, head)

    def _parse(self, buf: bytearray) -> None:
        while len(buf) >= 2:
            if buf[0] != self.address or buf[1] not in _DATA_LEN:
                del buf[:1]  # not for us, or unknown: resync on the next byte
                continue
            n = 2 + _DATA_LEN[buf[1]] + 2
            if len(buf) < n:
                return
            packet = bytes(buf[:n])
            body, crc = packet[:-2], struct.unpack(">H", packet[-2:])[0]
            if crc16_xmodem(body) != crc:
                self.bad_packets += 1
                del buf[:1]
                continue
            del buf[:n]
            self._execute(body[1], body[2:], body[:2])

    def _run(self) -> None:
        deadline = time.monotonic() + self._max_lifetime_s
        last = time.monotonic()
        rx = bytearray()
        while not self._stop.is_set() and time.monotonic() < deadline:
            got = self._read_into(rx, 0.002)
            if got is None:
                return
            if got:
                self._parse(rx)
            now = time.monotonic()
            with self._lock:
                dt, last = now - last, now
                if self.timeout_s > 0 and now - self.last_packet_at > self.timeout_s \
                        and any(self.speeds):
                    self.speeds = [0, 0]
                    self.watchdog_trips += 1
                for i in range(2):
                    self._counts[i] += self.speeds[i] * dt
