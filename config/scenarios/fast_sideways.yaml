# Beyond the paper's speed: 0.5 m to the left at 0.5 m/s and 2 m/s^2, rest to rest, from the paper's start pose with the default
# model errors. Survived through speed scaling (docs/speed_scaling.md). Format: docs/scenarios.md.
name: fast_sideways
description: >
  The tool moves 0.5 m to the left at 0.5 m/s and 2 m/s^2 (relative to where it is), rest to rest.

plant:
  initial_arm_positions: [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]

goal:
  relative: true           # positions are offsets [m] from the end-effector's current position
  limits:
    linear_velocity: 0.5       # [m/s]
    linear_acceleration: 2.0   # [m/s^2]
  waypoints:
    - {position: [0.0, 0.5, 0.0], stop: true}
