# A motion that tips the robot over without stability control: the arm holds a 7.5 kg payload
# reached out in front, then carries it 0.5 m to the left (and 0.3 m back) slowly. The base
# follows the reference's feed-forward only (no turn), the centre of mass leaves the support
# polygon over its left edge, and the robot tips; with the stability controller the base turns
# and drives under the payload (eqs. 28-31) and the robot stays upright.
# Format: docs/scenarios.md. The faster forward-dash variant is tipover_dash.yaml.
name: tipover
description: >
  Arm reached forward holding a 7.5 kg payload; carry it 0.5 m to the left and 0.3 m back at
  up to 0.08 m/s.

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
  limits:
    linear_velocity: 0.08      # [m/s]
    linear_acceleration: 0.3   # [m/s^2]
    linear_jerk: 5.0           # [m/s^3]
    angular_velocity: 0.3      # [rad/s]
    angular_acceleration: 0.5  # [rad/s^2]
    angular_jerk: 5.0          # [rad/s^3]
  waypoints:
    # 0.5 m lateral is what the generator's reach check allows along the base path
    - {position: [-0.3, 0.5, 0.0], stop: true}
