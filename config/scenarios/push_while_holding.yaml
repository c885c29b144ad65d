# A push at the tool while the robot holds still (docs/disturbances.md): the paper's start pose,
# a short slow move of the tool, then a push forward at the tool while it holds the end pose.
# Format: docs/scenarios.md. Positions [m] in odom; disturbance times [s sim time] from t = 0.
name: push_while_holding
description: >
  From the paper's start pose the tool moves 5 cm forward at 5 cm/s and holds there; at 3 s a
  5 N s push forward at the tool (50 N for 0.1 s) tilts it towards its casters.

plant:
  # arm_joint_1 .. arm_joint_7 [rad]: the paper's start pose, tool at about (0.60, 0, 0.95) m
  initial_arm_positions: [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]
  disturbances:
    - {push: {time: 3.0, impulse: [5.0, 0.0, 0.0], at: tool, duration: 0.1}}    # [s], [N s], [s]

goal:
  relative: true           # positions are offsets from the tool's pose at the goal's start
  limits:
    linear_velocity: 0.05      # [m/s]
    linear_acceleration: 0.5   # [m/s^2]
  waypoints:
    - {position: [0.05, 0.0, 0.0], stop: true}
