"""A CiA 402 servo drive on python-can's `virtual` bus, on `canopen.LocalNode` (SPEC 11, 11.1).

Written from CiA 402 / IEC 61800-7-201 (the power drive state machine, its controlword
commands and statusword bits, the option codes), independently of walker's driver: it shares
none of its code or tables. The object dictionary is built in code (the objects a
profile-velocity drive needs: identity, heartbeat producer/consumer, two RPDOs and two TPDOs
with their mapping records, controlword, statusword, modes, option codes, positions,
velocities, ramps, error code). The drive:

- runs the whole power state machine on controlword writes (SDO or RPDO): the transitions
  0..16 of the profile, and nothing else. A command that has no transition from the current
  state is ignored and recorded in `refused` (Shutdown in "quick stop active", say);
- evaluates each controlword as it is written (an ignored command is not remembered), and
  detects fault reset on the rising edge of bit 7;
- stops as the option codes say: quick stop 0x605A (0 power off at once; 1/5 profile
  deceleration 0x6084, 2/6 quick-stop deceleration 0x6085, 3/4/7/8 the current or voltage
  limit, modelled as 0x6085; 1..4 then fall back to "switch on disabled" by themselves,
  5..8 hold zero speed in "quick stop active"), shutdown 0x605B (transition 8: 0 power off,
  1 ramp on 0x6084 first), disable operation 0x605C (transition 5, the same choice) and fault
  reaction 0x605E (0 power off, 1 0x6084, 2 0x6085, 3/4 modelled as 0x6085, then "fault");
  a ramp rate of 0 is a step, this emulator's simplification;
- with the power stage off the motor is free: the wheel coasts down with
  `coast_time_constant_s`. Switching the power off while the wheel turns faster than
  `standstill_units` is recorded in `coast_events`;
- honours whatever PDO mapping the master writes (0x14xx/0x16xx/0x18xx/0x1Axx), sends its TPDOs
  on SYNC (transmission types 1..240) while NMT OPERATIONAL, and applies RPDOs on receipt;
- integrates velocity to position (counts, INTEGER32 wrap) in profile velocity mode when
  "operation enabled", with an optional first-order velocity lag after the ramp;
- produces heartbeats at 0x1017 and consumes the host heartbeat configured in 0x1016:01: on
  timeout it faults (EMCY 0x8130) and runs its fault reaction.

Local inputs and faults: `inject_fault(code)`, `quick_stop_input(active)` (the drive's own
quick-stop input: while active, bit 2 of every controlword reads 0), `apply_controlword(cw)`
(a command from another master or the drive's panel), `begin_self_test(s)` ("not ready to
switch on" for a while, as after a reset), `stop_heartbeat()`.
"""

from __future__ import annotations

import math
import struct
import threading
import time

import canopen
from canopen.objectdictionary import (
    INTEGER8,
    INTEGER16,
    INTEGER32,
    UNSIGNED8,
    UNSIGNED16,
    UNSIGNED32,
    ODArray,
    ODRecord,
    ODVariable,
)

NOT_READY = "not ready to switch on"
DISABLED = "switch on disabled"
READY = "ready to switch on"
SWITCHED_ON = "switched on"
ENABLED = "operation enabled"
QUICK_STOP = "quick stop active"
REACTION = "fault reaction active"
FAULT = "fault"

# Statusword per state (CiA 402: bits 0 ready, 1 switched on, 2 operation enabled, 3 fault,
# 4 voltage enabled, 5 quick stop (0 = active), 6 switch on disabled, 9 remote).
SW = {
    NOT_READY: 0x0200,
    DISABLED: 0x0240,
    READY: 0x0231,
    SWITCHED_ON: 0x0233,
    ENABLED: 0x0237,
    QUICK_STOP: 0x0217,
    REACTION: 0x021F,
    FAULT: 0x0208,
}

