"""Running the controller in real time on a robot or on the simulator (SPEC 1, 9, 11).

Modules:
    robot_io: the `RobotIO` protocol the loop drives (hardware and simulator alike).
    loop: `ControlLoop`, the 100 Hz deadline loop with its start-up sequence and safety rules,
        and its `LoopResult` statistics.
    profile: robot profiles (`worlds/robots/*.yaml`): devices, axis mapping, geometry, limits,
        safety thresholds; strict loading with `${ENV_VAR}` substitution.
    hardware_io: `HardwareIO`, the device drivers of `walker.hardware` behind a profile.
    sim_io: `SimIO`, the PyBullet rollator in real time with a scripted user.
    emulation: `EmulatedRobot`, the protocol emulators of `walker.hardware.emulators` behind
        `emulated.yaml`, for `walker run --emulate`.

Importing this package imports no device library, PyBullet, rich or rosbags; each is imported
by the module that needs it, when it is used.
"""
