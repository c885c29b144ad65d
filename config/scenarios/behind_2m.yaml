# A goal anywhere on the floor: 2 m behind the tool, then 1.5 m back to the right of the
# start, at the generator's default limits (0.25 m/s, 1 m/s^2); the base reverses, then turns.
# From the paper's start pose with the default model errors. Format: docs/scenarios.md.
name: behind_2m
description: >
  The tool moves 2 m back, stops, then to 1.5 m right of its start (relative to where it
  starts), at the default limits.

plant:
  initial_arm_positions: [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]

goal:
  relative: true
  waypoints:
    - {position: [-2.0, 0.0, 0.0], stop: true}
    - {position: [0.0, -1.5, 0.0], stop: true}
