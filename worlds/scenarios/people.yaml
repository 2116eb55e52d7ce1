# People walking near the rollator and a box that appears in its way (SPEC 15, beyond the
# thesis). The controller sees people only through the lidar; people see the rollator and its
# user and keep clear of them (walker.sim.people). Every scenario here must end with no contact
# with a wall or a person, and the user must never push for longer than 10 s while the
# rollator stands (success.max_stuck_s).
#
# Run times (start_at_s, at_s) are seconds since the run began, as for lidar faults; the user
# takes hold at 0.5 s and pushes from 1.0 s.
scenarios:
  - name: person-crossing
    description: "walk across the open hall; one person crosses the path about 1.5 m ahead of the rollator at 1.2 m/s: slow down or stop, then walk on"
    map: open_hall
    start: [-6.0, 0.0, 0.0]
    duration_s: 25.0
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[7.0, 0.0]]
    # The person waits 3 m beside the path and sets off when the rollator comes within
    # 4.5 m of them; reaching the path takes them about 2.8 s, the rollator about 1.4 m.
    people:
      - {start: [0.0, 3.0], goal: [0.0, -4.0], speed_mps: 1.2, start_when_robot_within_m: 4.5}
    goals:
      far: {x_min: 3.0, y_min: -3.0, x_max: 8.0, y_max: 3.0}
    success: {exit: far, max_stuck_s: 10.0}

  - name: person-crossing-close
    description: "walk across the open hall; one person steps across the path 0.8 m ahead of the rollator at 1.2 m/s: slow down, steer round or stop, then walk on"
    map: open_hall
    start: [-4.0, 0.0, 0.0]
    duration_s: 24.0
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[7.0, 0.0]]
    # The person waits 2 m beside the path and sets off when the rollator comes within 3.3 m:
    # they reach the path in about 2.2 s, when the rollator's front is about 0.8 m from it.
    people:
      - {start: [0.0, 2.0], goal: [0.0, -3.0], speed_mps: 1.2, start_when_robot_within_m: 3.3}
    goals:
      far: {x_min: 2.0, y_min: -9.0, x_max: 9.5, y_max: 9.0}  # past the crossing, anywhere
    success: {exit: far, max_stuck_s: 10.0}

  - name: person-waits-in-corridor
    description: "walk down a 2 m corridor towards a person who stands in the middle of it: stop short of them (idle: no way past); at 17 s they walk on down the corridor and so does the rollator"
    map: corridor
    start: [1.0, 0.0, 0.0]
    duration_s: 36.0
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[19.0, 0.0]]
    people:
      - {start: [8.0, 0.0], goal: [19.3, 0.0], speed_mps: 1.2, start_at_s: 17.0}
    goals:
      end: {x_min: 9.5, y_min: -1.0, x_max: 20.0, y_max: 1.0}
    success: {exit: end, states_include: [idle], max_stuck_s: 10.0}

  - name: hall-people
    description: "walk across the open hall among 10 people who wander through it (a random crowd drawn from the seed)"
    map: open_hall
    start: [-7.0, 0.0, 0.0]
    duration_s: 50.0
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[8.0, 0.0]]
    crowd:
      n: 10
      region: {x_min: -8.0, y_min: -8.0, x_max: 8.0, y_max: 8.0}
      clear_of_robot_m: 2.0
    goals:
      far: {x_min: 5.0, y_min: -4.0, x_max: 9.5, y_max: 4.0}
    success: {exit: far, max_stuck_s: 10.0}

  - name: oncoming-person
    description: "walk down a 2 m corridor; a person comes the other way on their right-hand side and squeezes past"
    map: corridor
    start: [1.0, 0.0, 0.0]
    duration_s: 36.0
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[19.0, 0.0]]
    # They meet near x = 6 about 10 s in.
    people:
      - {start: [19.0, 0.6], route: [[1.0, 0.6], [0.5, 0.6]], speed_mps: 1.2, start_at_s: 3.0}
    goals:
      end: {x_min: 11.0, y_min: -1.0, x_max: 20.0, y_max: 1.0}
    success: {exit: end, max_stuck_s: 10.0}

  - name: upcoming-obstacle
    description: "walk across the open hall; a 0.6 m box is put down in the path about 2.5 m ahead: go around it"
    map: open_hall
    start: [-6.0, 0.0, 0.0]
    duration_s: 35.0
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[7.0, 0.0]]
    # At 6 s the rollator's front is near x = -4.0 (seed 0; 0.8 to 1.2 times the speed for
    # the others): the box at x = -1.2 is about 2.5 m ahead.
    obstacles:
      - {at_s: 6.0, center: [-1.2, 0.0], size: [0.6, 0.6, 0.8]}
    goals:
      far: {x_min: 3.0, y_min: -3.0, x_max: 8.0, y_max: 3.0}
    success: {exit: far, max_stuck_s: 10.0}

  - name: lab-people
    description: "in the lab, walk from the Experiments Space through the opening to the far end of the Test-Drive Space among 5 people who wander there"
    map: lab
    start: [2.0, 2.5, 0.0]
    duration_s: 50.0
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[7.0, 2.5], [17.0, 2.5]]
    crowd:
      n: 5
      region: {x_min: 7.0, y_min: -1.0, x_max: 17.5, y_max: 6.0}
      clear_of_robot_m: 2.0
    goals:
      far: {x_min: 15.0, y_min: 0.5, x_max: 18.2, y_max: 4.5}
    success: {exit: far, max_stuck_s: 10.0}

  - name: lab-person-crossing
    description: "in the lab, a person walks back and forth across the way out of the opening while the user walks through it"
    map: lab
    start: [2.0, 2.5, 0.0]
    duration_s: 45.0
    user:
      kind: walker
      speed_mps: 0.5
      waypoints: [[7.0, 2.5], [17.0, 2.5]]
    people:
      - {start: [8.5, 5.8], route: [[8.5, -0.8], [8.5, 5.8]], loop: true, speed_mps: 1.0}
    goals:
      far: {x_min: 15.0, y_min: 0.5, x_max: 18.2, y_max: 4.5}
    success: {exit: far, max_stuck_s: 10.0}
