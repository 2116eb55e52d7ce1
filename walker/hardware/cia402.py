"""Rear-wheel servo drives over CANopen, CiA 402 profile velocity mode (SPEC 11).

One CANopen node per wheel, through `canopen` on a `python-can` bus (SocketCAN `can0` on the
robot, the `virtual` interface in the tests). Objects used (CiA 301 / CiA 402 standard indices,
accessed by expedited SDO with explicit little-endian packing, so no EDS is needed):

    0x1016:01 U32  consumer heartbeat time: (host node id << 16) | timeout ms  (the watchdog)
    0x1017:00 U16  producer heartbeat time, ms
    0x1400/0x1600  RPDO1: controlword 0x6040 (U16) + target velocity 0x60FF (I32), type 255
    0x1800/0x1A00  TPDO1: statusword 0x6041 (U16) + position actual 0x6064 (I32), type 1 (SYNC)
    0x1801/0x1A01  TPDO2: velocity actual 0x606C (I32), type 1 (SYNC)
    0x6060:00 I8   modes of operation = 3 (profile velocity); 0x6061 display is checked
    0x605A:00 I16  quick stop option code (default 2: quick-stop ramp, then switch on disabled)
    0x605B:00 I16  shutdown option code (default 1: profile deceleration ramp, then power off)
    0x6083/0x6084  profile acceleration / deceleration (optional)
    0x6085:00 U32  quick stop deceleration (optional)

Sequence: `open()` puts each node in PRE-OPERATIONAL, checks it answers, sets its heartbeat,
mode 3, the option codes and ramps and the PDO mapping, then starts it (NMT OPERATIONAL) and
produces SYNC every `sync_period_s`, so both wheels are sampled at the same instant.

`enable()` sets the target velocity to 0 and walks each drive to "operation enabled" from
whatever state it is in, along the transitions of CiA 402 / IEC 61800-7-201 (the path canopen's
`BaseNode402` takes; SPEC 11.1, resolution 4), confirming each on the statusword:

    not ready to switch on -> (1, by itself)        fault reaction active -> (14, by itself)
    fault --0x0000, then 0x0080 (rising edge: fault reset, 15)--> switch on disabled
    quick stop active --(its ramp to standstill first) 0x0000 (disable voltage, 12)--> switch
        on disabled; a drive that falls back to switch on disabled by itself is followed there
    switch on disabled --0x0006 (shutdown, 2)--> ready to switch on --0x0007 (switch on, 3)-->
        switched on --0x000F (enable operation, 4)--> operation enabled

`command_wheels()` sends RPDO1. `disable()` stops in a controlled way (resolution 5): quick stop
(0x0002, transition 11) goes to both drives at once; each decelerates on its quick-stop ramp and,
with quick-stop option codes 1..4, falls back to "switch on disabled" by itself at standstill
(12); with codes 5..8 it holds zero speed, and walker sends disable voltage (12) once velocity
actual (0x606C) shows standstill. The power stage goes off only at standstill; a drive still
turning after `stop_timeout_s` is left on its ramp and reported. The shutdown option code 1
makes a Shutdown from "operation enabled" (transition 8, which walker does not send while
moving) ramp down before it switches the power off too.

Faults (`fault()`): statusword bit 3 (with the last EMCY error code), a drive heartbeat older than
`heartbeat_timeout_s`, an NMT state other than OPERATIONAL, a drive that left "operation
enabled" while walker has it enabled (its own quick-stop input, say), or no TPDO for
`process_data_timeout_s`.

Watchdog: `set_watchdog(t)` makes each drive consume the host's heartbeat with timeout t; the
host's heartbeat is sent from `command_wheels()` itself (not from a timer thread), so a stalled
control loop, not only a dead process, trips the drives' heartbeat-error reaction.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from walker.errors import ConfigError, HardwareError
from walker.hardware._deps import device_library
from walker.hardware.interfaces import EncoderReading
from walker.hardware.odometry import EncoderUnwrapper

MODE_PROFILE_VELOCITY = 3
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_FAULT_RESET = 0x0080
SW_FAULT = 0x0008

# The step towards "operation enabled" from each state (CiA 402 state machine): controlword,
# command name, transition number, the state it leads to.
_ENABLE_STEPS = {
    "switch on disabled": (CW_SHUTDOWN, "shutdown", 2, "ready to switch on"),
    "ready to switch on": (CW_SWITCH_ON, "switch on", 3, "switched on"),
    "switched on": (CW_ENABLE_OPERATION, "enable operation", 4, "operation enabled"),
    "quick stop active": (CW_DISABLE_VOLTAGE, "disable voltage", 12, "switch on disabled"),
    "fault": (CW_FAULT_RESET, "fault reset", 15, "switch on disabled"),
}
# States the drive leaves by itself: transitions 1 and 14.
_AUTOMATIC = {"not ready to switch on": "switch on disabled", "fault reaction active": "fault"}
_MAX_STEPS = 10  # the longest path (fault reaction active) takes 5

_NMT_OPERATIONAL = 0x05
_NMT_NAMES = {0x00: "BOOT-UP", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}


def cia402_state(statusword: int) -> str:
    """Name of the CiA 402 power state encoded in a statusword (CiA 402 table of bit masks)."""
    if statusword & 0x4F == 0x00:
        return "not ready to switch on"
    if statusword & 0x4F == 0x40:
        return "switch on disabled"
    if statusword & 0x6F == 0x21:
        return "ready to switch on"
    if statusword & 0x6F == 0x23:
        return "switched on"
    if statusword & 0x6F == 0x27:
        return "operation enabled"
    if statusword & 0x6F == 0x07:
        return "quick stop active"
    if statusword & 0x4F == 0x0F:
        return "fault reaction active"
    if statusword & 0x4F == 0x08:
        return "fault"
    return "unknown"


@dataclass(frozen=True)
class CiA402Wheel:
    """One wheel's drive.

    Attributes:
        node_id: CANopen node id, 1..127.
        counts_per_rev: position counts (0x6064) per wheel revolution, gearing included.
        velocity_units_per_rev_s: 0x60FF/0x606C units for one wheel revolution per second;
            None means counts per second (the common default).
        direction: +1 or -1 so that positive rolls the robot forward (mirrored motors).
    """

    node_id: int
    counts_per_rev: float
    velocity_units_per_rev_s: float | None = None
    direction: int = 1

    def __post_init__(self) -> None:
        if not (isinstance(self.node_id, int) and 1 <= self.node_id <= 127):
            raise ConfigError(f"cia402 node_id must be 1..127, got {self.node_id!r}")
        if not self.counts_per_rev > 0:
            raise ConfigError(f"cia402 counts_per_rev must be > 0, got {self.counts_per_rev!r}")
        if self.direction not in (1, -1):
            raise ConfigError(f"cia402 direction must be 1 or -1, got {self.direction!r}")

    @property
    def velocity_units_per_radps(self) -> float:
        per_rev_s = self.velocity_units_per_rev_s or self.counts_per_rev
        return per_rev_s / (2.0 * math.pi)


@dataclass(frozen=True)
class CiA402Settings:
    """Bus and timing settings.

    Attributes:
        interface, channel, bitrate: python-can bus (bitrate None leaves it to the interface).
        host_node_id: node id of this computer's heartbeat (for the drives' watchdog).
        heartbeat_period_s: drive heartbeat period written to 0x1017, s.
        heartbeat_timeout_s: drive heartbeat older than this is a fault, s.
        sync_period_s: SYNC period (TPDO sampling), s.
        produce_sync: False when another master on the bus already produces SYNC.
        process_data_timeout_s: no TPDO for this long is a fault, s.
        state_timeout_s: wait per state-machine transition, s.
        stop_timeout_s: wait for standstill after quick stop (and for a drive's own ramp or
            fault reaction before `enable()` goes on), s.
        standstill_radps: wheel speed below which a drive is at standstill, rad/s.
        profile_acceleration, profile_deceleration: 0x6083/0x6084 in drive units, or None.
        quick_stop_deceleration: 0x6085 in drive units, or None (the drive's own).
        quick_stop_option_code: 0x605A, 1..8 (1..4 fall back to switch on disabled after the
            ramp, 5..8 hold zero speed in quick stop active), or None to keep the drive's.
        shutdown_option_code: 0x605B, 0 (power off at once) or 1 (ramp first), or None.
    """

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int | None = 1_000_000
    host_node_id: int = 127
    heartbeat_period_s: float = 0.1
    heartbeat_timeout_s: float = 0.35
    sync_period_s: float = 0.01
    produce_sync: bool = True
    process_data_timeout_s: float = 0.1
    state_timeout_s: float = 0.5
    stop_timeout_s: float = 2.0
    standstill_radps: float = 0.05
    profile_acceleration: int | None = None
    profile_deceleration: int | None = None
    quick_stop_deceleration: int | None = None
    quick_stop_option_code: int | None = 2
    shutdown_option_code: int | None = 1

    def __post_init__(self) -> None:
        for name in ("heartbeat_period_s", "heartbeat_timeout_s", "sync_period_s",
                     "process_data_timeout_s", "state_timeout_s", "stop_timeout_s",
                     "standstill_radps"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"cia402.{name} must be > 0, got {getattr(self, name)!r}")
        if self.heartbeat_timeout_s <= self.heartbeat_period_s:
            raise ConfigError("cia402.heartbeat_timeout_s must exceed heartbeat_period_s")
        if self.quick_stop_option_code not in (None, *range(1, 9)):
            raise ConfigError("cia402.quick_stop_option_code must be 1..8 (0 would switch the "
                              "power off at once and let the wheels coast), got "
                              f"{self.quick_stop_option_code!r}")
        if self.shutdown_option_code not in (None, 0, 1):
            raise ConfigError("cia402.shutdown_option_code must be 0 or 1, got "
                              f"{self.shutdown_option_code!r}")


@dataclass
class _NodeState:
    """What the bus callbacks have seen of one node (written by the notifier thread)."""

    wheel: CiA402Wheel
    label: str
    node: Any = None
    statusword: int | None = None
    position: int | None = None
    velocity: int | None = None
    pdo_stamp: float | None = None
    heartbeat_stamp: float | None = None
    nmt_state: int | None = None
    emcy_code: int | None = None
    unwrap: EncoderUnwrapper = field(default_factory=EncoderUnwrapper)
    controlword: int = CW_SHUTDOWN
    enabled_at: float | None = None

    @property
    def where(self) -> str:
        return f"CiA 402 {self.label} drive (node {self.wheel.node_id})"


class CiA402Drive:
    """Left and right CiA 402 drives (a `WheelDrive`).

    Args:
        left, right: the two wheels' drives.
        settings: bus and timing settings.
    """

    def __init__(self, left: CiA402Wheel, right: CiA402Wheel,
                 settings: CiA402Settings | None = None) -> None:
        if left.node_id == right.node_id:
            raise ConfigError(f"cia402 left and right drives share node id {left.node_id}")
        self.settings = settings or CiA402Settings()
        self._nodes = (_NodeState(left, "left"), _NodeState(right, "right"))
        self._network: Any = None
        self._sdo_errors: tuple[type[BaseException], ...] = ()
        self._lock = threading.Lock()
        self._enabled = False
        self._watchdog_s = 0.0
        self._last_host_heartbeat = 0.0

    # ---- lifecycle -------------------------------------------------------------------------
    def open(self) -> None:
        """Connect, configure both nodes (mode 3, heartbeat, PDOs), start them and SYNC.

        Raises:
            HardwareError: the bus cannot be opened or a node does not answer or refuses.
        """
        if self._network is not None:
            return
        device_library("can", "python-can", "CiA 402 wheel drives")
        canopen = device_library("canopen", "canopen", "CiA 402 wheel drives")
        s = self.settings
        self._sdo_errors = (canopen.SdoAbortedError, canopen.SdoCommunicationError)
        network = canopen.Network()
        network.NOTIFIER_CYCLE = 0.1  # the receive thread's poll: bounds close(), costs nothing
        kwargs: dict[str, Any] = {"interface": s.interface, "channel": s.channel}
        if s.bitrate is not None:
            kwargs["bitrate"] = s.bitrate
        try:
            network.connect(**kwargs)
        except Exception as exc:  # noqa: BLE001 - python-can raises per-backend types
            raise HardwareError(f"CiA 402 drives: cannot open CAN {s.interface}:{s.channel}: "
                                f"{exc}; is the interface up (ip link set can0 up)?") from None
        self._network = network
        try:
            for ns in self._nodes:
                self._configure_node(canopen, ns)
            for ns in self._nodes:
                ns.node.nmt.state = "OPERATIONAL"
            if s.produce_sync:
                network.sync.start(s.sync_period_s)
            self._wait_process_data()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Stop the motors (best effort, `disable()` if enabled), stop the PDOs, disconnect."""
        if self._network is None:
            return
        if self._enabled:
            _best_effort(self.disable)
        network, self._network = self._network, None
        self._enabled = False
        for ns in self._nodes:
            if ns.node is not None:
                # Quick stop is safe in every state: a ramp from "operation enabled", no-op
                # where the power is already off.
                _best_effort(self._send_rpdo, ns, CW_QUICK_STOP, 0, network)
                _best_effort(setattr, ns.node.nmt, "state", "PRE-OPERATIONAL")
        _best_effort(network.sync.stop)
        _best_effort(network.disconnect)

    def __enter__(self) -> CiA402Drive:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- power state -----------------------------------------------------------------------
    def enable(self) -> None:
        """Target 0, then each drive to "operation enabled" from whatever state it is in.

        Raises:
            HardwareError: a drive does not take a transition in time (module doc).
        """
        self._require_open()
        self._feed_host_heartbeat(force=True)
        for ns in self._nodes:
            self._sdo_write(ns, 0x60FF, 0, "<i", 0)  # no stale target when the power comes on
            self._walk_to_enabled(ns)
            ns.controlword = CW_ENABLE_OPERATION
            ns.enabled_at = time.monotonic()
        self._enabled = True

    def disable(self) -> None:
        """Quick stop on both drives, power off at standstill (module doc).

        Raises:
            HardwareError: a drive did not answer, or still turns after `stop_timeout_s`.
        """
        self._enabled = False
        network = self._network
        if network is None:
            return
        errors, stopping = [], []
        for ns in self._nodes:  # both at once, so that the wheels stop together
            ns.controlword = CW_QUICK_STOP
            try:
                self._send_rpdo(ns, CW_QUICK_STOP, 0, network)
                stopping.append(ns)
            except HardwareError as exc:
                errors.append(str(exc))
        for ns in stopping:
            try:
                self._sdo_write(ns, 0x6040, 0, "<H", CW_QUICK_STOP)  # confirmed by the drive
                self._finish_stop(ns)
            except HardwareError as exc:
                errors.append(str(exc))
        if errors:
            raise HardwareError("; ".join(errors))

    # ---- cyclic ----------------------------------------------------------------------------
    def command_wheels(self, left_radps: float, right_radps: float) -> None:
        """Send both target velocities (rad/s, positive forward) in RPDO1.

        Raises:
            HardwareError: not enabled, a drive faulted or the bus failed.
        """
        network = self._require_open()
        if not self._enabled:
            raise HardwareError("CiA 402 drives: command before enable()")
        problem = self.fault()
        if problem is not None:
            raise HardwareError(problem)
        if not (math.isfinite(left_radps) and math.isfinite(right_radps)):
            raise HardwareError(f"CiA 402 drives: non-finite wheel command "
                                f"({left_radps}, {right_radps})")
        self._feed_host_heartbeat()
        for ns, radps in zip(self._nodes, (left_radps, right_radps), strict=True):
            w = ns.wheel
            units = round(radps * w.direction * w.velocity_units_per_radps)
            self._send_rpdo(ns, ns.controlword, max(-(1 << 31), min((1 << 31) - 1, units)),
                            network)

    def read_encoders(self) -> EncoderReading:
        """Wheel angles (rad, continuous) from the last TPDO1 of each drive.

        Raises:
            HardwareError: no position received yet.
        """
        with self._lock:
            values = []
            stamps = []
            for ns in self._nodes:
                if ns.position is None or ns.pdo_stamp is None:
                    raise HardwareError(f"CiA 402 {ns.label} drive (node {ns.wheel.node_id}): "
                                        "no position received yet")
                count = ns.unwrap.update(ns.position)
                values.append(count * ns.wheel.direction * 2.0 * math.pi / ns.wheel.counts_per_rev)
                stamps.append(ns.pdo_stamp)
        return EncoderReading(left_rad=values[0], right_rad=values[1], stamp_s=max(stamps))

    def wheel_velocities(self) -> tuple[float, float] | None:
        """Velocity actual (0x606C) of both wheels, rad/s, or None before the first TPDO2."""
        out = []
        for ns in self._nodes:
            if ns.velocity is None:
                return None
            out.append(ns.velocity * ns.wheel.direction / ns.wheel.velocity_units_per_radps)
        return out[0], out[1]

    def fault(self) -> str | None:
        """The first active fault of either drive (see module doc), or None."""
        if self._network is None:
            return "CiA 402 drives: not open"
        now = time.monotonic()
        s = self.settings
        for ns in self._nodes:
            where = f"CiA 402 {ns.label} drive (node {ns.wheel.node_id})"
            if ns.heartbeat_stamp is None or now - ns.heartbeat_stamp > s.heartbeat_timeout_s:
                age = "never received" if ns.heartbeat_stamp is None else \
                    f"last one {now - ns.heartbeat_stamp:.2f} s ago"
                return f"{where}: heartbeat lost ({age})"
            if ns.nmt_state != _NMT_OPERATIONAL:
                name = _NMT_NAMES.get(ns.nmt_state or 0, f"0x{ns.nmt_state:02X}")
                return f"{where}: NMT state {name}, expected OPERATIONAL"
            if ns.statusword is not None and ns.statusword & SW_FAULT:
                code = f", error code 0x{ns.emcy_code:04X}" if ns.emcy_code else ""
                return (f"{where}: drive fault ({cia402_state(ns.statusword)}, statusword "
                        f"0x{ns.statusword:04X}{code})")
            left = self._left_operation_enabled(ns)
            if left is not None:
                return f"{where}: {left}"
            if s.produce_sync and (ns.pdo_stamp is None
                                   or now - ns.pdo_stamp > s.process_data_timeout_s):
                return f"{where}: no process data (TPDO) for {s.process_data_timeout_s:.2f} s"
        return None

    def _left_operation_enabled(self, ns: _NodeState) -> str | None:
        """What an enabled drive's latest TPDO says when it is no longer "operation enabled"."""
        if not self._enabled or ns.enabled_at is None or ns.statusword is None:
            return None
        # A TPDO sampled before enable() finished may still be on its way: judge only later ones.
        fresh_after = ns.enabled_at + max(3 * self.settings.sync_period_s, 0.05)
        if ns.pdo_stamp is None or ns.pdo_stamp < fresh_after:
            return None
        state = cia402_state(ns.statusword)
        if state == "operation enabled":
            return None
        return (f"in '{state}' (statusword 0x{ns.statusword:04X}) while enabled, expected "
                "'operation enabled'")

    def set_watchdog(self, timeout_s: float) -> None:
        """Drives fault (and stop) when `command_wheels` stops for `timeout_s` s; 0 disables.

        Written to 0x1016:01 of each drive with 1 ms resolution.
        """
        if not (timeout_s >= 0 and math.isfinite(timeout_s)):
            raise HardwareError(f"CiA 402 watchdog timeout must be >= 0 s, got {timeout_s}")
        self._require_open()
        ms = min(0xFFFF, round(timeout_s * 1000.0))
        value = (self.settings.host_node_id << 16) | ms if ms else 0
        for ns in self._nodes:
            self._sdo_write(ns, 0x1016, 1, "<I", value)
        self._watchdog_s = ms / 1000.0
        self._feed_host_heartbeat(force=True)

    # ---- internals -------------------------------------------------------------------------
    def _require_open(self) -> Any:
        if self._network is None:
            raise HardwareError("CiA 402 drives: not open")
        return self._network

    def _configure_node(self, canopen: Any, ns: _NodeState) -> None:
        s = self.settings
        node_id = ns.wheel.node_id
        node = canopen.RemoteNode(node_id, canopen.ObjectDictionary())
        self._network.add_node(node)
        ns.node = node
        net = self._network
        net.subscribe(0x700 + node_id, lambda cid, data, ts, ns=ns: self._on_heartbeat(ns, data))
        net.subscribe(0x080 + node_id, lambda cid, data, ts, ns=ns: self._on_emcy(ns, data))
        net.subscribe(0x180 + node_id, lambda cid, data, ts, ns=ns: self._on_tpdo1(ns, data))
        net.subscribe(0x280 + node_id, lambda cid, data, ts, ns=ns: self._on_tpdo2(ns, data))
        node.nmt.state = "PRE-OPERATIONAL"
        self._sdo_read(ns, 0x6041, 0, "<H")  # is anybody there?
        self._sdo_write(ns, 0x1017, 0, "<H", round(s.heartbeat_period_s * 1000))
        self._sdo_write(ns, 0x6060, 0, "<b", MODE_PROFILE_VELOCITY)
        mode = self._sdo_read(ns, 0x6061, 0, "<b")
        if mode != MODE_PROFILE_VELOCITY:
            raise HardwareError(f"CiA 402 {ns.label} drive (node {node_id}) reports mode {mode} "
                                "after selecting profile velocity (3); is the mode supported?")
        if s.profile_acceleration is not None:
            self._sdo_write(ns, 0x6083, 0, "<I", s.profile_acceleration)
        if s.profile_deceleration is not None:
            self._sdo_write(ns, 0x6084, 0, "<I", s.profile_deceleration)
        if s.quick_stop_deceleration is not None:
            self._sdo_write(ns, 0x6085, 0, "<I", s.quick_stop_deceleration)
        for index, key, code in ((0x605A, "quick_stop_option_code", s.quick_stop_option_code),
                                 (0x605B, "shutdown_option_code", s.shutdown_option_code)):
            if code is not None:
                self._write_option_code(ns, index, key, code)
        self._map_pdo(ns, 0x1400, 0x1600, 0x200 + node_id, 255,
                      ((0x6040, 0, 16), (0x60FF, 0, 32)))
        self._map_pdo(ns, 0x1800, 0x1A00, 0x180 + node_id, 1, ((0x6041, 0, 16), (0x6064, 0, 32)))
        self._map_pdo(ns, 0x1801, 0x1A01, 0x280 + node_id, 1, ((0x606C, 0, 32),))

    def _map_pdo(self, ns: _NodeState, comm: int, mapping: int, cob_id: int, trans_type: int,
                 entries: tuple[tuple[int, int, int], ...]) -> None:
        """CiA 301 remapping: invalidate, clear, write entries, set count, type, re-validate."""
        self._sdo_write(ns, comm, 1, "<I", cob_id | 0x80000000)
        self._sdo_write(ns, mapping, 0, "<B", 0)
        for i, (index, sub, bits) in enumerate(entries, start=1):
            self._sdo_write(ns, mapping, i, "<I", (index << 16) | (sub << 8) | bits)
        self._sdo_write(ns, mapping, 0, "<B", len(entries))
        self._sdo_write(ns, comm, 2, "<B", trans_type)
        self._sdo_write(ns, comm, 1, "<I", cob_id)

    def _wait_process_data(self) -> None:
        s = self.settings
        # A heartbeat confirms the OPERATIONAL state only one heartbeat period after the start.
        deadline = time.monotonic() + max(0.5, 2 * s.heartbeat_timeout_s)

        def ready(ns: _NodeState) -> bool:
            return ns.nmt_state == _NMT_OPERATIONAL and (ns.position is not None
                                                         or not s.produce_sync)
        while time.monotonic() < deadline:
            if all(ready(ns) for ns in self._nodes):
                return
            time.sleep(0.005)
        missing = [f"{ns.label} (node {ns.wheel.node_id})" for ns in self._nodes
                   if not ready(ns)]
        raise HardwareError("CiA 402 drives: no OPERATIONAL heartbeat or no process data from "
                            + ", ".join(missing) + " after start")

    def _sdo_write(self, ns: _NodeState, index: int, sub: int, fmt: str, value: int) -> None:
        try:
            ns.node.sdo.download(index, sub, struct.pack(fmt, value))
        except self._sdo_errors as exc:
            raise HardwareError(f"CiA 402 {ns.label} drive (node {ns.wheel.node_id}): writing "
                                f"0x{index:04X}:{sub:02X} = {value} failed: {exc}") from None

    def _sdo_read(self, ns: _NodeState, index: int, sub: int, fmt: str) -> int:
        try:
            data = ns.node.sdo.upload(index, sub)
            return int(struct.unpack(fmt, data[: struct.calcsize(fmt)])[0])
        except self._sdo_errors as exc:
            raise HardwareError(f"CiA 402 {ns.label} drive (node {ns.wheel.node_id}): reading "
                                f"0x{index:04X}:{sub:02X} failed: {exc}") from None
        except struct.error:
            raise HardwareError(f"CiA 402 {ns.label} drive (node {ns.wheel.node_id}): "
                                f"0x{index:04X}:{sub:02X} answered {len(data)} bytes") from None

    def _write_option_code(self, ns: _NodeState, index: int, key: str, code: int) -> None:
        try:
            self._sdo_write(ns, index, 0, "<h", code)
        except HardwareError as exc:
            raise HardwareError(f"{exc}; set cia402.{key} to null if the drive has no such "
                                "object (it then keeps its own)") from None

    def _read_state(self, ns: _NodeState) -> tuple[int, str]:
        # The state machine takes several SDO round trips per drive: keep the host's heartbeat
        # going, or a drive waiting its turn trips its watchdog (set before enabling) on a
        # slow bus or a busy computer and faults before it is enabled.
        self._feed_host_heartbeat()
        sw = self._sdo_read(ns, 0x6041, 0, "<H")
        with self._lock:  # fresher than the last TPDO until the next SYNC
            ns.statusword = sw
        return sw, cia402_state(sw)

    def _walk_to_enabled(self, ns: _NodeState) -> None:
        """Follow the profile's transitions from the drive's state to "operation enabled"."""
        s = self.settings
        for _ in range(_MAX_STEPS):
            sw, state = self._read_state(ns)
            if state == "operation enabled":
                return
            if state in _AUTOMATIC:  # transitions 1 and 14: the drive moves on by itself
                self._await_leaving(ns, state, s.stop_timeout_s + s.state_timeout_s,
                                    "by itself", _AUTOMATIC[state])
                continue
            if state == "quick stop active" and not self._at_standstill(ns):
                # Disable voltage would free a turning wheel: let the ramp finish first. With
                # quick-stop codes 1..4 the drive then falls back to switch on disabled itself.
                self._await_standstill(ns)
                continue
            if state not in _ENABLE_STEPS:
                raise HardwareError(f"{ns.where}: statusword 0x{sw:04X} is no CiA 402 state")
            cw, name, number, target = _ENABLE_STEPS[state]
            if state == "fault":  # the reset acts on the rising edge of bit 7: lower it first
                self._sdo_write(ns, 0x6040, 0, "<H", CW_DISABLE_VOLTAGE)
            self._sdo_write(ns, 0x6040, 0, "<H", cw)
            self._await_leaving(ns, state, s.state_timeout_s,
                                f"after controlword 0x{cw:04X} ({name}, transition {number})",
                                target)
            if state == "fault":
                ns.emcy_code = None
        raise HardwareError(f"{ns.where}: not 'operation enabled' after {_MAX_STEPS} "
                            "state-machine transitions")

    def _await_leaving(self, ns: _NodeState, state: str, timeout_s: float, why: str,
                       expected: str) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            sw, now_state = self._read_state(ns)
            if now_state != state:
                return
            if time.monotonic() > deadline:
                raise HardwareError(f"{ns.where} stays in '{state}' (statusword 0x{sw:04X}) "
                                    f"{why}, expected '{expected}' within {timeout_s:.1f} s")
            time.sleep(0.002)

    def _velocity_radps(self, ns: _NodeState) -> float:
        units = self._sdo_read(ns, 0x606C, 0, "<i")
        return units / ns.wheel.velocity_units_per_radps

    def _at_standstill(self, ns: _NodeState) -> bool:
        return abs(self._velocity_radps(ns)) <= self.settings.standstill_radps

    def _await_standstill(self, ns: _NodeState) -> None:
        """Wait until a drive in quick stop active stands still or leaves that state."""
        timeout = self.settings.stop_timeout_s
        deadline = time.monotonic() + timeout
        while True:
            sw, state = self._read_state(ns)
            if state != "quick stop active" or self._at_standstill(ns):
                return
            if time.monotonic() > deadline:
                raise HardwareError(
                    f"{ns.where} still turns at {self._velocity_radps(ns):.2f} rad/s in 'quick "
                    f"stop active' (statusword 0x{sw:04X}) after {timeout:.1f} s, expected "
                    "standstill; its power stays on while it turns")
            time.sleep(0.005)

    def _finish_stop(self, ns: _NodeState) -> None:
        """After quick stop: wait for standstill; where the drive holds, switch power off."""
        s = self.settings
        deadline = time.monotonic() + s.stop_timeout_s
        while True:
            sw, state = self._read_state(ns)
            if state == "operation enabled":  # the quick stop has not reached it: again
                self._sdo_write(ns, 0x6040, 0, "<H", CW_QUICK_STOP)
            elif state != "quick stop active":
                return  # no longer driving: switch on disabled (its own fallback) or a fault
            elif self._at_standstill(ns):  # quick-stop codes 5..8 hold here: transition 12
                self._sdo_write(ns, 0x6040, 0, "<H", CW_DISABLE_VOLTAGE)
                ns.controlword = CW_DISABLE_VOLTAGE
                self._await_leaving(ns, state, s.state_timeout_s,
                                    "after controlword 0x0000 (disable voltage, transition 12)",
                                    "switch on disabled")
                return
            if time.monotonic() > deadline:
                raise HardwareError(
                    f"{ns.where} still turns at {self._velocity_radps(ns):.2f} rad/s in "
                    f"'{state}' (statusword 0x{sw:04X}) {s.stop_timeout_s:.1f} s after quick "
                    "stop, expected standstill; its power stays on while it turns")
            time.sleep(0.005)

    def _send_rpdo(self, ns: _NodeState, controlword: int, velocity: int, network: Any) -> None:
        try:
            network.send_message(0x200 + ns.wheel.node_id, struct.pack("<Hi", controlword,
                                                                        velocity))
        except Exception as exc:  # noqa: BLE001 - python-can raises per-backend types
            raise HardwareError(f"CiA 402 {ns.label} drive: CAN send failed: {exc}") from None

    def _feed_host_heartbeat(self, force: bool = False) -> None:
        # Rate-limited to a quarter of the timeout: enough margin, little bus load.
        if self._watchdog_s <= 0 and not force:
            return
        now = time.monotonic()
        if force or now - self._last_host_heartbeat >= self._watchdog_s / 4.0:
            self._network.send_message(0x700 + self.settings.host_node_id,
                                       bytes([_NMT_OPERATIONAL]))
            self._last_host_heartbeat = now

    # Bus callbacks run in python-can's notifier thread.
    def _on_heartbeat(self, ns: _NodeState, data: bytes) -> None:
        if data:
            ns.nmt_state = data[0] & 0x7F
            ns.heartbeat_stamp = time.monotonic()

    def _on_emcy(self, ns: _NodeState, data: bytes) -> None:
        if len(data) >= 2:
            code = data[0] | (data[1] << 8)
            ns.emcy_code = code or None  # 0x0000 is "error reset / no error"

    def _on_tpdo1(self, ns: _NodeState, data: bytes) -> None:
        if len(data) >= 6:
            sw, pos = struct.unpack_from("<Hi", data)
            with self._lock:
                ns.statusword, ns.position, ns.pdo_stamp = sw, pos, time.monotonic()

    def _on_tpdo2(self, ns: _NodeState, data: bytes) -> None:
        if len(data) >= 4:
            ns.velocity = struct.unpack_from("<i", data)[0]


def _best_effort(action: Any, *args: Any) -> None:
    """Run a shutdown step; a failure must not hide the one that made us shut down."""
    try:
        action(*args)
    except Exception:  # noqa: BLE001
        pass
