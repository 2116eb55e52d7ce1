"""RoboClaw packet-serial emulator on a pty with encoders and the serial-timeout watchdog (SPEC 11).

Written from Basicmicro's "RoboClaw Series User Manual" (Packet Serial, command reference),
independently of walker's driver (own CRC, own framing). The receiver frames packets as the
unit does:

- a packet starts with an address byte (0x80..0x87) and a command byte;
- a read command is complete after those two bytes (`Send: [Address, Cmd]`): the unit answers
  at once with its data and a CRC16 over address, command and data, and whatever follows is
  the start of the next packet;
- a write command carries the data length the command defines, then a CRC16 over address,
  command and data; it is acknowledged with 0xFF, or ignored when the CRC is wrong;
- a byte that cannot start a packet (not an address on the line, or an unknown command after
  one) is dropped and counted in `stray_bytes`.

Several units can share the line (the manual's multi-unit packet serial wiring): `neighbours`
adds units at other addresses. Each frames and executes the packets addressed to it and answers
them on the same line, so a packet that is misframed as one of theirs swallows the bytes that
follow it, as on a real bus.

Understands commands 14 (serial timeout, 0.1 s units), 16/17 (read one encoder: count + status
byte), 20 (reset encoders), 35/36/37 (speeds in qpps), 78 (read both encoders) and 90 (status,
32 bit, or the 16-bit status of older firmware with `status_bytes=2`); other write commands of
the manual are framed and acknowledged without effect, so that the line stays in sync. Speeds
integrate into 32-bit wrapping encoder counts. When a serial timeout is set and no valid packet
arrives for that long, both motors stop (`watchdog_trips` counts it).

Faults: `set_status(bits)`, `drop_answers(n)`, `corrupt_answers(n)`.
"""

from __future__ import annotations

import os
import struct
import threading
import time
import tty
from dataclasses import dataclass, field

from walker.hardware.emulators._lifecycle import PtyEmulator

ADDRESSES = range(0x80, 0x88)

# Read commands of the manual: two bytes on the wire, answered at once.
READ_COMMANDS = frozenset({
    15, 16, 17, 18, 19, 21, 24, 25, 30, 31, 47, 48, 49, 55, 56, 59, 60, 63, 64, 72, 73, 75, 77,
    78, 79, 81, 82, 83, 90, 91, 99, 104, 135, 136, 149,
})
# Write commands of the manual and their data bytes (between the command byte and the CRC). A
# command missing here is dropped as unknown: this emulator does not guess a length.
WRITE_DATA_LEN = {
    **{cmd: 1 for cmd in range(0, 14)},  # the compatibility commands: one byte each
    14: 1, 20: 0, 22: 4, 23: 4, 26: 1, 27: 1, 28: 16, 29: 16, 32: 2, 33: 2, 34: 4,
    35: 4, 36: 4, 37: 8, 38: 8, 39: 8, 40: 12, 41: 9, 42: 9, 43: 17, 44: 13, 45: 13, 46: 21,
    50: 16, 51: 25, 52: 6, 53: 6, 54: 12, 57: 4, 58: 4, 61: 28, 62: 28, 65: 17, 66: 17, 67: 33,
    68: 4, 69: 4, 70: 2, 71: 2, 74: 3, 76: 2, 92: 1, 93: 1, 119: 5, 120: 5, 121: 9, 122: 9,
    123: 9, 124: 17,
}


def crc16_xmodem(data: bytes) -> int:
    """CRC-16 poly 0x1021, init 0 (table-free, independent of the driver)."""
    crc = 0
    for byte in data:
        x = ((crc >> 8) ^ byte) & 0xFF
        x ^= x >> 4
        crc = ((crc << 8) ^ (x << 12) ^ (x << 5) ^ x) & 0xFFFF
    return crc


@dataclass
class Unit:
    """One RoboClaw on the line: its registers and what it received."""

    address: int
    speeds: list[int] = field(default_factory=lambda: [0, 0])  # qpps, M1 and M2
    counts: list[float] = field(default_factory=lambda: [0.0, 0.0])
    timeout_s: float = 0.0
    status: int = 0
    last_packet_at: float = field(default_factory=time.monotonic)
    watchdog_trips: int = 0
    packets: list[int] = field(default_factory=list)  # commands executed (valid packets)
    received: list[bytes] = field(default_factory=list)  # their bytes, as framed
    bad_packets: int = 0  # writes ignored for a bad CRC


