# plant: the PyBullet world behind ROS topics (docs/plant.md). ROS parameters file:
#   plant --ros-args --params-file config/plant.yaml -p mode:=realtime
# Units in the comments; every value is validated at start (a bad one stops the node, named).
# All but watchdog_timeout and realtime_factor are read-only after start.
plant:
  ros__parameters:
    mode: lockstep            # [-] lockstep | realtime (docs/conventions.md, "Lockstep")
    dt: 0.001                 # [s] physics step, (0, 0.01], a whole number of ns
    gui: false                # [-] PyBullet GUI (needs a display)
    scenario: ''              # [-] name under config/scenarios/ or a path; '' = none
    model_errors: default     # [-] default | none: when the scenario's plant: gives none
    watchdog_timeout: 0.02    # [s sim time] realtime: brake when the newest command is older
    realtime_factor: 1.0      # [-] realtime: sim time per wall time aimed at, > 0
    status_period: 0.1        # [s wall time] period of /plant/status, > 0
    start_after_subscribers: ''  # [-] lockstep: hold the first state until these nodes
                              #     (comma-separated names) subscribe to /joint_states
    duration: 0.0             # [s sim time] stop (braked, final status) here; 0 = forever
    gravity: 9.81             # [m/s^2]
    static_friction: 0.5      # [N m] arm joints, below stiction_velocity
    dynamic_friction: 0.3     # [N m] arm joints, moving; <= static_friction
    stiction_velocity: 0.001  # [rad/s]
    rolling_resistance: 0.01  # [-] wheel rolling resistance coefficient c_rr (torque c_rr N R)
    wheel_friction: 1.0       # [-] wheel-ground Coulomb coefficient
    tilt_limit: 0.1           # [rad] base tilt from vertical reported as tipped
    lift_time: 0.1            # [s sim time] a wheel off the ground this long: tipped (a bounce unloads a light wheel for some ms)
    settle_time: 0.3          # [s sim time] braked settling on the ground before t = 0
    solver_iterations: 100    # [-] PyBullet constraint solver iterations, >= 1
