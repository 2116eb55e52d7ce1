# Beyond the thesis: crossroads, a corridor with obstacles, the lab (doors and rooms: tight.yaml).
scenarios:
  - name: crossroads-left
    description: "4-way crossing, take the left arm"
    map: crossroads
    start: [-5.5, 0.0, 0.0]
    duration_s: 30.0
    user: {kind: walker, speed_mps: 0.5, waypoints: [[-3.0, 0.0], [0.0, 6.0]]}
    goals: &cross_goals
      left_exit: {x_min: -1.0, y_min: 3.5, x_max: 1.0, y_max: 7.0}
      right_exit: {x_min: -1.0, y_min: -7.0, x_max: 1.0, y_max: -3.5}
      straight_exit: {x_min: 3.5, y_min: -1.0, x_max: 7.0, y_max: 1.0}
    success: {states_include: [observing], decision: left, exit: left_exit}

  - name: crossroads-right
    description: "4-way crossing, take the right arm"
    map: crossroads
    start: [-5.5, 0.0, 0.0]
    duration_s: 30.0
    user: {kind: walker, speed_mps: 0.5, waypoints: [[-3.0, 0.0], [0.0, -6.0]]}
    goals: *cross_goals
    success: {states_include: [observing], decision: right, exit: right_exit}

  - name: crossroads-straight
    description: "4-way crossing, keep straight on"
    map: crossroads
    start: [-5.5, 0.0, 0.0]
    duration_s: 30.0
    user: {kind: walker, speed_mps: 0.5, waypoints: [[6.0, 0.0]]}
    goals: *cross_goals
    success: {states_include: [observing], exit: straight_exit}

  - name: lab-run
    description: "from the Experiments Space through the opening into the Test-Drive Space, with the lab's static map fused into the local grid"
    map: lab
    start: [3.0, 2.5, 0.0]
    duration_s: 40.0
    fuse_map: true
    user: {kind: walker, speed_mps: 0.5, waypoints: [[8.0, 2.5], [12.0, 2.5]]}
    goals:
      test_drive: {x_min: 10.0, y_min: 0.5, x_max: 16.0, y_max: 5.0}
    success: {exit: test_drive}

  - name: corridor-obstacles
    description: "3 m corridor with boxes against alternate walls: the user weaves, no collision"
    map: corridor_obstacles
    start: [1.0, 0.0, 0.0]
    duration_s: 50.0
    user:
      kind: walker
      speed_mps: 0.4
      waypoint_radius_m: 0.6
      waypoints: [[3.0, -0.75], [5.4, -0.75], [7.2, 0.75], [9.4, 0.75], [11.2, -0.75],
                  [13.4, -0.75], [15.5, 0.0]]
    goals:
      far_end: {x_min: 14.0, y_min: -1.5, x_max: 16.0, y_max: 1.5}
    success: {exit: far_end}

  - name: slip-patch
    description: "walk straight across an icy patch under the left wheel (thesis 5.1: left-wheel slip)"
    map: open_hall
    start: [-4.0, 0.0, 0.0]
    duration_s: 14.0
    patches: [{x_min: -2.0, y_min: 0.05, x_max: 0.5, y_max: 0.6, friction: 0.05}]
    user:
      script: [{start_s: 0.0, end_s: 10.0, force_n: 14.0}]
    success: {min_distance_m: 3.0}
