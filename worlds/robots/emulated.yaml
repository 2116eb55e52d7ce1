# The protocol emulators of tests/hardware/emulators/ standing in for the i-Walk's devices:
# two SensONE gen0 sensors on ptys, a SCIP 2.0 server on 127.0.0.1 and a RoboClaw on a pty.
# Their pty paths and TCP port are chosen when they start, so they come in through environment
# variables; `walker run --hardware --emulate` starts the emulators in-process and sets them.
name: emulated
description: protocol emulators (SensONE x2 on ptys, Hokuyo SCIP 2.0 on localhost, RoboClaw on a pty)

ft:
  backend: sensone
  left:
    port: "${WALKER_FT_LEFT_PORT}"
    push_axis: fz
    push_sign: 1
    grip_axis: fy
    grip_sign: 1
  right:
    port: "${WALKER_FT_RIGHT_PORT}"
    push_axis: fz
    push_sign: 1
    grip_axis: fy
    grip_sign: 1
  baudrate: 460800
  configure: true
  sinc_length: 512

lidar:
  backend: hokuyo
  host: "${WALKER_LIDAR_HOST:-127.0.0.1}"
  port: "${WALKER_LIDAR_PORT}"
  x_m: 0.40
  y_m: 0.0
  yaw_rad: 0.0

drive:
  backend: roboclaw
  roboclaw:
    port: "${WALKER_DRIVE_PORT}"
    address: 0x80
    baudrate: 38400
    counts_per_rev: 4096
    left_channel: M1
    left_direction: 1
    right_direction: 1

geometry:
  wheel_radius_m: 0.10
  track_m: 0.50
  handle_offset_m: 0.243

limits:
  u_max_mps: 1.0
  omega_max_radps: 1.0
  accel_max_mps2: 1.5
  alpha_max_radps2: 3.0
  max_wheel_speed_radps: 12.0

braking:                 # the motion shield's braking model (docs/SPEC.md 12.1)
  latency_s: 0.05        # sensing to command at the drives
  drive_lag_s: 0.10      # the drives' velocity loop
  decel_mps2: 1.0        # deceleration the base reaches for sure, against the user's push
  alpha_radps2: 2.0

safety:
  ft_stale_s: 0.030
  lidar_stale_s: 0.150
  watchdog_s: 0.2
  fault_check_s: 0.05
  max_force_n: 500.0     # F/T frames beyond the sensor's range are dropped
  max_torque_nm: 20.0
  tare_s: 0.5
  startup_timeout_s: 5.0
