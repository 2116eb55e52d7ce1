"""A CiA 402 servo drive on python-can's `virtual` bus, built on `canopen.LocalNode` (SPEC 11).

The object dictionary is built in code (the objects a profile-velocity drive needs: identity,
heartbeat producer/consumer, two RPDOs and two TPDOs with their mapping records, controlword,
statusword, modes, positions, velocities, error code). The drive:

- runs the CiA 402 power state machine on controlword writes (SDO or RPDO);
- honours whatever PDO mapping the master writes (0x14xx/0x16xx/0x18xx/0x1Axx), sends its TPDOs
  on SYNC (transmission types 1..240) while NMT OPERATIONAL, and applies RPDOs on receipt;
- integrates velocity to position (counts, INTEGER32 wrap) in profile velocity mode when
  "operation enabled", with an optional first-order velocity lag;
- produces heartbeats at 0x1017 and consumes the host heartbeat configured in 0x1016:01: on
  timeout it stops the motor and enters Fault (EMCY 0x8130);
- fault injection: `inject_fault(code)`, `stop_heartbeat()`.
"""

from __future__ import annotations

import struct
import threading
import time

import canopen
from canopen.objectdictionary import (
    INTEGER8,
    INTEGER32,
    UNSIGNED8,
    UNSIGNED16,
    UNSIGNED32,
    ODArray,
    ODRecord,
    ODVariable,
)

SW = {
    "switch on disabled": 0x0240,
    "ready to switch on": 0x0231,
    "switched on": 0x0233,
    "operation enabled": 0x0237,
    "quick stop active": 0x0217,
    "fault": 0x0208,
}
EMCY_HEARTBEAT = 0x8130


def _var(name: str, index: int, sub: int, dtype: int, access: str = "rw",
         default: int = 0) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type = dtype
    v.access_type = access
    v.default = default
    v.pdo_mappable = True
    return v


def build_object_dictionary(node_id: int) -> canopen.ObjectDictionary:
    """The emulated drive's object dictionary."""
    od = canopen.ObjectDictionary()
    od.node_id = node_id
    od.add_object(_var("Device type", 0x1000, 0, UNSIGNED32, "ro", 0x00020192))
    od.add_object(_var("Error register", 0x1001, 0, UNSIGNED8, "ro"))
    hb = ODArray("Consumer heartbeat time", 0x1016)
    hb.add_member(_var("Number of entries", 0x1016, 0, UNSIGNED8, "ro", 1))
    hb.add_member(_var("Consumer heartbeat time 1", 0x1016, 1, UNSIGNED32))
    od.add_object(hb)
    od.add_object(_var("Producer heartbeat time", 0x1017, 0, UNSIGNED16))
    for n in range(2):
        for base, cob in ((0x1400, 0x200), (0x1800, 0x180)):
            rec = ODRecord(f"PDO communication {base + n:04X}", base + n)
            rec.add_member(_var("Highest sub-index", base + n, 0, UNSIGNED8, "ro", 5))
            rec.add_member(_var("COB-ID", base + n, 1, UNSIGNED32, "rw",
                                cob + 0x100 * n + node_id))
            rec.add_member(_var("Transmission type", base + n, 2, UNSIGNED8, "rw", 255))
            rec.add_member(_var("Inhibit time", base + n, 3, UNSIGNED16))
            rec.add_member(_var("Event timer", base + n, 5, UNSIGNED16))
            od.add_object(rec)
        for base in (0x1600, 0x1A00):
            rec = ODRecord(f"PDO mapping {base + n:04X}", base + n)
            rec.add_member(_var("Number of entries", base + n, 0, UNSIGNED8))
            for i in range(1, 9):
                rec.add_member(_var(f"Entry {i}", base + n, i, UNSIGNED32))
            od.add_object(rec)
    od.add_object(_var("Error code", 0x603F, 0, UNSIGNED16, "ro"))
    od.add_object(_var("Controlword", 0x6040, 0, UNSIGNED16))
    od.add_object(_var("Statusword", 0x6041, 0, UNSIGNED16, "ro", SW["switch on disabled"]))
    od.add_object(_var("Modes of operation", 0x6060, 0, INTEGER8))
    od.add_object(_var("Modes of operation display", 0x6061, 0, INTEGER8, "ro"))
    od.add_object(_var("Position actual value", 0x6064, 0, INTEGER32, "ro"))
    od.add_object(_var("Velocity actual value", 0x606C, 0, INTEGER32, "ro"))
    od.add_object(_var("Profile acceleration", 0x6083, 0, UNSIGNED32))
    od.add_object(_var("Profile deceleration", 0x6084, 0, UNSIGNED32))
    od.add_object(_var("Target velocity", 0x60FF, 0, INTEGER32))
    return od


