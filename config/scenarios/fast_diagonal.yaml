# Beyond the paper's speed: a diagonal descent (1.0, 0.5, -0.3) m at 1.0 m/s and 3 m/s^2, rest to rest, from the paper's start pose with the default
# model errors. Survived through speed scaling (docs/speed_scaling.md). Format: docs/scenarios.md.
name: fast_diagonal
description: >
  The tool moves a diagonal descent (1.0, 0.5, -0.3) m at 1.0 m/s and 3 m/s^2 (relative to where it is), rest to rest.

plant:
  initial_arm_positions: [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]

goal:
  relative: true           # positions are offsets [m] from the end-effector's current position
  limits:
    linear_velocity: 1.0       # [m/s]
    linear_acceleration: 3.0   # [m/s^2]
  waypoints:
    - {position: [1.0, 0.5, -0.3], stop: true}
