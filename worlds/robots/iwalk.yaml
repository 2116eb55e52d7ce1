# The i-Walk rollator (SPEC 11, thesis 5.1): two Bota SensONE handle sensors on serial ports,
# a Hokuyo UST-20LX on Ethernet and two CiA 402 servo drives on SocketCAN.
# A template: check ports, node ids, encoder resolution and wheel directions on your robot
# (worlds/robots/README.md explains every key).
name: iwalk
description: i-Walk rollator, SensONE x2 (gen0 serial), Hokuyo UST-20LX, CiA 402 drives on can0

ft:
  backend: sensone
  left:
    port: "${WALKER_FT_LEFT_PORT:-/dev/ttyUSB0}"
    push_axis: fz        # SPEC 2: the Z force drives ...
    push_sign: 1
    grip_axis: fy        # ... and the Y force tells that a hand holds the handle
    grip_sign: 1
  right:
    port: "${WALKER_FT_RIGHT_PORT:-/dev/ttyUSB1}"
    push_axis: fz
    push_sign: 1
    grip_axis: fy
    grip_sign: 1
  baudrate: 460800
  configure: true
  sinc_length: 512       # 512 x 19.53 us: 100 Hz

lidar:
  backend: hokuyo
  host: 192.168.0.10     # UST factory default
  port: 10940
  x_m: 0.40              # scan origin in the robot frame (x forward from the rear axle)
  y_m: 0.0
  yaw_rad: 0.0

drive:
  backend: cia402
  cia402:
    interface: socketcan
    channel: can0
    bitrate: 1000000
    left_node_id: 1
    right_node_id: 2
    counts_per_rev: 4096
    left_direction: 1
    right_direction: -1  # mirrored motor
    host_node_id: 127
    quick_stop_option_code: 2  # 0x605A: stop on the quick-stop ramp, then power off (SPEC 11.1)
    shutdown_option_code: 1    # 0x605B: a Shutdown ramps down before the power goes off

geometry:
  wheel_radius_m: 0.10
  track_m: 0.50
  handle_offset_m: 0.243 # d of T-6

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
  ft_stale_s: 0.030      # F/T frames older than this: zero command
  lidar_stale_s: 0.150   # scan older than this: no forward motion
  watchdog_s: 0.2        # drives stop by themselves when commands stop this long
  fault_check_s: 0.05
  max_force_n: 500.0     # F/T frames beyond the sensor's range are dropped
  max_torque_nm: 20.0
  tare_s: 0.5
  startup_timeout_s: 5.0
