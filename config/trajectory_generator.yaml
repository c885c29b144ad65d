# trajectory_generator: goal validation and the jerk-limited end-effector plan.
# Units in the comments; every value is validated at start and on change (docs/trajectory.md).
trajectory_generator:
  ros__parameters:
    use_sim_time: true              # lockstep: stamps come from /clock
    limits:                         # on the norms of the end-effector motion in odom
      linear_velocity: 0.25         # [m/s]      (0, 5]
      linear_acceleration: 1.0      # [m/s^2]    (0, 50]
      linear_jerk: 50.0             # [m/s^3]    (0, 1e4]
      angular_velocity: 0.5         # [rad/s]    (0, 10]
      angular_acceleration: 2.0     # [rad/s^2]  (0, 100]
      angular_jerk: 50.0            # [rad/s^3]  (0, 1e4]
    workspace:
      min_height: 0.05              # [m] lowest tool-point height of a waypoint, [0, 1]
      reach_margin: 0.05            # [m] kept off the stretched arm's reach, [0, 0.5]
    quaternion_tolerance: 0.001     # [-] accepted | |q| - 1 | of goal orientations
    blend: true                     # [-] blend pass-through waypoints (false: stop at each)
    plan_spacing: 0.02              # [s] between the samples of /planned_trajectory
    path_resolution: 0.1            # [s] time between poses of /planned_path
