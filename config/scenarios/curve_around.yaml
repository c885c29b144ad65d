# A closed loop at the generator's default limits (0.25 m/s, 1 m/s^2): forward 0.6 m, then once
# around a circle of 0.6 m radius and back; the base turns through a full turn to follow the
# tool. From the paper's start pose with the default model errors. Format: docs/scenarios.md.
name: curve_around
description: >
  Forward to (1.2, 0, 0.95), then around a circle of 0.6 m radius centred at (1.8, 0, 0.95),
  blended through eight points, back to (1.2, 0, 0.95).

plant:
  initial_arm_positions: [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]

goal:
  relative: false          # positions are absolute in odom
  waypoints:
    - {position: [1.2, 0.0, 0.95], stop: false}
    - {position: [1.37574, 0.42426, 0.95], stop: false}
    - {position: [1.8, 0.6, 0.95], stop: false}
    - {position: [2.22426, 0.42426, 0.95], stop: false}
    - {position: [2.4, 0.0, 0.95], stop: false}
    - {position: [2.22426, -0.42426, 0.95], stop: false}
    - {position: [1.8, -0.6, 0.95], stop: false}
    - {position: [1.37574, -0.42426, 0.95], stop: false}
    - {position: [1.2, 0.0, 0.95], stop: true}
