"""Running the controller in real time on a robot or on the simulator (SPEC 1, 9, 11, 14).

The simulator's robot IOs (`walker.sim.clock_io`, `walker.sim.realtime_io`) live with the
simulator: the runtime never imports it.

Modules:
    robot_io: the `RobotIO` protocol the loop drives (hardware and simulator alike).
    loop: `ControlLoop`, the 100 Hz deadline loop with its start-up sequence and safety rules,
        and its `LoopResult` statistics.
    loop_config: `SafetyConfig` (the rules' thresholds) and `LoopConfig` (timing).
    profile: robot profiles (`worlds/robots/*.yaml`): devices, axis mapping, geometry, limits,
        safety thresholds; strict loading with `${ENV_VAR}` substitution.
    hardware_io: `HardwareIO`, the device drivers of `walker.hardware` behind a profile.
    emulation: `EmulatedRobot`, the protocol emulators of `walker.hardware.emulators` behind
        `emulated.yaml`, for `walker run --emulate`.

Importing this package imports no device library, PyBullet, rich or rosbags; each is imported
by the module that needs it, when it is used.
"""
