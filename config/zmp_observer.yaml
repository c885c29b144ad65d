# zmp_observer: the ZMP disturbance observer (eqs. 9-19) and the stability margins (docs/zmp.md).
# Units in the comments; every value is validated at start and on change (a bad one is refused
# naming it; at start the node exits non-zero).
zmp_observer:
  ros__parameters:
    use_sim_time: true              # lockstep: stamps come from the plant's states
    dob_cutoff: 400.0               # [rad/s] joint disturbance observer cut-off, > 0 (100 lags the payload in 0.1 s pulses)
    friction:                       # the arm joints' friction as identified (plant: 0.3 moving)
      coulomb: 0.3                  # [N m] removed from the applied torque of a moving joint, >= 0
      velocity_threshold: 0.001     # [rad/s] slower = at rest: static friction unknown, taken as 0
      static_band: 0.5              # [N m] a stuck joint's friction is within +- this (plant: 0.5), >= 0
    stuck_joint_weight: 0.0         # [-] a joint at rest in eq. 15's least squares, [0, 1]; 1 and wrench_hold 0 = the paper's
    stuck_memory: 0.01              # [s] a joint counts as at rest this long after it was (the DOB's low-pass), >= 0
    wrench_hold: 0.03               # [m] pull toward the last wrench of what the moving joints cannot see, >= 0
    acceleration_cutoff: 0.0        # [rad/s] low-pass on the differenced velocities; 0 = none
    acceleration_window: 2          # [samples] velocities differenced over 1 or 2 intervals (2: centred; docs/zmp.md)
    wrench_damping: 0.001           # [-] damping of the pseudo-inverse of J^T (eq. 15); 0 = exact
    wheel_spin: true                # [-] include the wheels' spin momentum rate
    zmp_form: exact                 # [-] which DOB form /zmp publishes: exact | paper
    marker_rate: 20.0               # [Hz] /markers per second of sim time; 0 = off
    max_dt: 0.1                     # [s] a longer gap between states restarts the observer
    pairing_window: 200             # [-] unpaired messages kept per topic, [1, 100000]
