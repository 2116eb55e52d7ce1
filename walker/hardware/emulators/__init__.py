"""Protocol emulators of the robot's devices, for running the drivers without hardware (SPEC 11).

Each emulator speaks its device's wire protocol on a local transport, so that the drivers of
`walker.hardware` talk to it exactly as to the device:

- `sensone`: a Bota SensONE gen0 force/torque sensor on a pty;
- `scip`: a Hokuyo UST-20LX lidar, a SCIP 2.0 server on loopback TCP (127.0.0.1);
- `roboclaw`: a RoboClaw motor controller (packet serial) on a pty;
- `cia402`: a CiA 402 servo drive on python-can's `virtual` bus (needs `canopen` and
  `python-can`, the `hardware` extra).

They are used by `walker run --emulate` (`walker.runtime.emulation` starts the devices of
`worlds/robots/emulated.yaml` in the process), by the hardware tests and by the benchmarks.
Each one runs in a daemon thread, is bounded in time (it stops itself after `max_lifetime_s`)
and offers fault injection. They are written from the vendors' documents, independently of the
drivers (own CRC, encoders, framing and state machines; they import nothing from the drivers),
so that a codec bug in a driver does not cancel out (SPEC 11.1). They use the standard library
and numpy only, except `cia402`. Importing this package imports no emulator.
"""
