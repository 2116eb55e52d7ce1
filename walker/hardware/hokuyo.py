"""Hokuyo UST-20LX lidar: our own SCIP 2.0 client over TCP (SPEC 11; standard library + numpy).

SCIP 2.0 as implemented here (Hokuyo's "Communication Protocol Specification for SCIP2.0" and
the UST-10LX/20LX communication specification):

- A command is ASCII ending in LF. Every answer starts with the echo of the command, then a
  status line `SS` + sum, then data lines, and ends with an empty line: messages are split at
  LF LF. Each line after the echo ends with a checksum character
  `((sum of the line's bytes) & 0x3F) + 0x30`; for `KEY:value;` lines the `;` is not summed.
- Numbers are encoded in 6-bit characters (value + 0x30): 3 characters for ranges (18 bit, mm),
  4 for timestamps (24-bit millisecond counter, which wraps every 4.66 h).
- Ranges of one scan are concatenated over 64-character lines; a value may straddle two lines.

The client session: QT (stop whatever a previous client started), PP (geometry: DMIN, DMAX, ARES,
AMIN, AMAX, AFRT, SCAN), TM0/TM1/TM2 (one clock sync: the sensor time of TM1 is matched to the
midpoint of its round trip on `time.monotonic()`), then MD (continuous distance scans, status
99 for each scan), and QT again on close. A background thread keeps only the newest scan;
a closed connection or no scan for `stall_timeout_s` reconnects with exponential backoff.

Scan stamps are the sensor time of the scan's first step mapped onto `time.monotonic()` through
that sync, unwrapped across the 24-bit rollover, and never later than the arrival time (if the
sensor clock runs fast the offset is pulled back; a slow sensor clock makes stamps older by its
drift, about 0.4 s per hour at 100 ppm, until the next reconnect re-syncs).

Counters: a scan that arrives but fails its checksum or has the wrong length is a bad frame;
dropped frames are the scans missing from the sensor's timestamp sequence, not counting the
rejected ones, which did arrive (SPEC 11.1, resolution 6).

Ranges to `LaserScan` (CONTRACTS units): mm / 1000 -> m. Values below DMIN are error codes:
0 ("possibly beyond 22 m" on URG models) and 1 ("no object in range" on UTM/UST models) are no
return -> inf; any other code is an invalid reading -> NaN. Readings beyond `range_max_m`
(the rated 20 m of the UST-20LX by default) are reported as inf, "nothing within range".
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from walker.core.config import LidarConfig
from walker.core.messages import LaserScan
from walker.errors import ConfigError, HardwareError
from walker.hardware.interfaces import SensorCounters

DEFAULT_HOST = "192.168.0.10"
DEFAULT_PORT = 10940
TIMESTAMP_BITS = 24

# Status meanings from the SCIP 2.0 specification. "00" is success everywhere; "99" is a scan.
_COMMON_STATUS = {
    "0A": "unable to create transmission data or reply internally",
    "0B": "buffer shortage, or a command already being processed was repeated",
    "0C": "command with insufficient parameters",
    "0D": "undefined command",
    "0E": "undefined command",
    "0F": "command with insufficient parameters",
    "0G": "string in the command exceeds 16 characters",
    "0H": "string in the command has invalid characters",
    "0I": "sensor is in firmware update mode",
}
_COMMAND_STATUS = {
    "MD": {
        "01": "starting step has a non-numeric value",
        "02": "end step has a non-numeric value",
        "03": "cluster count has a non-numeric value",
        "04": "end step is out of range",
        "05": "end step is smaller than the starting step",
        "06": "scan interval has a non-numeric value",
        "07": "number of scans has a non-numeric value",
        "98": "resumed after a hardware fault",
    },
    "TM": {
        "01": "invalid control code",
        "02": "time adjust mode was already on",
        "03": "time adjust mode was already off",
        "04": "time requested while not in time adjust mode",
    },
    "BM": {"01": "laser malfunction, cannot switch on", "02": "laser was already on"},
}


def scip_status_message(command: str, status: str) -> str:
    """Human meaning of a SCIP status code for a command ("MD", "TM0", ...)."""
    key = command[:2]
    table = _COMMAND_STATUS.get(key, {})
    if status in table:
        return table[status]
    if status in _COMMON_STATUS:
        return _COMMON_STATUS[status]
    if key in ("MD", "MS", "GD", "GS", "ME") and status.isdigit() and 50 <= int(status) <= 97:
        return "hardware trouble (laser, motor or internal fault); power-cycle the sensor"
    return "unknown status"


def scip_checksum(data: bytes) -> int:
    """SCIP line checksum character of `data` (as an int, 0x30..0x6F)."""
    return (sum(data) & 0x3F) + 0x30


def decode_scip(data: bytes) -> int:
    """Decode one SCIP character-encoded number (2, 3 or 4 characters, 6 bits each)."""
    value = 0
    for byte in data:
        value = (value << 6) | (byte - 0x30)
    return value


def encode_scip(value: int, chars: int) -> bytes:
    """Encode `value` in `chars` SCIP characters (for tools and tests)."""
    if not 0 <= value < 1 << (6 * chars):
        raise ValueError(f"{value} does not fit in {chars} SCIP characters")
    return bytes(((value >> (6 * i)) & 0x3F) + 0x30 for i in reversed(range(chars)))


def decode_ranges(data: bytes, chars: int = 3) -> NDArray[np.int64]:
    """Decode a concatenated block of `chars`-character values into an int array."""
    raw = np.frombuffer(data, dtype=np.uint8)
    if raw.size % chars:
        raise HardwareError(f"SCIP range block of {raw.size} bytes is not a multiple of {chars}")
    digits = raw.reshape(-1, chars).astype(np.int64) - 0x30
    value = np.zeros(digits.shape[0], dtype=np.int64)
    for i in range(chars):
        value = (value << 6) | digits[:, i]
    return value


class ScipChecksumError(HardwareError):
    """A SCIP line failed its checksum."""


@dataclass(frozen=True)
class ScipMessage:
    """One SCIP answer with its checksums verified and stripped.

    Attributes:
        echo: the echoed command line (bytes, no LF).
        status: the two status characters ("00", "99", ...).
        lines: the data lines without their checksum character.
    """

    echo: bytes
    status: str
    lines: tuple[bytes, ...]


def _check_line(line: bytes) -> bytes:
    if len(line) < 2:
        raise ScipChecksumError(f"SCIP line {line!r} is too short to carry a checksum")
    body, cs = line[:-1], line[-1]
    if scip_checksum(body) == cs:
        return body
    if body.endswith(b";") and scip_checksum(body[:-1]) == cs:
        return body
    raise ScipChecksumError(f"SCIP checksum mismatch on line {line[:20]!r}...")


def parse_message(raw: bytes) -> ScipMessage:
    """Parse one message (the bytes before its LF LF) into echo, status and data lines.

    Raises:
        ScipChecksumError: a status or data line fails its checksum.
        HardwareError: the message has no status line.
    """
    lines = raw.split(b"\n")
    if len(lines) < 2:
        raise HardwareError(f"SCIP message {raw[:20]!r} has no status line")
    status_line = lines[1]
    if len(status_line) == 3:
        status = _check_line(status_line)
    elif len(status_line) == 2:  # some firmware omits the sum on the status line
        status = status_line
    else:
        raise HardwareError(f"SCIP status line {status_line!r} is malformed")
    return ScipMessage(lines[0], status.decode("ascii", "replace"),
                       tuple(_check_line(line) for line in lines[2:]))


class ScipSplitter:
    """Splits a SCIP byte stream into messages at LF LF, whatever the TCP chunking."""

    def __init__(self, max_buffer: int = 1 << 20) -> None:
        self._buf = bytearray()
        self._max = max_buffer
        self.bytes_discarded = 0

    def feed(self, data: bytes) -> list[bytes]:
        """Append received bytes; return the complete messages, oldest first."""
        buf = self._buf
        buf.extend(data)
        out = []
        start = 0
        while True:
            end = buf.find(b"\n\n", start)
            if end < 0:
                break
            out.append(bytes(buf[start:end]))
            start = end + 2
        if start:
            del buf[:start]
        if len(buf) > self._max:  # no terminator in a megabyte: not SCIP, start over
            self.bytes_discarded += len(buf)
            buf.clear()
        return out

    def clear(self) -> None:
        self._buf.clear()


@dataclass(frozen=True)
class ScipGeometry:
    """Scanner parameters from PP.

    Attributes:
        model: MODL string.
        dmin_mm, dmax_mm: measurable range, mm.
        ares: steps in a full turn.
        amin, amax: first and last measurable step.
        afrt: step pointing forward (x axis of the lidar frame).
        scan_rpm: motor speed, rpm (2400 = 40 scans/s).
    """

    model: str
    dmin_mm: int
    dmax_mm: int
    ares: int
    amin: int
    amax: int
    afrt: int
    scan_rpm: int

    @property
    def scan_period_s(self) -> float:
        return 60.0 / self.scan_rpm

    @classmethod
    def from_pp(cls, message: ScipMessage) -> ScipGeometry:
        values: dict[str, str] = {}
        for line in message.lines:
            text = line.decode("ascii", "replace").rstrip(";")
            key, _, value = text.partition(":")
            values[key] = value
        try:
            return cls(values.get("MODL", "?"), int(values["DMIN"]), int(values["DMAX"]),
                       int(values["ARES"]), int(values["AMIN"]), int(values["AMAX"]),
                       int(values["AFRT"]), int(values["SCAN"]))
        except (KeyError, ValueError) as exc:
            raise HardwareError(f"SCIP PP answer lacks or garbles {exc}: {values}") from None


class TimestampUnwrapper:
    """Continuous milliseconds from a wrapping `bits`-wide sensor counter."""

    def __init__(self, bits: int = TIMESTAMP_BITS) -> None:
        self._mod = 1 << bits
        self._last: int | None = None
        self._value = 0

    def update(self, raw: int) -> int:
        """Feed a raw counter value; get the unwrapped count (first value as is)."""
        raw %= self._mod
        if self._last is None:
            self._value = raw
        else:
            delta = (raw - self._last) % self._mod
            if delta >= self._mod // 2:
                delta -= self._mod
            self._value += delta
        self._last = raw
        return self._value


def ranges_to_metres(raw_mm: NDArray[np.int64], dmin_mm: int,
                     range_max_m: float) -> NDArray[np.float64]:
    """SCIP ranges (mm, with error codes below DMIN) to metres with inf/NaN (module doc)."""
    metres = raw_mm.astype(np.float64) / 1000.0
    metres[raw_mm <= 1] = math.inf
    metres[(raw_mm > 1) & (raw_mm < dmin_mm)] = math.nan
    metres[metres > range_max_m] = math.inf
    return metres


def missing_scans(gap_ms: float, period_ms: float, rejected: int = 0) -> int:
    """Scans the sensor sent that never arrived, from the timestamp gap between two good ones.

    `rejected` scans did arrive between them (bad checksum or length): they are counted as bad
    frames, not as dropped ones (SPEC 11.1, resolution 6).
    """
    if gap_ms <= 1.5 * period_ms:
        return 0
    return max(0, round(gap_ms / period_ms) - 1 - rejected)


class _LinkLost(Exception):
    """The session ended (disconnect or stall); reconnect."""


@dataclass(frozen=True)
class HokuyoSettings:
    """Connection and robustness settings of the SCIP client.

    Attributes:
        host, port: sensor address (UST factory default 192.168.0.10:10940).
        cluster: steps merged per beam (1 = every 0.25°).
        connect_timeout_s: TCP connect and per-request answer timeout, s.
        stall_timeout_s: no scan for this long while streaming -> reconnect, s.
        backoff_initial_s, backoff_max_s: reconnect delays double from initial up to max, s.
        open_timeout_s: `open()` waits this long for the first scan, s.
        range_min_m, range_max_m: bounds reported in LaserScan (clipped to DMIN/DMAX), m.
    """

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    cluster: int = 1
    connect_timeout_s: float = 1.0
    stall_timeout_s: float = 0.5
    backoff_initial_s: float = 0.1
    backoff_max_s: float = 5.0
    open_timeout_s: float = 5.0
    range_min_m: float = LidarConfig.range_min_m
    range_max_m: float = LidarConfig.range_max_m

    def __post_init__(self) -> None:
        if not (isinstance(self.cluster, int) and 1 <= self.cluster <= 99):
            raise ConfigError(f"hokuyo.cluster must be an integer in 1..99, got {self.cluster!r}")
        for name in ("connect_timeout_s", "stall_timeout_s", "backoff_initial_s",
                     "backoff_max_s", "open_timeout_s", "range_max_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"hokuyo.{name} must be > 0, got {getattr(self, name)!r}")
        if self.backoff_max_s < self.backoff_initial_s:
            raise ConfigError("hokuyo.backoff_max_s must be >= backoff_initial_s")


class HokuyoLidar:
    """SCIP 2.0 client streaming MD scans in a background thread (a `Lidar`).

    Args:
        settings: address and robustness settings.
        name: label for messages.

    Attributes:
        geometry: the PP parameters of the current connection (None before the first).
        last_error: the most recent reason for a reconnect, for logs.
        backoff_history: the reconnect delays waited so far, s (newest last, at most 64).
    """

    def __init__(self, settings: HokuyoSettings | None = None, *, name: str = "lidar") -> None:
        self.settings = settings or HokuyoSettings()
        self.name = name
        self.geometry: ScipGeometry | None = None
        self.last_error: str | None = None
        self.backoff_history: deque[float] = deque(maxlen=64)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._latest: LaserScan | None = None
        self._sequence = 0
        self._ok = 0
        self._bad = 0
        self._dropped = 0
        self._reconnects = 0
        self._discarded = 0
        self._sock: socket.socket | None = None

    @property
    def _where(self) -> str:
        return f"{self.name} (Hokuyo at {self.settings.host}:{self.settings.port})"

    # ---- lifecycle -------------------------------------------------------------------------
    def open(self) -> None:
        """Start the client thread and wait for the first scan.

        Raises:
            HardwareError: no scan within `settings.open_timeout_s` (with the last error).
        """
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"hokuyo-{self.name}",
                                        daemon=True)
        self._thread.start()
        try:
            self.wait_for_scan(timeout_s=self.settings.open_timeout_s)
        except HardwareError:
            self.close()
            raise

    def close(self) -> None:
        """Stop scanning (QT), disconnect and stop the thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def __enter__(self) -> HokuyoLidar:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- reading ---------------------------------------------------------------------------
    def latest_scan(self) -> LaserScan | None:
        """Newest complete scan; stale while the client reconnects (check its stamp)."""
        return self._latest

    @property
    def sequence(self) -> int:
        """Number of scans received so far."""
        return self._sequence

    def wait_for_scan(self, after_sequence: int = 0, timeout_s: float = 1.0) -> LaserScan:
        """Block until scan number `after_sequence + 1` or later arrives.

        Raises:
            HardwareError: none within `timeout_s` s (the message carries `last_error`).
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._sequence <= after_sequence or self._latest is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    why = f": {self.last_error}" if self.last_error else ""
                    raise HardwareError(f"{self._where}: no scan within {timeout_s:.2f} s{why}")
                self._cond.wait(remaining)
            return self._latest

    def counters(self) -> SensorCounters:
        """Scans kept, scans rejected by checksum, scans missed, reconnects."""
        return SensorCounters(frames_ok=self._ok, bad_frames=self._bad,
                              dropped_frames=self._dropped, bytes_discarded=self._discarded,
                              reconnects=self._reconnects)

    # ---- thread ----------------------------------------------------------------------------
    def _run(self) -> None:
        s = self.settings
        backoff = s.backoff_initial_s
        first = True
        while not self._stop.is_set():
            if not first:
                self._reconnects += 1
            first = False
            scans_before = self._ok
            try:
                self._session()
            except (_LinkLost, HardwareError, OSError) as exc:
                self.last_error = str(exc) or type(exc).__name__
            if self._stop.is_set():
                break
            if self._ok > scans_before:
                backoff = s.backoff_initial_s  # the link worked: start the backoff over
            self.backoff_history.append(backoff)
            if self._stop.wait(backoff):
                break
            backoff = min(backoff * 2.0, s.backoff_max_s)

    def _session(self) -> None:
        s = self.settings
        sock = socket.create_connection((s.host, s.port), timeout=s.connect_timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        splitter = ScipSplitter()
        pending: deque[bytes] = deque()
        try:
            self._request(sock, splitter, pending, b"QT")
            geometry = ScipGeometry.from_pp(self._request(sock, splitter, pending, b"PP"))
            self.geometry = geometry
            offset_s, unwrap = self._sync_clock(sock, splitter, pending)
            command = (f"MD{geometry.amin:04d}{geometry.amax:04d}{s.cluster:02d}000").encode()
            self._request(sock, splitter, pending, command)
            self._stream(sock, splitter, pending, geometry, offset_s, unwrap)
        finally:
            if self._stop.is_set():
                try:  # leave the sensor idle for the next client; best effort
                    self._request(sock, splitter, pending, b"QT")
                except (_LinkLost, HardwareError, OSError):
                    pass
            sock.close()
            self._sock = None

    def _recv(self, sock: socket.socket, splitter: ScipSplitter,
              pending: deque[bytes], timeout: float) -> bool:
        """Receive once (up to `timeout` s); queue complete messages. False on timeout."""
        sock.settimeout(max(timeout, 1e-3))
        try:
            data = sock.recv(65536)
        except TimeoutError:
            return False
        if not data:
            raise _LinkLost(f"{self._where}: connection closed by the sensor")
        pending.extend(splitter.feed(data))
        self._discarded = splitter.bytes_discarded
        return True

    def _request(self, sock: socket.socket, splitter: ScipSplitter, pending: deque[bytes],
                 command: bytes) -> ScipMessage:
        """Send a command and return its answer (other messages in between are skipped)."""
        sock.sendall(command + b"\n")
        deadline = time.monotonic() + self.settings.connect_timeout_s
        name = command.decode("ascii")
        while True:
            while pending:
                raw = pending.popleft()
                if not raw.startswith(command):
                    continue  # e.g. scans still in flight from a previous client's MD
                msg = parse_message(raw)
                if msg.echo != command:
                    continue
                ok = {"00"}
                if name == "TM0":
                    ok.add("02")
                elif name == "TM2":
                    ok.add("03")
                elif name.startswith("BM"):
                    ok.add("02")
                if msg.status not in ok:
                    raise HardwareError(f"{self._where}: {name} failed with status {msg.status}"
                                        f" ({scip_status_message(name, msg.status)})")
                return msg
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise HardwareError(f"{self._where}: no answer to {name} within "
                                    f"{self.settings.connect_timeout_s:.1f} s")
            self._recv(sock, splitter, pending, remaining)

    def _sync_clock(self, sock: socket.socket, splitter: ScipSplitter,
                    pending: deque[bytes]) -> tuple[float, TimestampUnwrapper]:
        """One TM0/TM1/TM2 exchange: host time (s) = offset + unwrapped sensor ms / 1000."""
        self._request(sock, splitter, pending, b"TM0")
        t_send = time.monotonic()
        msg = self._request(sock, splitter, pending, b"TM1")
        t_recv = time.monotonic()
        self._request(sock, splitter, pending, b"TM2")
        if not msg.lines or len(msg.lines[0]) != 4:
            raise HardwareError(f"{self._where}: TM1 answer carries no 4-character time")
        unwrap = TimestampUnwrapper()
        sensor_ms = unwrap.update(decode_scip(msg.lines[0]))
        return (t_send + t_recv) / 2.0 - sensor_ms / 1000.0, unwrap

    @staticmethod
    def _scan_ranges(msg: ScipMessage, n_beams: int) -> NDArray[np.int64] | None:
        """The scan's ranges, or None when it lacks its timestamp or has the wrong length."""
        if not msg.lines or len(msg.lines[0]) != 4:
            return None
        ranges = decode_ranges(b"".join(msg.lines[1:]))
        return ranges if ranges.size == n_beams else None

    def _stream(self, sock: socket.socket, splitter: ScipSplitter, pending: deque[bytes],
                geometry: ScipGeometry, offset_s: float, unwrap: TimestampUnwrapper) -> None:
        s = self.settings
        n_beams = (geometry.amax - geometry.amin) // s.cluster + 1
        increment = 2.0 * math.pi * s.cluster / geometry.ares
        angle_min = 2.0 * math.pi * (geometry.amin - geometry.afrt) / geometry.ares
        if s.cluster > 1:  # a cluster's direction is its middle step
            angle_min += 2.0 * math.pi * (s.cluster - 1) / 2.0 / geometry.ares
        range_max = min(s.range_max_m, geometry.dmax_mm / 1000.0)
        range_min = min(max(s.range_min_m, geometry.dmin_mm / 1000.0), range_max / 2.0)
        period_ms = geometry.scan_period_s * 1000.0
        last_scan = time.monotonic()
        last_ms: int | None = None
        rejected = 0  # scans rejected since the last good one: they arrived, so not dropped
        while not self._stop.is_set():
            while pending:
                raw = pending.popleft()
                received = time.monotonic()
                if not raw.startswith(b"MD"):
                    continue
                try:
                    msg = parse_message(raw)
                except ScipChecksumError:
                    self._bad += 1
                    rejected += 1
                    continue
                if msg.status == "00":
                    continue  # the MD acknowledgement
                if msg.status != "99":
                    raise HardwareError(f"{self._where}: scan stream reports status "
                                        f"{msg.status} ({scip_status_message('MD', msg.status)})")
                ranges = self._scan_ranges(msg, n_beams)
                if ranges is None:
                    self._bad += 1
                    rejected += 1
                    continue
                sensor_ms = unwrap.update(decode_scip(msg.lines[0]))
                if last_ms is not None:
                    self._dropped += missing_scans(sensor_ms - last_ms, period_ms, rejected)
                last_ms, rejected = sensor_ms, 0
                stamp = offset_s + sensor_ms / 1000.0
                if stamp > received:  # measured before it arrived: the sensor clock is ahead
                    offset_s -= stamp - received
                    stamp = received
                scan = LaserScan(stamp_s=stamp, angle_min=angle_min, angle_increment=increment,
                                 range_min=range_min, range_max=range_max,
                                 ranges=ranges_to_metres(ranges, geometry.dmin_mm, range_max))
                with self._cond:
                    self._latest = scan
                    self._sequence += 1
                    self._ok += 1
                    self._cond.notify_all()
                last_scan = received
            silent = time.monotonic() - last_scan
            if silent > s.stall_timeout_s:
                raise _LinkLost(f"{self._where}: no scan for {silent:.2f} s (stalled)")
            self._recv(sock, splitter, pending, min(0.05, s.stall_timeout_s - silent))