# (state, command) -> (next state, transition number), as in the profile's state diagram.
TRANSITIONS = {
    (DISABLED, "shutdown"): (READY, 2),
    (READY, "switch on"): (SWITCHED_ON, 3),
    (READY, "enable operation"): (ENABLED, 3),  # "switch on + enable operation": 3 then 4
    (SWITCHED_ON, "enable operation"): (ENABLED, 4),
    (ENABLED, "switch on"): (SWITCHED_ON, 5),  # "disable operation" has the same bits
    (SWITCHED_ON, "shutdown"): (READY, 6),
    (READY, "disable voltage"): (DISABLED, 7),
    (READY, "quick stop"): (DISABLED, 7),
    (ENABLED, "shutdown"): (READY, 8),
    (ENABLED, "disable voltage"): (DISABLED, 9),
    (SWITCHED_ON, "disable voltage"): (DISABLED, 10),
    (SWITCHED_ON, "quick stop"): (DISABLED, 10),
    (ENABLED, "quick stop"): (QUICK_STOP, 11),
    (QUICK_STOP, "disable voltage"): (DISABLED, 12),
    (FAULT, "fault reset"): (DISABLED, 15),
    (QUICK_STOP, "enable operation"): (ENABLED, 16),  # only with quick-stop codes 5..8
}
# Commands that ask for the state the drive is already in (or nothing at all there).
HOLD = {
    NOT_READY: {"disable voltage", "quick stop", "fault reset"},
    DISABLED: {"disable voltage", "quick stop", "fault reset"},
    READY: {"shutdown", "fault reset"},
    SWITCHED_ON: {"switch on", "fault reset"},
    ENABLED: {"enable operation", "fault reset"},
    QUICK_STOP: {"quick stop", "fault reset"},
    REACTION: {"disable voltage", "quick stop"},
    FAULT: {"disable voltage", "quick stop"},
}
EMCY_HEARTBEAT = 0x8130


def decode_command(cw: int, previous: int) -> str:
    """The device control command in a controlword (CiA 402 command table)."""
    if cw & 0x80 and not previous & 0x80:
        return "fault reset"
    if not cw & 0x02:
        return "disable voltage"
    if not cw & 0x04:
        return "quick stop"
    if not cw & 0x01:
        return "shutdown"
    return "enable operation" if cw & 0x08 else "switch on"


def _var(name: str, index: int, sub: int, dtype: int, access: str = "rw",
         default: int = 0) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type = dtype
    v.access_type = access
    v.default = default
    v.pdo_mappable = True
    return v


def build_object_dictionary(node_id: int) -> canopen.ObjectDictionary:
    """The emulated drive's object dictionary (option code defaults: see the class)."""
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
    od.add_object(_var("Statusword", 0x6041, 0, UNSIGNED16, "ro", SW[DISABLED]))
    od.add_object(_var("Quick stop option code", 0x605A, 0, INTEGER16, "rw", 2))
    od.add_object(_var("Shutdown option code", 0x605B, 0, INTEGER16, "rw", 0))
    od.add_object(_var("Disable operation option code", 0x605C, 0, INTEGER16, "rw", 1))
    od.add_object(_var("Fault reaction option code", 0x605E, 0, INTEGER16, "rw", 2))
    od.add_object(_var("Modes of operation", 0x6060, 0, INTEGER8))
    od.add_object(_var("Modes of operation display", 0x6061, 0, INTEGER8, "ro"))
    od.add_object(_var("Position actual value", 0x6064, 0, INTEGER32, "ro"))
    od.add_object(_var("Velocity actual value", 0x606C, 0, INTEGER32, "ro"))
    od.add_object(_var("Profile acceleration", 0x6083, 0, UNSIGNED32))
    od.add_object(_var("Profile deceleration", 0x6084, 0, UNSIGNED32))
    od.add_object(_var("Quick stop deceleration", 0x6085, 0, UNSIGNED32))
    od.add_object(_var("Target velocity", 0x60FF, 0, INTEGER32))
    return od


_SIZES = {0x6040: "<H", 0x6041: "<H", 0x6060: "<b", 0x6061: "<b", 0x6064: "<i",
          0x606C: "<i", 0x60FF: "<i", 0x603F: "<H"}
# Objects kept as attributes of the emulator: index -> (attribute, struct format).
_SETTINGS = {0x605A: ("quick_stop_option_code", "<h"), 0x605B: ("shutdown_option_code", "<h"),
             0x605C: ("disable_operation_option_code", "<h"),
             0x605E: ("fault_reaction_option_code", "<h"),
             0x6083: ("profile_acceleration", "<I"), 0x6084: ("profile_deceleration", "<I"),
             0x6085: ("quick_stop_deceleration", "<I")}


