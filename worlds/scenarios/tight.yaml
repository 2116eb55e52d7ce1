# Tight spaces (SPEC 6.1): doors, a narrow hallway and small rooms, where the levels' clusters
# vanish and the tight-space level guides the user through. Dimensions and sources: the
# comments of walker/worlds/build_maps.py.
scenarios:
  - name: doorway-90
    aliases: [doorway]
    description: "walk through a 0.9 m door between two rooms: the tight-space level guides the rollator through its centre"
    map: doorway
    start: [-3.0, 0.0, 0.0]
    duration_s: 24.0
    user: {kind: walker, speed_mps: 0.5, waypoints: [[5.0, 0.0]]}
    goals:
      room_b: {x_min: 3.0, y_min: -2.5, x_max: 7.5, y_max: 2.5}
    success: {exit: room_b, max_stuck_s: 10.0}

  - name: doorway-80
    description: "walk through a 0.8 m door (the accessible minimum): guided through its centre"
    map: doorway_80
    start: [-3.0, 0.0, 0.0]
    duration_s: 24.0
    user: {kind: walker, speed_mps: 0.5, waypoints: [[5.0, 0.0]]}
    goals:
      room_b: {x_min: 3.0, y_min: -2.5, x_max: 7.5, y_max: 2.5}
    success: {exit: room_b, max_stuck_s: 10.0}

  - name: corridor-100
    description: "from a room down a 1.0 m hallway into the next room"
    map: narrow_corridor
    start: [-3.0, 0.0, 0.0]
    duration_s: 40.0
    user: {kind: walker, speed_mps: 0.5, waypoints: [[9.0, 0.0]]}
    goals:
      room_b: {x_min: 7.0, y_min: -1.8, x_max: 9.8, y_max: 1.8}
    success: {exit: room_b, max_stuck_s: 10.0}

  - name: bathroom
    description: "from the hallway through the 0.8 m bathroom door to the WC"
    map: bathroom
    start: [-2.5, 0.4, 0.0]
    duration_s: 40.0
    user: {kind: walker, speed_mps: 0.4, waypoints: [[-1.0, 0.4], [1.0, 0.4], [1.4, -0.3]]}
    goals:
      wc: {x_min: 0.9, y_min: -0.9, x_max: 1.9, y_max: 0.2}
    success: {exit: wc, max_stuck_s: 10.0}

  - name: kitchen
    description: "from the living room through the 0.9 m door down the 1.2 m galley to the window"
    map: kitchen
    start: [-3.0, 0.0, 0.0]
    duration_s: 40.0
    user: {kind: walker, speed_mps: 0.4, waypoints: [[3.2, 0.0]]}
    goals:
      galley_end: {x_min: 2.2, y_min: -0.5, x_max: 3.7, y_max: 0.5}
    success: {exit: galley_end, max_stuck_s: 10.0}

  - name: office
    description: "from the corridor through the 0.9 m door, between the desk and the cabinet, to the window side"
    map: office
    start: [-2.0, 0.0, 0.0]
    duration_s: 45.0
    user: {kind: walker, speed_mps: 0.4, waypoints: [[1.0, 0.0], [2.3, 0.35], [3.4, -0.6]]}
    goals:
      window_side: {x_min: 2.7, y_min: -1.5, x_max: 4.1, y_max: 0.2}
    success: {exit: window_side, max_stuck_s: 10.0}
