"""Optional SensONE backend over the vendor's `bota-driver` package (SPEC 2, SPEC 11).

`bota-driver` (Python bindings of Bota Systems' C++ driver; Linux wheels need glibc 2.34+)
speaks every Bota interface: `Bota_Binary_gen0` (the gen0 serial stream that
`walker.hardware.sensone` also reads), `CANopen_over_EtherCAT_gen0`, `Bota_Socket`, `Bota_Binary`,
the CAN variants and `Bota_Dummy`. Use it for EtherCAT or the newer sensor generations; for the
i-Walk's gen0 serial sensors `SensONEReader` does the same without a native library.

Behaviour of the vendor library that shapes this wrapper (observed with bota-driver 1.1.16):

- Its calls hold the Python GIL while they block. `configure()` waits about 3 s for the sensor
  to reboot after the port opens and `activate()` about 1 s; no other Python thread runs
  meanwhile. So `open()` is slow, and `read_latest()` polls the non-blocking `read_frame()`
  instead of running a reader thread around the blocking read.
- `read_frame()` returns an all-zero frame with timestamp 0 when no new frame is waiting.
- `tare()` is only accepted in the INACTIVE state: our `tare()` deactivates, tares and
  reactivates (about 1 s).

The stamp of a wrench is the `time.monotonic()` of the `read_latest()` call that first saw it,
so it lags the true arrival by up to one polling period.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from walker.core.messages import Wrench
from walker.errors import HardwareError
from walker.hardware._deps import device_library
from walker.hardware.interfaces import SensorCounters

_EXTRA = "hardware"


class BotaDriverSensor:
    """A Bota F/T sensor through the vendor driver (a `ForceTorqueSensor`).

    Args:
        config: path of a vendor JSON configuration file, or a factory that receives the
            imported `bota_driver` module and returns a `BotaDriverConfig` (see the
            `gen0_serial`, `gen0_ethercat`, `socket` and `dummy` constructors).
        name: label for messages.
    """

    def __init__(self, config: str | Path | Callable[[Any], Any], *,
                 name: str = "Bota sensor") -> None:
        self._config = config
        self.name = name
        self._driver: Any = None
        self._latest: Wrench | None = None
        self._last_ts: int | None = None
        self._period_us: float | None = None
        self._ok = 0
        self._bad = 0
        self._dropped = 0

    # ---- constructors for the vendor's interfaces -------------------------------------------
    @classmethod
    def gen0_serial(cls, port: str, *, baudrate: int = 460800, sinc_length: int = 512,
                    product_name: str = "BFT-SENS-SER-M8", serial_number: str = "UNSPECIFIED",
                    skip_metadata_reading: bool = False,
                    name: str = "Bota sensor") -> BotaDriverSensor:
        """A gen0 sensor on a serial port (`Bota_Binary_gen0`).

        The vendor library requires a product name and serial number and warns when they
        differ from what the sensor reports; `skip_metadata_reading` skips that query (for
        sensors or emulators that do not answer it).
        """
        def make(bd: Any) -> Any:
            cfg = _base_config(bd, "Bota_Binary_gen0", product_name, serial_number,
                               skip_metadata_reading)
            comm = bd.BotaBinaryCommunicationInterfaceConfig()
            comm.com_port = port
            comm.baudrate = baudrate
            cfg.binary_communication_interface_params = comm
            cfg.gen0_sensor_operation_params = _gen0(bd, sinc_length)
            return cfg
        return cls(make, name=name)

    @classmethod
    def gen0_ethercat(cls, network_interface: str, *, sinc_length: int = 512,
                      product_name: str = "BFT-SENS-ECAT-M8", serial_number: str = "UNSPECIFIED",
                      name: str = "Bota sensor") -> BotaDriverSensor:
        """A gen0 EtherCAT sensor (`CANopen_over_EtherCAT_gen0`, needs raw-socket rights)."""
        def make(bd: Any) -> Any:
            cfg = _base_config(bd, "CANopen_over_EtherCAT_gen0", product_name, serial_number)
            comm = bd.CoeCommunicationInterfaceConfig()
            comm.network_interface = network_interface
            cfg.coe_communication_interface_params = comm
            cfg.gen0_sensor_operation_params = _gen0(bd, sinc_length)
            return cfg
        return cls(make, name=name)

    @classmethod
    def socket(cls, ip_address: str, *, app_mode: int, app_submode: int,
               product_name: str = "UNSPECIFIED", serial_number: str = "UNSPECIFIED",
               name: str = "Bota sensor") -> BotaDriverSensor:
        """A genA sensor over Ethernet (`Bota_Socket`)."""
        def make(bd: Any) -> Any:
            cfg = _base_config(bd, "Bota_Socket", product_name, serial_number)
            comm = bd.BotaSocketCommunicationInterfaceConfig()
            comm.sensor_ip_address = ip_address
            cfg.socket_communication_interface_params = comm
            cfg.genA_sensor_operation_params = _gen_a(bd, app_mode, app_submode)
            return cfg
        return cls(make, name=name)

    @classmethod
    def dummy(cls, *, app_mode: int = 0, app_submode: int = 0,
              name: str = "Bota dummy") -> BotaDriverSensor:
        """The vendor's simulated sensor (`Bota_Dummy`)."""
        def make(bd: Any) -> Any:
            cfg = _base_config(bd, "Bota_Dummy", "DUMMY", "UNSPECIFIED")
            cfg.dummy_communication_interface_params = bd.BotaDummyCommunicationInterfaceConfig()
            cfg.genA_sensor_operation_params = _gen_a(bd, app_mode, app_submode)
            return cfg
        return cls(make, name=name)

    # ---- lifecycle -------------------------------------------------------------------------
    def open(self) -> None:
        """Create, configure and activate the vendor driver (blocks about 4 s, see module doc).

        Raises:
            HardwareError: bota-driver is missing or the sensor cannot be brought up.
        """
        if self._driver is not None:
            return
        bd = device_library("bota_driver", "bota-driver", f"{self.name} (bota-driver backend)",
                            _EXTRA)
        try:
            if callable(self._config):
                driver = bd.BotaDriver(self._config(bd))
            else:
                path = Path(self._config)
                if not path.is_file():
                    raise HardwareError(f"{self.name}: bota-driver configuration {path} "
                                        "does not exist")
                driver = bd.BotaDriver(str(path))
            if not driver.configure():
                raise HardwareError(f"{self.name}: bota-driver could not configure the sensor")
            if not driver.activate():
                raise HardwareError(f"{self.name}: bota-driver could not activate the sensor")
        except HardwareError:
            raise
        except Exception as exc:  # noqa: BLE001 - the bindings raise RuntimeError and friends
            raise HardwareError(f"{self.name}: bota-driver failed: {exc}") from None
        self._driver = driver
        try:
            self._period_us = float(driver.get_expected_timestep_us()) or None
        except Exception:  # noqa: BLE001 - older bindings may not have it; counting is optional
            self._period_us = None

    def close(self) -> None:
        """Deactivate and shut the vendor driver down."""
        driver, self._driver = self._driver, None
        if driver is None:
            return
        for step in ("deactivate", "shutdown"):
            try:
                getattr(driver, step)()
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass

    def __enter__(self) -> BotaDriverSensor:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- reading ---------------------------------------------------------------------------
    def read_latest(self) -> Wrench | None:
        """Poll the vendor driver; newest usable wrench (N, N·m), or None before the first.

        Raises:
            HardwareError: the driver is not open or reports an error.
        """
        driver = self._driver
        if driver is None:
            raise HardwareError(f"{self.name}: read before open()")
        try:
            frame = driver.read_frame()
        except Exception as exc:  # noqa: BLE001
            raise HardwareError(f"{self.name}: bota-driver read failed: {exc}") from None
        ts = int(frame.timestamp)
        if ts == 0 or ts == self._last_ts:
            return self._latest
        self._count_gap(ts)
        status = frame.status
        if status.invalid or status.overrange or status.raw:
            self._bad += 1
            return self._latest
        f, t = list(frame.force), list(frame.torque)
        self._ok += 1
        self._latest = Wrench(stamp_s=time.monotonic(), force_n=(f[0], f[1], f[2]),
                              torque_nm=(t[0], t[1], t[2]))
        return self._latest

    def counters(self) -> SensorCounters:
        """Counters of the frames this wrapper saw (frames between two polls count as dropped)."""
        return SensorCounters(frames_ok=self._ok, bad_frames=self._bad,
                              dropped_frames=self._dropped)

    def tare(self) -> None:
        """Zero the sensor through the vendor driver (deactivates for about 1 s).

        Raises:
            HardwareError: the driver refuses.
        """
        driver = self._driver
        if driver is None:
            raise HardwareError(f"{self.name}: tare before open()")
        try:
            ok = driver.deactivate() and driver.tare() and driver.activate()
        except Exception as exc:  # noqa: BLE001
            raise HardwareError(f"{self.name}: bota-driver tare failed: {exc}") from None
        if not ok:
            raise HardwareError(f"{self.name}: bota-driver refused to tare")

    def _count_gap(self, ts: int) -> None:
        last, self._last_ts = self._last_ts, ts
        if last is None or not self._period_us:
            return
        missing = round(((ts - last) % (1 << 32)) / self._period_us) - 1
        if missing > 0:
            self._dropped += missing


def _base_config(bd: Any, interface: str, product_name: str, serial_number: str,
                 skip_metadata_reading: bool = False) -> Any:
    cfg = bd.BotaDriverConfig()
    cfg.product_name = product_name
    cfg.serial_number = serial_number
    cfg.communication_interface_name = interface
    ops = bd.DriverOperationConfig()
    ops.runtime_verbosity = False
    ops.skip_metadata_reading = skip_metadata_reading
    cfg.driver_operation_params = ops
    return cfg


def _gen0(bd: Any, sinc_length: int) -> Any:
    op = bd.Gen0SensorOperationConfig()
    op.sinc_length = sinc_length
    return op


def _gen_a(bd: Any, app_mode: int, app_submode: int) -> Any:
    op = bd.GenASensorOperationConfig()
    op.app_mode = app_mode
    op.app_submode = app_submode
    return op
