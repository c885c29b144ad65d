# The dash's 7.5 kg payload reached out, then a zigzag that stops and turns back twice at the
# generator's upper limits (1 m/s, 3 m/s^2): at the old 2 m/s^2 acceleration preview the base
# braked behind the tool, the elbow folded into its stop and the robot tipped (docs/zmp.md).
# Format: docs/scenarios.md.
name: payload_zigzag
description: >
  Arm reached forward holding a 7.5 kg payload; the tool to (0.5, 0.5, -0.1), (-0.5, 0.5, 0.1)
  and (0.5, -0.5, 0) m from its start, stopping at each, at up to 1 m/s and 3 m/s^2.

plant:
  initial_arm_positions: [0.0, 1.0, 0.0, 0.6, 0.0, 1.542, 0.0]
  model_errors:
    payload_mass: 7.5
    payload_offset: [0.0, 0.0, 0.05]
    payload_radius: 0.06

goal:
  relative: true
  limits: {linear_velocity: 1.0, linear_acceleration: 3.0}
  waypoints:
    - {position: [0.5, 0.5, -0.1]}
    - {position: [-0.5, 0.5, 0.1]}
    - {position: [0.5, -0.5, 0.0]}
