# A goal anywhere on the floor: 2 m to the left of the tool at the generator's default limits
# (0.25 m/s, 1 m/s^2), rest to rest; the base turns toward it and drives. From the paper's start
# pose with the default model errors. Format: docs/scenarios.md.
name: side_left_2m
description: >
  The tool moves 2 m to the left (relative to where it is) at the default limits, rest to rest.

plant:
  initial_arm_positions: [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]

goal:
  relative: true           # positions are offsets [m] from the end-effector's current position
  waypoints:
    - {position: [0.0, 2.0, 0.0], stop: true}
