# A closed loop at the generator's upper limits (1 m/s, 3 m/s^2) from the curve's start pose,
# with the default model errors: left, ahead, right and back to the start, stopping at each.
# Format: docs/scenarios.md.
name: fast_loop
description: >
  The tool to (0.5, 0.6, 0), (1.0, 0, 0), (0.5, -0.6, 0) and back to (0, 0, 0) m from its start,
  stopping at each, at up to 1 m/s and 3 m/s^2.

plant:
  initial_arm_positions: [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]

goal:
  relative: true
  limits: {linear_velocity: 1.0, linear_acceleration: 3.0}
  waypoints:
    - {position: [0.5, 0.6, 0.0]}
    - {position: [1.0, 0.0, 0.0]}
    - {position: [0.5, -0.6, 0.0]}
    - {position: [0.0, 0.0, 0.0]}
