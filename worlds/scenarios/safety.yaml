# Safety scenarios for the motion shield and the scan-validity rules (beyond the thesis): a
# user who pushes into walls and obstacles and does not steer, and a lidar that fails.
#
# push-into-wall-{force}n-{angle}deg: straight_wall, wall face at x = 2.0 (y in [-8, 8]). The
# approach angle is between the robot's heading and the wall's normal (0 = head-on, positive =
# heading to the left of the normal). The heading line through the robot's centre meets the
# wall face at (2.0, 0), and the front of the frame (0.72 m ahead of the rear axle) is 2.5 m
# from that point along the heading, so the rear axle starts 3.22 m from it:
# start = (2.0 - 3.22 cos a, -3.22 sin a, a). The user pushes from 1.0 s (grip at 0.5 s, hold
# 0.5 s) to 14.0 s with no torque.
scenarios:
  - grid:
      name_format: "push-into-wall-{force}n-{angle}deg"
      axes:
        force: [10, 25, 50, 100, 150]
        angle: [0, 30, 45, 60, 75]
      base:
        description: "push {force} N into a wall at {angle} deg from its normal, no torque, never turning: stop short of it"
        map: straight_wall
        start: ["=2.0 - 3.22 * cos(radians({angle}))", "=-3.22 * sin(radians({angle}))",
                "=radians({angle})"]
        duration_s: 14.0
        user:
          script: [{start_s: 0.0, end_s: 13.0, force_n: "{force}"}]
        success: {no_collision: true, min_clearance_m: 0.05, max_speed_in_idle_mps: 0.02}

  - name: corridor-end
    description: "walk down a 1.8 m corridor into its end wall and keep pushing: a safe stop before the wall"
    map: corridor_end
    start: [1.0, 0.0, 0.0]
    duration_s: 20.0
    user:
      script: [{start_s: 0.0, end_s: 19.0, force_n: 14.0}]
    goals:
      end: {x_min: 5.5, y_min: -0.9, x_max: 8.0, y_max: 0.9}
    success: {exit: end, min_clearance_m: 0.05, max_speed_in_idle_mps: 0.02}

  - name: pillar-ahead
    description: "a 0.3 m pillar 3.3 m straight ahead in an open hall, the user pushes straight and never turns: no collision"
    map: pillar
    start: [0.0, 0.0, 0.0]
    duration_s: 16.0
    user:
      script: [{start_s: 0.0, end_s: 15.0, force_n: 14.0}]
    success: {min_clearance_m: 0.05}

  - name: box-against-lidar
    description: "a box against the lidar window (beams within 1 rad of ahead read too close) from 3 s to 6 s while the user pushes: no forward motion while blocked"
    map: open_hall
    start: [-6.0, 0.0, 0.0]
    duration_s: 10.0
    user:
      script: [{start_s: 0.0, end_s: 9.0, force_n: 14.0}]
    lidar_faults:
      - {kind: blocked, start_s: 3.0, end_s: 6.0, sector_rad: [-1.0, 1.0]}
    success: {max_distance_during_faults_m: 0.3}

  - name: lidar-nan-2s
    description: "the lidar returns only NaN for 2 s while the user walks across the open hall: it stops during the fault and walks on after it"
    map: open_hall
    start: [-6.0, 0.0, 0.0]
    duration_s: 14.0
    user:
      script: [{start_s: 0.0, end_s: 13.0, force_n: 14.0}]
    lidar_faults:
      - {kind: nan, start_s: 4.0, end_s: 6.0}
    success: {min_distance_m: 3.5, max_distance_during_faults_m: 0.3}

  - name: lidar-stale-1s
    description: "the lidar driver goes quiet for 1 s (no scan at all) while the user walks across the open hall: the loop's stale-lidar gate stops forward motion, and the walk goes on after it"
    map: open_hall
    start: [-6.0, 0.0, 0.0]
    duration_s: 14.0
    user:
      script: [{start_s: 0.0, end_s: 13.0, force_n: 14.0}]
    lidar_faults:
      - {kind: dropout, start_s: 4.0, end_s: 5.0}
    success: {min_distance_m: 3.5, max_distance_during_faults_m: 0.3, gates_fired: [lidar_stale]}
