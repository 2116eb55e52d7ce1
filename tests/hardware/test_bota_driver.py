"""The vendor bota-driver backend against our SensONE emulator (walker.hardware.bota; SPEC 11).

The vendor library holds the GIL while it blocks, so the emulator runs in a child process.
It also waits about 3 s for a sensor reboot when it opens the port: this test costs ~5 s. The
emulator boots in 1 s and ignores commands until then (SPEC 11.1, resolution 3), so this also
checks the emulator's boot model against the vendor driver's start-up timing.
"""

from __future__ import annotations

import multiprocessing
import time

import pytest

from walker.errors import HardwareError
from walker.hardware.bota import BotaDriverSensor

pytestmark = pytest.mark.timeout(40)


def _emulator_process(conn, stop) -> None:  # pragma: no cover - runs in the child
    from walker.hardware.emulators.sensone import SensONEEmulator

    with SensONEEmulator(force_n=(4.0, -5.0, 60.0), torque_nm=(0.5, 0.25, -1.0),
                         boot_delay_s=1.0, max_lifetime_s=35) as emu:
        conn.send(emu.port)
        stop.wait(35)
        conn.send(emu.commands)


def _bota_importable() -> str | None:
    try:
        import bota_driver  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - a missing glibc shows up as OSError/ImportError
        return f"bota-driver cannot be imported here ({exc})"
    return None


def test_missing_configuration_file(tmp_path):
    if (reason := _bota_importable()) is not None:
        pytest.skip(reason)
    with pytest.raises(HardwareError, match="does not exist"):
        BotaDriverSensor(tmp_path / "nope.json").open()


def test_vendor_driver_reads_emulated_sensone():
    if (reason := _bota_importable()) is not None:
        pytest.skip(reason)
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    stop = ctx.Event()
    proc = ctx.Process(target=_emulator_process, args=(child, stop), daemon=True)
    proc.start()
    try:
        assert parent.poll(10), "emulator process did not start"
        port = parent.recv()
        sensor = BotaDriverSensor.gen0_serial(port, skip_metadata_reading=True,
                                              name="left handle")
        with sensor:
            wrench = None
            deadline = time.monotonic() + 2.0
            while wrench is None and time.monotonic() < deadline:
                wrench = sensor.read_latest()
                time.sleep(0.002)
            assert wrench is not None
            assert wrench.force_n == pytest.approx((4.0, -5.0, 60.0))
            assert wrench.torque_nm == pytest.approx((0.5, 0.25, -1.0))
            assert sensor.counters().frames_ok >= 1
        stop.set()
        assert parent.poll(5)
        commands = parent.recv()
        # The vendor driver configures the sensor with the same ASCII commands we send.
        assert commands[:3] == ["C", "c,0,1,0,4", "f,512,0,0,1"] and "R" in commands
    finally:
        stop.set()
        proc.join(timeout=5)
        if proc.is_alive():
            proc.kill()
