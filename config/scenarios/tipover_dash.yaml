# A goal that tips a robot without stability control: the arm holds a 7.5 kg payload reached
# out in front, then a fast forward dash ends in a hard stop (2.75 m/s^2 of deceleration).
# Format: docs/scenarios.md (its "tipover" section has the measured outcomes).
name: tipover_dash
description: >
  Arm reached forward holding a 7.5 kg payload; reach 0.35 m further forward, then dash
  1.2 m forward at up to 0.8 m/s and stop hard.

plant:
  # arm_joint_1 .. arm_joint_7 [rad]: shoulder pitched forward, elbow nearly straight, tool
  # pointing down at about (0.936, 0.000, 0.654) m in odom. With the payload the true centre
  # of mass is at x = 0.369 m in base_link: 81 mm behind the casters' edge (x = 0.45 m).
  initial_arm_positions: [0.0, 1.0, 0.0, 0.6, 0.0, 1.542, 0.0]
  model_errors:            # only the payload (unknown to the controller); no link errors
    payload_mass: 7.5          # [kg] within the arm's torque limits (joint 2 ~ 130 of 200 N m)
    payload_offset: [0.0, 0.0, 0.05]   # [m] in ee_link: 5 cm beyond the tool point
    payload_radius: 0.06       # [m]

goal:
  relative: true           # positions are offsets [m] from the end-effector's current position
  # The dash tests the controller's on-line tip-over avoidance: the generator's stability
  # check would refuse it (UNSTABLE_TIMING: its braking leaves the traction front), so it is off.
  stability_check: false
  limits:
    linear_velocity: 1.0       # [m/s]
    linear_acceleration: 2.75  # [m/s^2]
    linear_jerk: 500.0         # [m/s^3]
    angular_velocity: 0.5      # [rad/s]
    angular_acceleration: 2.0  # [rad/s^2]
    angular_jerk: 50.0         # [rad/s^3]
  waypoints:               # timed: each waypoint reached at its time_from_start [s], at rest
    - {position: [0.35, 0.0, 0.0], time_from_start: 5.0, stop: true}
    - {position: [1.55, 0.0, 0.0], time_from_start: 6.8, stop: true}
