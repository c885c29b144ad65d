# The paper's run (Mohy El Dine et al., ROBIO 2018, figs. 5, 6, 9): about 30 s of end-effector
# motion in x, y and z, |v| up to 0.1 m/s, acceleration peaks of 1 m/s^2, from the home pose.
# Format: docs/scenarios.md. Positions [m] and orientations [x, y, z, w] in odom.
name: paper
description: >
  End-effector trajectory like the paper's figures 5, 6 and 9: forward, sideways and up and
  down over about 3 m, with a turn of the tool about z and back, stopping at three waypoints.

plant:
  # The robot starts with its base at (0, 0, 0) in odom and the arm in this configuration:
  # arm_joint_1 .. arm_joint_7 [rad], elbow bent, tool pointing down at about
  # (0.600, 0.000, 0.950) m in odom (computed with core.model: RobotModel.ee_placement).
  initial_arm_positions: [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]

goal:
  relative: false          # positions are absolute in odom
  limits:                  # applied to the trajectory_generator by scripts/send_goal
    linear_velocity: 0.1       # [m/s]
    linear_acceleration: 1.0   # [m/s^2]
    linear_jerk: 50.0          # [m/s^3] (0.02 s acceleration ramps)
    angular_velocity: 0.3      # [rad/s]
    angular_acceleration: 1.0  # [rad/s^2]
    angular_jerk: 50.0         # [rad/s^3]
  waypoints:
    # orientation omitted: keep the previous waypoint's (the first: the current one)
    - {position: [1.30, 0.00, 0.95], stop: true}
    - {position: [1.70, 0.25, 1.05], stop: false}
    - {position: [2.30, 0.25, 1.05], orientation: [-0.149438, 0.988771, 0.0, 0.0], stop: true}
    - {position: [2.70, -0.05, 0.90], stop: false}
    - {position: [3.20, -0.05, 0.90], orientation: [0.0, 1.0, 0.0, 0.0], stop: true}
