"""Hokuyo UST-20LX SCIP 2.0 server on 127.0.0.1 (random free port) with fault injection (SPEC 11).

Answers QT, PP, VV, BM, TM0/TM1/TM2 and MD (continuous distance scans at 40 Hz with the 24-bit
millisecond clock). Scans come from a callback `scan_source(t_s) -> ranges_m` (1081 ranges in
metres for steps 0..1080, inf = no return, NaN = measurement error); the default is a fixed
synthetic rectangular room. One client at a time; a new connection replaces the old one, as on
the sensor.

Scans are stamped with their slot on a fixed 25 ms grid (the sensor's clock at the scan's
scheduled time), as a sensor whose mirror turns at constant speed stamps them. When the
emulator's thread falls more than a period behind (a loaded machine), the scans of the slots it
missed are lost, as on a sensor whose output cannot keep up, and counted in `scans_skipped`; so
the gaps a client sees in the stamps are exactly the skipped and stalled slots.

Faults: `one_byte_writes` (every byte in its own TCP segment), `coalesce_next(n)` (two scans in
one write), `corrupt_next(n)` (a bad checksum on a data line), `stall(s)`, `disconnect()`,
`reject_connections(n)` (accept and close at once) and `fail_with_status(code)` (a hardware
error status in the scan stream).
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections.abc import Callable

import numpy as np

from walker.hardware.emulators._lifecycle import ThreadedEmulator

AMIN, AMAX, AFRT, ARES = 0, 1080, 540, 1440
DMIN_MM, DMAX_MM = 20, 60000
SCAN_RPM = 2400
PERIOD_S = 60.0 / SCAN_RPM
N_STEPS = AMAX - AMIN + 1
NO_ECHO_CODE = 1   # UTM/UST "no object in range"
ERROR_CODE = 3     # "measurement error"


def line_checksum(data: bytes) -> bytes:
    return bytes([(sum(data) & 0x3F) + 0x30])


def encode_value(value: int, chars: int) -> bytes:
    return bytes(((value >> (6 * i)) & 0x3F) + 0x30 for i in reversed(range(chars)))


def step_angles() -> np.ndarray:
    """Beam angles (rad, lidar frame, counter-clockwise) of steps AMIN..AMAX."""
    return (np.arange(AMIN, AMAX + 1) - AFRT) * (2.0 * math.pi / ARES)


def synthetic_room(t_s: float = 0.0, *, x_min: float = -2.0, x_max: float = 4.0,
                   y_min: float = -1.5, y_max: float = 2.5) -> np.ndarray:
    """Ranges (m) from the origin to the walls of an axis-aligned rectangular room."""
    a = step_angles()
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 1e-12, x_max / c, np.where(c < -1e-12, x_min / c, np.inf))
        ty = np.where(s > 1e-12, y_max / s, np.where(s < -1e-12, y_min / s, np.inf))
    return np.minimum(tx, ty)


def encode_ranges_mm(ranges_m: np.ndarray) -> list[int]:
    """Metres (inf/NaN) to SCIP millimetre values with error codes."""
    out = []
    for r in np.asarray(ranges_m, dtype=float):
        if math.isnan(r):
            out.append(ERROR_CODE)
        elif math.isinf(r) or r * 1000.0 > DMAX_MM:
            out.append(NO_ECHO_CODE)
        else:
            out.append(max(DMIN_MM, int(round(r * 1000.0))))
    return out


def data_block(values: bytes, corrupt: bool = False) -> bytes:
    """Split encoded data into 64-character lines, each with its checksum and LF."""
    out = bytearray()
    for i in range(0, len(values), 64):
        chunk = values[i : i + 64]
        cs = line_checksum(chunk)
        if corrupt and i == 0:
            cs = bytes([((cs[0] - 0x30 + 7) & 0x3F) + 0x30])
        out += chunk + cs + b"\n"
    return bytes(out)


class ScipEmulator(ThreadedEmulator):
    """A SCIP 2.0 TCP server emulating a UST-20LX.

    Args:
        scan_source: callable t_s -> 1081 ranges in metres; default `synthetic_room`.
        start_timestamp_ms: sensor clock at start, ms (set near 2**24 to test the wrap).
        max_lifetime_s: the server stops itself after this, s.
    """

    thread_name = "scip-emulator"

    def __init__(self, scan_source: Callable[[float], np.ndarray] | None = None, *,
                 start_timestamp_ms: int = 0, max_lifetime_s: float = 30.0) -> None:
        self.scan_source = scan_source or synthetic_room
        self._t0 = time.monotonic()
        self._start_ms = start_timestamp_ms
        self._max_lifetime_s = max_lifetime_s
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listen.bind(("127.0.0.1", 0))
        self._listen.listen(4)
        self.host, self.port = self._listen.getsockname()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.one_byte_writes = False
        self._coalesce = 0
        self._corrupt = 0
        self._stall_until = 0.0
        self._disconnect = False
        self._reject = 0
        self._fail_status: str | None = None
        self.connections = 0
        self.connection_times: list[float] = []
        self.commands: list[str] = []
        self.scans_sent = 0
        self.scans_skipped = 0

    # ---- control -------------------------------------------------------------------------
    def _close_transport(self) -> None:
        self._listen.close()

    def coalesce_next(self, n: int = 1) -> None:
        with self._lock:
            self._coalesce += n

    def corrupt_next(self, n: int = 1) -> None:
        with self._lock:
            self._corrupt += n

    def stall(self, duration_s: float) -> None:
        with self._lock:
            self._stall_until = time.monotonic() + duration_s

    def disconnect(self) -> None:
        with self._lock:
            self._disconnect = True

    def reject_connections(self, n: int) -> None:
        with self._lock:
            self._reject += n

    def fail_with_status(self, status: str | None) -> None:
        with self._lock:
            self._fail_status = status

    def sensor_ms(self, at: float | None = None) -> int:
        """The sensor's 24-bit millisecond clock now, or at monotonic time `at`."""
        t = time.monotonic() if at is None else at
        return int(self._start_ms + (t - self._t0) * 1000.0) % (1 << 24)

    # ---- protocol --------------------------------------------------------------------------
    def _send(self, conn: socket.socket, data: bytes) -> None:
        if self.one_byte_writes:
            for i in range(len(data)):
                conn.sendall(data[i : i + 1])
        else:
            conn.sendall(data)

    def _answer(self, line: bytes) -> tuple[bytes, bytes | None]:
        """Answer bytes for one command line, and the MD command if it starts streaming."""
        text = line.decode("ascii", "replace")
        self.commands.append(text)
        cmd = line.split(b";")[0]
        ok = b"00P\n"

        def status(code: str) -> bytes:
            return code.encode() + line_checksum(code.encode()) + b"\n"

        def kv(key: str, value: str) -> bytes:
            body = f"{key}:{value}".encode()
            return body + b";" + line_checksum(body) + b"\n"

        if cmd == b"QT" or cmd == b"BM":
            return line + b"\n" + ok + b"\n", None
        if cmd == b"PP":
            body = b"".join(kv(k, v) for k, v in (
                ("MODL", "UST-20LX"), ("DMIN", str(DMIN_MM)), ("DMAX", str(DMAX_MM)),
                ("ARES", str(ARES)), ("AMIN", str(AMIN)), ("AMAX", str(AMAX)),
                ("AFRT", str(AFRT)), ("SCAN", str(SCAN_RPM))))
            return line + b"\n" + ok + body + b"\n", None
        if cmd == b"VV":
            body = kv("VEND", "Hokuyo Automatic Co., Ltd.") + kv("PROD", "UST-20LX") + \
                kv("PROT", "SCIP 2.0")
            return line + b"\n" + ok + body + b"\n", None
        if cmd in (b"TM0", b"TM2"):
            return line + b"\n" + ok + b"\n", None
        if cmd == b"TM1":
            t = encode_value(self.sensor_ms(), 4)
            return line + b"\n" + ok + t + line_checksum(t) + b"\n\n", None
        if cmd.startswith(b"MD") and len(cmd) == 15:
            fields = (cmd[2:6], cmd[6:10], cmd[10:12], cmd[12:13], cmd[13:15])
            for code, f in zip(("01", "02", "03", "06", "07"), fields, strict=True):
                if not f.isdigit():
                    return line + b"\n" + status(code) + b"\n", None
            start, end = int(fields[0]), int(fields[1])
            if end > AMAX:
                return line + b"\n" + status("04") + b"\n", None
            if end < start:
                return line + b"\n" + status("05") + b"\n", None
            return line + b"\n" + ok + b"\n", cmd
        return line + b"\n" + status("0E") + b"\n", None

    def _scan_message(self, md: bytes, corrupt: bool, slot: float) -> bytes:
        start, end, cluster = int(md[2:6]), int(md[6:10]), max(1, int(md[10:12]))
        t_ms = self.sensor_ms(slot)
        ranges = np.asarray(self.scan_source(time.monotonic() - self._t0), dtype=float)
        values = encode_ranges_mm(ranges[start - AMIN : end - AMIN + 1])
        if cluster > 1:  # the sensor reports the nearest echo of each cluster
            values = [min(values[i : i + cluster]) for i in range(0, len(values), cluster)]
        encoded = b"".join(encode_value(v, 3) for v in values)
        t = encode_value(t_ms, 4)
        head = md + b"\n" + b"99b\n" + t + line_checksum(t) + b"\n"
        return head + data_block(encoded, corrupt) + b"\n"

    # ---- thread ----------------------------------------------------------------------------
    def _run(self) -> None:
        deadline = time.monotonic() + self._max_lifetime_s
        conn: socket.socket | None = None
        md: bytes | None = None
        rx = bytearray()
        held: bytes | None = None
        next_scan = time.monotonic()
        while not self._stop.is_set() and time.monotonic() < deadline:
            watch = [self._listen] + ([conn] if conn is not None else [])
            timeout = max(0.0, min(0.02, next_scan - time.monotonic()))
            try:
                readable, _, _ = select.select(watch, [], [], timeout)
            except (OSError, ValueError):
                break
            if self._listen in readable:
                new, _ = self._listen.accept()
                self.connections += 1
                self.connection_times.append(time.monotonic())
                with self._lock:
                    reject = self._reject > 0
                    if reject:
                        self._reject -= 1
                if reject:
                    new.close()
                else:
                    if conn is not None:
                        conn.close()
                    conn, md, rx, held = new, None, bytearray(), None  # no old scans for it
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                if conn is not None and conn in readable:
                    data = conn.recv(4096)
                    if not data:
                        conn.close()
                        conn, md = None, None
                        continue
                    rx.extend(data)
                    while b"\n" in rx:
                        line, _, rest = bytes(rx).partition(b"\n")
                        rx = bytearray(rest)
                        answer, start_md = self._answer(line.rstrip(b"\r"))
                        if line.startswith(b"QT"):
                            md = None
                        self._send(conn, answer)
                        if start_md is not None:
                            md = start_md
                            next_scan = time.monotonic() + PERIOD_S
                with self._lock:
                    drop = self._disconnect
                    self._disconnect = False
                if drop and conn is not None:
                    conn.close()
                    conn, md = None, None
                now = time.monotonic()
                if conn is None or md is None or now < next_scan:
                    continue
                slot = next_scan
                next_scan += PERIOD_S
                if next_scan < now:  # more than a period late: the slots passed are lost
                    lost = math.floor((now - next_scan) / PERIOD_S) + 1
                    self.scans_skipped += lost
                    next_scan += lost * PERIOD_S
                with self._lock:
                    if now < self._stall_until:
                        continue
                    fail = self._fail_status
                    hold = self._coalesce > 0 and held is None
                    if hold:
                        self._coalesce -= 1
                    corrupt = self._corrupt > 0
                    if corrupt:
                        self._corrupt -= 1
                if fail is not None:
                    code = fail.encode()
                    self._send(conn, md + b"\n" + code + line_checksum(code) + b"\n\n")
                    continue
                message = self._scan_message(md, corrupt, slot)
                if hold:  # keep it back: it goes out together with the next one
                    held = message
                    continue
                payload = (held or b"") + message
                self.scans_sent += 2 if held else 1
                held = None
                self._send(conn, payload)
            except OSError:
                if conn is not None:
                    conn.close()
                conn, md = None, None
        if conn is not None:
            conn.close()
