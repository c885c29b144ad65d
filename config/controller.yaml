# Whole-body controller (zmp_mm_control/nodes/controller.py, core/controller.py).
controller:
  ros__parameters:
    use_sim_time: true
    mode: lockstep               # lockstep | realtime (docs/conventions.md)
    dt: 0.001                    # [s] control period (= the plant step)
    use_reference: true          # follow the plans on /planned_trajectory (false: hold in place)
    use_zmp: false               # wait for /zmp and /com, steer the base by eqs. 28-31
    stability_enabled: true      # false: the reference's feed-forward only (paper's ablation)
    watchdog_timeout: 0.02       # [s sim time] realtime: older inputs are stale -> brake
    status_period: 0.1           # [s sim time] /controller/status period
    task: pose                   # pose (6-dof) | position (3-dof) end-effector task
    kp_position: 2500.0          # [1/s^2] K_Pr, eq. 20 (1600: tool velocity error 0.0102 m/s with zmp_shaping)
    kd_position: 100.0           # [1/s] K_Dr, eq. 20 (critically damped: 2 sqrt(K_Pr))
    kp_orientation: 400.0        # [1/s^2]
    kd_orientation: 40.0         # [1/s]
    base_share: consistent       # consistent (null-space inertia) | paper (B_n, eq. 26)
    wheel_velocity_gain: 5.0     # [1/s] K_v, eq. 27 (ZMP loop stability: K_v k (k_ps - k_ds) < 1, k ~ 0.045 s^2)
    manipulability_p: 25.0       # [1/s^2] P, eq. 40 (acceleration level)
    manipulability_d: 10.0       # [1/s] D, eq. 40
    manipulability_period: 10    # [ticks] between manipulability observer updates
    joint_damping: 2.0           # [1/s] arm damping in the last null space
    dob_enabled: true            # joint disturbance observer on every coordinate
    dob_cutoff: 400.0            # [rad/s] DOB cut-off (100: tool velocity error 0.018 m/s with zmp_shaping)
    torque_rate_limit: 20000.0   # [N m/s] largest torque change (20 N m per 1 ms tick)
    max_condition: 100000000.0   # [-] cond(J M^-1 J^T) beyond which the task is singular
    brake_arm_damping: 20.0      # [N m s/rad] safe brake: arm damping
    brake_wheel_damping: 20.0    # [N m s/rad] safe brake: wheel damping
    breakaway_friction: 0.3      # [N m] an arm joint at rest that is to accelerate gets this (the
                                 # identified friction) at once in that direction; 0 = off
    breakaway_acceleration: 0.3  # [rad/s^2] commanded joint acceleration that counts for it
    breakaway_velocity: 0.001    # [rad/s] slower = at rest (> 0)
    # Stability controller, eqs. 28-31 (used when use_zmp is true; core/stability.py)
    k_ps: 3.0                    # [1/s] ZMP error -> forward velocity
    k_ds: 2.5                    # [1/s] (COM - ZMP) damping, < k_ps
    k_ppsi: 5.0                  # [1/s] ZMP angle -> heading rate
    k_dpsi: -4.0                 # [1/s] (psi_z - psi_c) term, >= -k_ppsi: the heading follows
                                 # the COM's angle mostly (k_ppsi + k_dpsi: the ZMP's, fast part)
    damping_washout: 1.0         # [s] high-pass of the damping terms; 0 = the paper's form
    zmp_des: [0.2, 0.0]          # [m] desired ZMP in base_link (the paper: 0.2 m on x)
    zmp_shaping: true            # true: base accelerations that hold the predicted ZMP at zmp_des
                                 # (paper run: ZMP_x at the 1 m/s^2 peaks 54 -> 4.8 mm);
                                 # false: eqs. 28-30 as published (the paper's controller)
    zmp_damping: 0.05            # [s] zmp_shaping: ZMP target moves by this times (v0 - v0_cmd)
    zmp_damping_filter: 0.2      # [s] low-pass of (v0 - v0_cmd) in that term (damps the reach oscillation)
    zmp_yaw_damping: 0.02        # [m s/rad] ... and by this times the yaw rate's fast part
    zmp_yaw_washout: 0.5         # [s] the yaw rate less its low-pass of this time constant
    zmp_offset_filter: 0.02      # [s] low-pass of the observer's ZMP minus the predicted one
    zmp_target_approach: 1.0     # [s] the target approaches zmp_des from where the ZMP was
    zmp_target_window: 0.02      # [m] ... and stays this close to the static ZMP (COM + model error)
    zmp_max_acceleration: 4.0    # [m/s^2] bound on the shaping's base acceleration
    zmp_max_angular_acceleration: 3.0  # [rad/s^2]
    # Realtime fault handling (nodes/controller.py)
    stop_angular_deceleration: 2.0   # [rad/s^2] stale /zmp: the base's yaw rate stops at this
    base_stop_deceleration: 0.5  # [m/s^2] stale /zmp: the base stops at this deceleration