class CiA402DriveEmulator:
    """One emulated drive on a python-can virtual channel.

    Args:
        channel: virtual bus channel name shared with the driver under test.
        node_id: CANopen node id.
        start_position: initial 0x6064, counts.
        velocity_time_constant_s: first-order lag of the velocity loop (0 = ideal), s.
        supported_modes: modes that 0x6060 accepts (others leave the display unchanged).
        coast_time_constant_s: how fast a free (unpowered) wheel slows down, s.
        standstill_units: |velocity| below this is standstill, velocity units.
        self_test_s: time in "not ready to switch on" after `start()`, s.
        max_lifetime_s: the physics thread stops itself after this, s.

    Defaults of the option codes are 605A = 2, 605B = 0, 605C = 1, 605E = 2; ramps 0 (steps).

    Attributes:
        state_history: (monotonic time, state, transition number) for every state change.
        refused: (state, controlword) of every command that had no transition from its state.
        coast_events: (state left, velocity) whenever the power stage went off while moving.
    """

    def __init__(self, channel: str, node_id: int, *, start_position: int = 0,
                 velocity_time_constant_s: float = 0.0, supported_modes: tuple[int, ...] = (3,),
                 coast_time_constant_s: float = 1.0, standstill_units: float = 1.0,
                 self_test_s: float = 0.0, max_lifetime_s: float = 30.0) -> None:
        self.node_id = node_id
        self.network = canopen.Network()
        self.network.NOTIFIER_CYCLE = 0.05  # quick shutdown
        self.network.connect(interface="virtual", channel=channel, receive_own_messages=False)
        self.node = canopen.LocalNode(node_id, build_object_dictionary(node_id))
        self.network.add_node(self.node)
        self._lock = threading.RLock()
        self.state = DISABLED
        self.state_history: list[tuple[float, str, int]] = []
        self.refused: list[tuple[str, int]] = []
        self.coast_events: list[tuple[str, float]] = []
        self.mode = 0
        self.supported_modes = supported_modes
        self.controlword = 0
        self.target = 0
        self.demand = 0.0  # velocity after the ramp generator
        self.velocity = 0.0
        self.position = float(start_position)
        self.error_code = 0
        self.quick_stop_option_code = 2
        self.shutdown_option_code = 0
        self.disable_operation_option_code = 1
        self.fault_reaction_option_code = 2
        self.profile_acceleration = 0
        self.profile_deceleration = 0
        self.quick_stop_deceleration = 0
        self.tau = velocity_time_constant_s
        self.coast_tau = coast_time_constant_s
        self.standstill = standstill_units
        self.host_heartbeat_at: float | None = None
        self._pending: tuple[str, int] | None = None  # a stop ramp before transition 5 or 8
        self._quick_stop_input = False
        self._self_test_until = 0.0
        self._self_test_s = self_test_s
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
        if self._self_test_s > 0:
            self.begin_self_test(self._self_test_s)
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
        """A drive fault with an EMCY (default 0x2310: continuous over-current)."""
        with self._lock:
            self._fault(code)

    def quick_stop_input(self, active: bool = True) -> None:
        """The drive's own quick-stop input (a wired stop button): while active, bit 2 of
        every controlword reads 0. Activating it applies quick stop at once."""
        with self._lock:
            self._quick_stop_input = active
            if active:
                self._apply(self.controlword & ~0x04, self.controlword)

    def apply_controlword(self, cw: int) -> None:
        """A controlword from another master or the drive's panel (same state machine)."""
        with self._lock:
            self._apply_controlword(cw)

    def begin_self_test(self, duration_s: float) -> None:
        """"Not ready to switch on" for `duration_s` (transition 0), then transition 1."""
        with self._lock:
            self._power_off()
            self._enter(NOT_READY, 0)
            self._self_test_until = time.monotonic() + duration_s

    def stop_heartbeat(self) -> None:
        """Stop producing heartbeats (as if the drive's CAN side died)."""
        self.node.nmt.stop_heartbeat()

    @property
    def statusword(self) -> int:
        return SW[self.state]

    @property
    def powered(self) -> bool:
        """Whether the power stage controls the motor (otherwise the wheel is free)."""
        if self.state in (ENABLED, QUICK_STOP):
            return True
        return self.state == REACTION and self.fault_reaction_option_code != 0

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
            if index in _SETTINGS:
                return int(getattr(self, _SETTINGS[index][0]))
        return None

    def _on_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
        with self._lock:
            if index == 0x6040:
                self._apply_controlword(struct.unpack("<H", data)[0])
            elif index == 0x60FF:
                self.target = struct.unpack("<i", data)[0]
            elif index in _SETTINGS:
                name, fmt = _SETTINGS[index]
                setattr(self, name, struct.unpack(fmt, data)[0])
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

    # ---- CiA 402 power state machine --------------------------------------------------------
    def _apply_controlword(self, cw: int) -> None:
        previous, self.controlword = self.controlword, cw
        effective = cw & ~0x04 if self._quick_stop_input else cw
        self._apply(effective, previous)

    def _apply(self, cw: int, previous: int) -> None:
        state, command = self.state, decode_command(cw, previous)
        if state == ENABLED and self._pending is not None:
            if self._retarget_pending(command):
                return
        if command in HOLD[state]:
            return
        move = TRANSITIONS.get((state, command))
        if move is None or (move[1] == 16 and not 5 <= self.quick_stop_option_code <= 8):
            self.refused.append((state, cw))
            return
        self._transition(*move)

    def _retarget_pending(self, command: str) -> bool:
        """A command during a stop ramp: True when it only changes where the ramp ends."""
        if command == "fault reset":
            return True
        if command == "enable operation":
            self._pending = None  # back to driving: the ramp is cancelled
            return True
        if command in ("switch on", "shutdown"):
            target, number = TRANSITIONS[(ENABLED, command)]
            self._pending = (target, number)
            return True
        self._pending = None
        return False

    def _transition(self, target: str, number: int) -> None:
        if number in (5, 8):  # disable operation / shutdown: option code 605C / 605B
            code = self.disable_operation_option_code if number == 5 \
                else self.shutdown_option_code
            if code == 1:
                self._pending = (target, number)  # ramp down first (physics thread)
                return
        if number == 11 and self.quick_stop_option_code == 0:
            self._power_off()
            self._enter(DISABLED, 11)
            return
        if target not in (ENABLED, QUICK_STOP):
            self._power_off()
        if target == ENABLED:
            self.demand = self.velocity  # the ramp starts from where the wheel is
        if number == 15:
            self.error_code = 0
            self.node.emcy.send(0x0000, 0x00)
        self._enter(target, number)

    def _enter(self, state: str, number: int) -> None:
        self._pending = None
        self.state = state
        self.state_history.append((time.monotonic(), state, number))

    def _power_off(self) -> None:
        if self.powered and abs(self.velocity) > self.standstill:
            self.coast_events.append((self.state, self.velocity))

    def _fault(self, code: int) -> None:
        """Transition 13: the fault reaction (605E), then "fault" (transition 14)."""
        if self.state in (REACTION, FAULT):
            return
        moving = self.powered
        self.error_code = code
        self.node.emcy.send(code, 0x01)
        if self.fault_reaction_option_code == 0 or not moving:
            self._power_off()
        self._enter(REACTION, 13)
        if self.fault_reaction_option_code == 0 or not moving:
            self._enter(FAULT, 14)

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
    def _ramp(self) -> tuple[float, float]:
        """(goal velocity, ramp rate in units/s², 0 = step) of the ramp generator now."""
        if self.state == QUICK_STOP:
            slow = self.quick_stop_option_code in (1, 5)
            return 0.0, float(self.profile_deceleration if slow else self.quick_stop_deceleration)
        if self.state == REACTION:
            slow = self.fault_reaction_option_code == 1
            return 0.0, float(self.profile_deceleration if slow else self.quick_stop_deceleration)
        if self._pending is not None or self.mode != 3:
            return 0.0, float(self.profile_deceleration)
        goal = float(self.target)
        speeding_up = abs(goal) > abs(self.demand) and goal * self.demand >= 0
        return goal, float(self.profile_acceleration if speeding_up
                           else self.profile_deceleration)

    def _drive(self, dt: float) -> None:
        """One step with the power stage on: ramp, velocity loop, then any stop completed."""
        goal, rate = self._ramp()
        step = rate * dt if rate > 0 else math.inf
        self.demand += max(-step, min(step, goal - self.demand))
        if self.tau > 0:
            self.velocity += (self.demand - self.velocity) * min(1.0, dt / self.tau)
        else:
            self.velocity = self.demand
        stopping = self.state in (QUICK_STOP, REACTION) or self._pending is not None
        if not stopping or self.demand != 0.0 or abs(self.velocity) > self.standstill:
            return
        self.velocity = 0.0
        if self.state == REACTION:
            self._enter(FAULT, 14)
        elif self.state == QUICK_STOP and 1 <= self.quick_stop_option_code <= 4:
            self._enter(DISABLED, 12)
        elif self._pending is not None:
            self._enter(*self._pending)

    def _coast(self, dt: float) -> None:
        """One step with the power stage off: the free wheel slows down on its own."""
        self.velocity *= math.exp(-dt / self.coast_tau) if self.coast_tau > 0 else 0.0
        if abs(self.velocity) <= self.standstill:
            self.velocity = 0.0
        self.demand = self.velocity

    def _physics(self) -> None:
        deadline = time.monotonic() + self._max_lifetime_s
        last = time.monotonic()
        while not self._stop.wait(0.002) and time.monotonic() < deadline:
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                consumer, seen = self._consumer, self.host_heartbeat_at
                if consumer and seen is not None and now - seen > consumer[1]:
                    self._fault(EMCY_HEARTBEAT)
                if self.state == NOT_READY and now >= self._self_test_until:
                    self._enter(DISABLED, 1)
                if self.powered:
                    self._drive(dt)
                else:
                    self._coast(dt)
                self.position += self.velocity * dt
