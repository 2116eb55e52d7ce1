# The thesis' free-space movements (chapter 6.1): scripted pushes in the open hall, each at
# three speeds (the force and torque of the script scaled by the speed's gain).
family:
  name_format: "{movement}-{speed}"
  speeds: {slow: 0.7, medium: 1.0, fast: 1.4}
  base:
    map: open_hall
    start: [-3.0, 0.0, 0.0]
    duration_s: 14.0
    thesis: true
    user: {grip_n: 8.0}
  movements:
    forward:
      description: "push straight ahead, no torque"
      script: [{start_s: 0.0, end_s: 8.0, force_n: 14.0}]
      success: {min_distance_m: 1.5, max_abs_net_yaw_rad: 0.3}
    backward:
      description: "pull back, no torque (backward speed limited to 0.3 m/s)"
      start: [0.0, 0.0, 0.0]
      script: [{start_s: 0.0, end_s: 6.0, force_n: -10.0}]
      success: {min_distance_m: 0.8, max_abs_net_yaw_rad: 0.3}
    back_forth:
      description: "forward, back, forward"
      script:
        - {start_s: 0.0, end_s: 3.5, force_n: 14.0}
        - {start_s: 4.0, end_s: 7.5, force_n: -12.0}
        - {start_s: 8.0, end_s: 11.5, force_n: 14.0}
      success: {min_distance_m: 1.5, max_abs_net_yaw_rad: 0.4}
    turn360_left:
      user: {grip_n: 8.0, speed_hold_gain_ns_per_m: 150.0}
      description: "turn in place to the left (counter-clockwise)"
      start: [0.0, 0.0, 0.0]
      duration_s: 22.0
      script: [{start_s: 0.0, end_s: 20.0, torque_nm: 6.0}]
      success: {min_yaw_change_rad: 5.65}
    turn360_right:
      user: {grip_n: 8.0, speed_hold_gain_ns_per_m: 150.0}
      description: "turn in place to the right (clockwise)"
      start: [0.0, 0.0, 0.0]
      duration_s: 22.0
      script: [{start_s: 0.0, end_s: 20.0, torque_nm: -6.0}]
      success: {min_yaw_change_rad: -5.65}
    left_right:
      user: {grip_n: 8.0, speed_hold_gain_ns_per_m: 150.0}
      description: "turn in place left, then right"
      start: [0.0, 0.0, 0.0]
      script:
        - {start_s: 0.0, end_s: 5.0, torque_nm: 6.0}
        - {start_s: 6.0, end_s: 11.0, torque_nm: -6.0}
      success: {min_yaw_span_rad: 1.0}
    l_curve_left:
      description: "walk ahead, then curve left by about 90 deg"
      script:
        - {start_s: 0.0, end_s: 11.0, force_n: 14.0}
        - {start_s: 3.0, end_s: 8.0, torque_nm: 6.0}
      success: {min_distance_m: 2.0, min_yaw_change_rad: 0.8}
    l_curve_right:
      description: "walk ahead, then curve right by about 90 deg"
      script:
        - {start_s: 0.0, end_s: 11.0, force_n: 14.0}
        - {start_s: 3.0, end_s: 8.0, torque_nm: -6.0}
      success: {min_distance_m: 2.0, min_yaw_change_rad: -0.8}
    s_curve_left:
      description: "walk ahead, curve left then right"
      script:
        - {start_s: 0.0, end_s: 12.0, force_n: 14.0}
        - {start_s: 2.0, end_s: 5.5, torque_nm: 6.0}
        - {start_s: 6.0, end_s: 9.5, torque_nm: -6.0}
      success: {min_distance_m: 2.0, min_yaw_span_rad: 0.5}
    s_curve_right:
      description: "walk ahead, curve right then left"
      script:
        - {start_s: 0.0, end_s: 12.0, force_n: 14.0}
        - {start_s: 2.0, end_s: 5.5, torque_nm: -6.0}
        - {start_s: 6.0, end_s: 9.5, torque_nm: 6.0}
      success: {min_distance_m: 2.0, min_yaw_span_rad: 0.5}
