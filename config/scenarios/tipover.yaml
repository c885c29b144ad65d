# A goal that tips a robot without stability control: the arm reaches forward, then a fast
# forward motion ends in a hard stop (5 m/s^2 of deceleration). The plant section (arm extended
# forward, payload) is to be tuned: see docs/scenarios.md.
name: tipover
description: >
  Reach forward and down, then dash 1.2 m forward at up to 1 m/s and stop hard.

goal:
  relative: true           # positions are offsets [m] from the end-effector's current position
  limits:
    linear_velocity: 1.0       # [m/s]
    linear_acceleration: 5.0   # [m/s^2]
    linear_jerk: 500.0         # [m/s^3]
    angular_velocity: 0.5      # [rad/s]
    angular_acceleration: 2.0  # [rad/s^2]
    angular_jerk: 50.0         # [rad/s^3]
  waypoints:               # timed: each waypoint reached at its time_from_start [s], at rest
    - {position: [0.35, 0.0, -0.15], time_from_start: 5.0, stop: true}
    - {position: [1.55, 0.0, -0.15], time_from_start: 6.8, stop: true}
