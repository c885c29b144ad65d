# The dash's 7.5 kg payload reached out, then forward-left and back: the hard stop before the
# turn-back asks the base to brake harder than its wheels' grip allows (docs/zmp.md, "The
# traction front"). Format: docs/scenarios.md.
name: payload_reversal
description: >
  Arm reached forward holding a 7.5 kg payload; the tool 0.3 m forward, 0.5 m left and 0.1 m
  up, then back to 0.9 m behind and 0.2 m left of its start, 0.2 m lower, at up to 0.8 m/s
  and 2.5 m/s^2.

plant:
  initial_arm_positions: [0.0, 1.0, 0.0, 0.6, 0.0, 1.542, 0.0]
  model_errors:            # only the payload (unknown to the controller); no link errors
    payload_mass: 7.5
    payload_offset: [0.0, 0.0, 0.05]
    payload_radius: 0.06

goal:
  relative: true           # offsets [m] from the end-effector's start
  limits: {linear_velocity: 0.8, linear_acceleration: 2.5}
  waypoints:
    - {position: [0.3, 0.5, 0.1]}
    - {position: [-0.9, 0.2, -0.2]}