class RoboClawEmulator(PtyEmulator):
    """A RoboClaw on a pty (and optionally more units on the same line).

    Args:
        address: packet serial address of the emulated unit with the motors.
        start_counts: initial (M1, M2) encoder registers (uint32).
        neighbours: addresses of other units on the same line (multi-unit wiring).
        status_bytes: 4 (current firmware) or 2 (older firmware's 16-bit status) for command 90.
        max_lifetime_s: the emulator thread stops itself after this, s.

    Attributes:
        stray_bytes: bytes that could not start a packet and were dropped.
    """

    thread_name = "roboclaw-emulator"

    def __init__(self, *, address: int = 0x80, start_counts: tuple[int, int] = (0, 0),
                 neighbours: tuple[int, ...] = (), status_bytes: int = 4,
                 max_lifetime_s: float = 30.0) -> None:
        if status_bytes not in (2, 4):
            raise ValueError(f"status_bytes must be 2 or 4, got {status_bytes!r}")
        self.address = address
        self.status_bytes = status_bytes
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._max_lifetime_s = max_lifetime_s
        self.units = {a: Unit(a) for a in (address, *neighbours)}
        self.units[address].counts = [float(start_counts[0]), float(start_counts[1])]
        self.stray_bytes = 0
        self._drop = 0
        self._corrupt = 0

    # ---- the main unit's registers (the one with the motors) ---------------------------------
    @property
    def unit(self) -> Unit:
        return self.units[self.address]

    @property
    def speeds(self) -> list[int]:
        return self.unit.speeds

    @property
    def timeout_s(self) -> float:
        return self.unit.timeout_s

    @property
    def status(self) -> int:
        return self.unit.status

    @property
    def watchdog_trips(self) -> int:
        return self.unit.watchdog_trips

    @property
    def packets(self) -> list[int]:
        return self.unit.packets

    @property
    def received(self) -> list[bytes]:
        return self.unit.received

    @property
    def bad_packets(self) -> int:
        return self.unit.bad_packets

    def counts(self) -> tuple[int, int]:
        with self._lock:
            c = self.unit.counts
            return (int(c[0]) % (1 << 32), int(c[1]) % (1 << 32))

    def set_status(self, status: int) -> None:
        with self._lock:
            self.unit.status = status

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
            corrupt = with_crc and self._corrupt > 0
            if corrupt:
                self._corrupt -= 1
        if with_crc:
            crc = crc16_xmodem(head + data) ^ (0x0F0F if corrupt else 0)
            data = data + struct.pack(">H", crc)
        try:
            os.write(self._master, data)
        except OSError:
            pass

    def _write(self, unit: Unit, cmd: int, data: bytes) -> None:
        """Execute a write command (CRC already checked) and acknowledge it."""
        with self._lock:
            if cmd == 14:
                unit.timeout_s = data[0] / 10.0
            elif cmd == 20:
                unit.counts = [0.0, 0.0]
            elif cmd in (35, 36):
                unit.speeds[cmd - 35] = struct.unpack(">i", data)[0]
            elif cmd == 37:
                unit.speeds = list(struct.unpack(">ii", data))
        self._reply(b"\xff", False, b"")

    def _read(self, unit: Unit, cmd: int) -> None:
        """Answer a read command (data + CRC over address, command and data)."""
        with self._lock:
            counts = [int(c) % (1 << 32) for c in unit.counts]
            status, speeds = unit.status, list(unit.speeds)
        head = bytes([unit.address, cmd])
        if cmd in (16, 17):
            i = cmd - 16
            flags = 0x02 if speeds[i] < 0 else 0x00  # bit1: counting backwards
            self._reply(struct.pack(">IB", counts[i], flags), True, head)
        elif cmd in (18, 19, 30, 31):  # speed of one motor: qpps + direction byte
            i = (cmd - 18) % 2 if cmd < 30 else cmd - 30
            self._reply(struct.pack(">iB", speeds[i], 1 if speeds[i] < 0 else 0), True, head)
        elif cmd == 78:
            self._reply(struct.pack(">II", *counts), True, head)
        elif cmd == 79:
            self._reply(struct.pack(">ii", *speeds), True, head)
        elif cmd == 90:
            word = struct.pack(">I", status) if self.status_bytes == 4 else \
                struct.pack(">H", status & 0xFFFF)
            self._reply(word, True, head)
        # Other reads of the manual are framed but not answered by this emulator.

    def _parse(self, buf: bytearray) -> None:
        """Frame and execute every complete packet at the head of `buf`."""
        while len(buf) >= 2:
            unit = self.units.get(buf[0])
            cmd = buf[1]
            if unit is None or (cmd not in READ_COMMANDS and cmd not in WRITE_DATA_LEN):
                del buf[:1]  # cannot start a packet: the next byte may
                self.stray_bytes += 1
                continue
            if cmd in READ_COMMANDS:
                packet = bytes(buf[:2])
                del buf[:2]
                self._log(unit, cmd, packet)
                self._read(unit, cmd)
                continue
            n = 2 + WRITE_DATA_LEN[cmd] + 2
            if len(buf) < n:
                return
            packet = bytes(buf[:n])
            del buf[:n]  # a write is consumed whole, good CRC or not, as the unit frames it
            if crc16_xmodem(packet[:-2]) != struct.unpack(">H", packet[-2:])[0]:
                unit.bad_packets += 1
                continue
            self._log(unit, cmd, packet)
            self._write(unit, cmd, packet[2:-2])

    def _log(self, unit: Unit, cmd: int, packet: bytes) -> None:
        with self._lock:
            unit.last_packet_at = time.monotonic()
            unit.packets.append(cmd)
            unit.received.append(packet)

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
                for unit in self.units.values():
                    self._integrate(unit, now, dt)

    @staticmethod
    def _integrate(unit: Unit, now: float, dt: float) -> None:
        if unit.timeout_s > 0 and now - unit.last_packet_at > unit.timeout_s \
                and any(unit.speeds):
            unit.speeds = [0, 0]
            unit.watchdog_trips += 1
        for i in range(2):
            unit.counts[i] += unit.speeds[i] * dt
