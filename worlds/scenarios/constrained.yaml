# The thesis' constrained-space experiments (chapter 6.2) and their mirrors.
scenarios:
  - name: wall-diagonal
    description: "heading for a wall at 45 deg without torque: assistive guidance, no collision"
    map: straight_wall
    start: [-0.5, -1.5, 0.7854]
    duration_s: 14.0
    thesis: true
    user:
      script: [{start_s: 0.0, end_s: 12.0, force_n: 14.0}]
    success: {states_include: [assistive], min_distance_m: 2.0}

  - name: wall-diagonal-torque
    description: "as wall-diagonal, but the user twists toward the wall: guidance wins"
    map: straight_wall
    start: [-0.5, -1.5, 0.7854]
    duration_s: 14.0
    thesis: true
    user:
      script:
        - {start_s: 0.0, end_s: 12.0, force_n: 14.0}
        - {start_s: 2.0, end_s: 10.0, torque_nm: -4.0}
    success: {states_include: [assistive], min_distance_m: 2.0}

  - name: t-junction-left
    description: "walk up the stem, turn into the left branch: observing, votes, left exit"
    aliases: [t-junction]
    map: t_junction
    start: [-4.5, 0.0, 0.0]
    duration_s: 30.0
    thesis: true
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[0.8, 0.0], [3.0, 6.5]]
    goals:
      left_exit: {x_min: 2.0, y_min: 4.0, x_max: 4.0, y_max: 7.0}
      right_exit: {x_min: 2.0, y_min: -7.0, x_max: 4.0, y_max: -4.0}
    success: {states_include: [observing], decision: left, exit: left_exit}

  - name: t-junction-right
    description: "walk up the stem, turn into the right branch: observing, votes, right exit"
    map: t_junction
    start: [-4.5, 0.0, 0.0]
    duration_s: 30.0
    thesis: true
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[0.8, 0.0], [3.0, -6.5]]
    goals:
      left_exit: {x_min: 2.0, y_min: 4.0, x_max: 4.0, y_max: 7.0}
      right_exit: {x_min: 2.0, y_min: -7.0, x_max: 4.0, y_max: -4.0}
    success: {states_include: [observing], decision: right, exit: right_exit}

  - name: near-wall
    description: "push into a wall: idle, speed held near zero, escape by turning in place"
    map: open_hall
    start: [9.0, 0.0, 0.0]
    duration_s: 22.0
    thesis: true
    user:
      script:
        - {start_s: 0.0, end_s: 20.0, force_n: 14.0}
        - {start_s: 9.0, end_s: 20.0, torque_nm: 6.0}
    success: {states_include: [idle], max_speed_in_idle_mps: 0.05, min_turn_in_idle_rad: 0.5}