_SIZES = {0x6040: "<H", 0x6041: "<H", 0x6060: "<b", 0x6061: "<b", 0x6064: "<i",
          0x606C: "<i", 0x60FF: "<i", 0x603F: "<H"}


class CiA402DriveEmulator:
    """One emulated drive on a python-can virtual channel.

    Args:
        channel: virtual bus channel name shared with the driver under test.
        node_id: CANopen node id.
        start_position: initial 0x6064, counts.
        velocity_time_constant_s: first-order lag of the velocity loop (0 = ideal), s.
        supported_modes: modes that 0x6060 accepts (others leave the display unchanged).
        max_lifetime_s: the physics thread stops itself after this, s.
    """

    def __init__(self, channel: str, node_id: int, *, start_position: int = 0,
                 velocity_time_constant_s: float = 0.0,
                 supported_modes: tuple[int, ...] = (3,), max_lifetime_s: float = 30.0) -> None:
        self.node_id = node_id
        self.network = canopen.Network()
        self.network.NOTIFIER_CYCLE = 0.05  # quick shutdown
        self.network.connect(interface="virtual", channel=channel, receive_own_messages=False)
        self.node = canopen.LocalNode(node_id, build_object_dictionary(node_id))
        self.network.add_node(self.node)
        self._lock = threading.RLock()
        self.state = "switch on disabled"
        self.mode = 0
        self.supported_modes = supported_modes
        self.controlword = 0
        self.target = 0
        self.velocity = 0.0
        self.position = float(start_position)
        self.error_code = 0
        self.tau = velocity_time_constant_s
        self.host_heartbeat_at: float | None = None
        self._consumer: tuple[int, float] | None = None  # (node id, timeout s)
        self._rpdo_subscribed: set[tuple[int, int]] = set()
        self._max_lifetime_s = max_lifetime_s
        self._stop = threading.Event()
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self.network.subscribe(0x80, self._on_sync)
        self._subscribe_rpdos()
        self._thread = threading.Thread(target=self._physics, name=f"cia402-{node_id}",
                                        daemon=True)

    # ---- control -------------------------------------------------------------------------
    def start(self) -> CiA402DriveEmulator:
        self._thread.start()
        self.node.nmt.send_command(0x82)  # reset communication: sends the boot-up message
        self.node.nmt.send_command(0x80)  # then PRE-OPERATIONAL, as a drive does on its own
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.node.nmt.stop_heartbeat()
        self.network.disconnect()

    def __enter__(self) -> CiA402DriveEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def inject_fault(self, code: int = 0x2310) -> None:
        """Enter Fault with an EMCY (default 0x2310: continuous over-current)."""
        with self._lock:
            self._fault(code)

    def stop_heartbeat(self) -> None:
        """Stop producing heartbeats (as if the drive's CAN side died)."""
        self.node.nmt.stop_heartbeat()

    @property
    def statusword(self) -> int:
        return SW[self.state]

    # ---- object dictionary hooks -------------------------------------------------------------
    def _on_read(self, index: int, subindex: int, od: ODVariable) -> int | None:
        with self._lock:
            if index == 0x6041:
                return self.statusword
            if index == 0x6061:
                return self.mode
            if index == 0x6064:
                return self._position_i32()
            if index == 0x606C:
                return round(self.velocity)
            if index == 0x603F:
                return self.error_code
        return None

    def _on_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
        with self._lock:
            if index == 0x6040:
                self._apply_controlword(struct.unpack("<H", data)[0])
            elif index == 0x60FF:
                self.target = struct.unpack("<i", data)[0]
            elif index == 0x6060:
                mode = struct.unpack("<b", data)[0]
                if mode in self.supported_modes:
                    self.mode = mode
            elif index == 0x1016 and subindex == 1:
                value = struct.unpack("<I", data)[0]
                self._consumer = ((value >> 16) & 0x7F, (value & 0xFFFF) / 1000.0) \
                    if value & 0xFFFF else None
                self.host_heartbeat_at = None
                if self._consumer:
                    self.network.subscribe(0x700 + self._consumer[0], self._on_host_heartbeat)
            elif index in (0x1400, 0x1401) and subindex == 1:
                self._subscribe_rpdo(index - 0x1400, struct.unpack("<I", data)[0])

    # ---- CiA 402 -------------------------------------------------------------------------------
    def _apply_controlword(self, cw: int) -> None:
        previous, self.controlword = self.controlword, cw
        state = self.state
        if state == "fault":
            if cw & 0x80 and not previous & 0x80:
                self.state = "switch on disabled"
                self.error_code = 0
                self.node.emcy.send(0x0000, 0x00)
            return
        if not cw & 0x02:  # disable voltage
            self.state = "switch on disabled"
        elif not cw & 0x04:  # quick stop
            self.state = "quick stop active" if state == "operation enabled" \
                else "switch on disabled"
        elif cw & 0x0F == 0x06:  # shutdown
            if state in ("switch on disabled", "switched on", "operation enabled"):
                self.state = "ready to switch on"
        elif cw & 0x0F == 0x07:  # switch on / disable operation
            if state in ("ready to switch on", "operation enabled"):
                self.state = "switched on"
        elif cw & 0x0F == 0x0F:  # enable operation
            if state in ("switched on", "ready to switch on", "quick stop active"):
                self.state = "operation enabled"

    def _fault(self, code: int) -> None:
        self.state = "fault"
        self.error_code = code
        self.target = 0
        self.node.emcy.send(code, 0x01)

    def _position_i32(self) -> int:
        return ((int(round(self.position)) + (1 << 31)) % (1 << 32)) - (1 << 31)

    # ---- PDOs ------------------------------------------------------------------------------
    def _raw(self, index: int, sub: int) -> int:
        data = self.node.get_data(index, sub)
        return int.from_bytes(data, "little")

    def _mapping(self, map_index: int) -> list[int]:
        n = self._raw(map_index, 0)
        return [self._raw(map_index, i) for i in range(1, n + 1)]

    def _subscribe_rpdos(self) -> None:
        for n in range(2):
            self._subscribe_rpdo(n, self._raw(0x1400 + n, 1))

    def _subscribe_rpdo(self, n: int, cob: int) -> None:
        if cob & 0x80000000 or (n, cob) in self._rpdo_subscribed:
            return
        self._rpdo_subscribed.add((n, cob))
        self.network.subscribe(cob & 0x7FF, lambda cid, data, ts, n=n: self._on_rpdo(n, data))

    def _on_rpdo(self, n: int, data: bytes) -> None:
        if self.node.nmt.state != "OPERATIONAL" or self._raw(0x1400 + n, 1) & 0x80000000:
            return
        offset = 0
        for entry in self._mapping(0x1600 + n):
            index, bits = entry >> 16, entry & 0xFF
            size = bits // 8
            chunk = bytes(data[offset : offset + size])
            offset += size
            if len(chunk) == size and index in (0x6040, 0x60FF):
                self._on_write(index, 0, None, chunk)  # type: ignore[arg-type]

    def _on_sync(self, can_id: int, data: bytes, timestamp: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        for n in range(2):
            cob = self._raw(0x1800 + n, 1)
            ttype = self._raw(0x1800 + n, 2)
            if cob & 0x80000000 or not 1 <= ttype <= 240:
                continue
            payload = bytearray()
            with self._lock:
                for entry in self._mapping(0x1A00 + n):
                    index = entry >> 16
                    fmt = _SIZES.get(index)
                    value = self._on_read(index, 0, None)  # type: ignore[arg-type]
                    if fmt is None or value is None:
                        payload += bytes((entry & 0xFF) // 8)
                    else:
                        payload += struct.pack(fmt, value)
            self.network.send_message(cob & 0x7FF, bytes(payload))

    def _on_host_heartbeat(self, can_id: int, data: bytes, timestamp: float) -> None:
        self.host_heartbeat_at = time.monotonic()

    # ---- physics -----------------------------------------------------------------------------
    def _physics(self) -> None:
        deadline = time.monotonic() + self._max_lifetime_s
        last = time.monotonic()
        while not self._stop.wait(0.002) and time.monotonic() < deadline:
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                consumer, seen = self._consumer, self.host_heartbeat_at
                if consumer and seen is not None and now - seen > consumer[1] \
                        and self.state != "fault":
                    self._fault(EMCY_HEARTBEAT)
                driving = self.state == "operation enabled" and self.mode == 3
                goal = float(self.target) if driving else 0.0
                if self.state == "fault":
                    self.velocity = 0.0
                elif self.tau > 0:
                    self.velocity += (goal - self.velocity) * min(1.0, dt / self.tau)
                else:
                    self.velocity = goal
                self.position += self.velocity * dt
