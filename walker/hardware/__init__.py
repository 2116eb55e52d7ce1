"""Device drivers for the i-Walk rollator (SPEC 11): F/T sensors, lidar and wheel drives.

Importing this package (or any driver module in it) imports no device library: pyserial,
python-can, canopen and bota-driver are imported inside the driver that needs them, when it
opens its device, and a missing one raises `HardwareError` naming the extra to install
(`pip install walker[hardware]`).

Modules:
    interfaces: the `ForceTorqueSensor`, `Lidar` and `WheelDrive` protocols.
    odometry: wheel encoders to `Odometry` and `Command` to wheel speeds.
    sensone: Bota SensONE gen0 binary serial reader (own codec, pyserial).
    bota: optional backend over the vendor `bota-driver` package.
    hokuyo: Hokuyo UST-20LX SCIP 2.0 client over TCP (standard library only).
    cia402: CANopen CiA 402 servo drives in profile velocity mode (canopen, python-can).
    roboclaw: RoboClaw packet-serial motor controller (own codec, pyserial).
    emulators: protocol emulators of these devices, for `walker run --emulate`, the tests and
        the benchmarks (`emulators.cia402` imports canopen and python-can).
"""

from walker.hardware.interfaces import (
    EncoderReading,
    ForceTorqueSensor,
    Lidar,
    SensorCounters,
    SupportsTare,
    WheelDrive,
)

__all__ = [
    "EncoderReading",
    "ForceTorqueSensor",
    "Lidar",
    "SensorCounters",
    "SupportsTare",
    "WheelDrive",
]
