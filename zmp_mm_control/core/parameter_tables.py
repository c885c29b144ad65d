"""Unit, description and bounds of the config dataclasses whose own files do not carry them:
ControllerConfig (core/controller.py), StabilityGains (core/stability.py), ZmpObserverParams
(core/zmp_dob.py). The default stays the dataclass's; every field needs an entry here (None:
no ROS parameter), which test/core/test_parameter_sources.py checks.
"""
from __future__ import annotations

from .parameters import Param

P = Param
POS = {'minimum': 0.0, 'exclusive_minimum': True}    # > 0
NONNEG = {'minimum': 0.0}                            # >= 0

CONTROLLER: dict[str, Param | None] = {
    'task': P('-', "end-effector task: 'pose' (6-dof) or 'position' (3-dof)",
              choices=('pose', 'position')),
    'kp_position': P('1/s^2', 'K_Pr of eq. 20', **POS),
    'kd_position': P('1/s', 'K_Dr of eq. 20', **NONNEG),
    'kp_orientation': P('1/s^2', 'orientation stiffness', **NONNEG),
    'kd_orientation': P('1/s', 'orientation damping', **NONNEG),
    'base_share': P('-', "'consistent' (null-space inertia) or 'paper' (B_n of eq. 26)",
                    choices=('consistent', 'paper')),
    'wheel_velocity_gain': P('1/s', 'K_v of eq. 27', **NONNEG),
    'manipulability_p': P('1/s^2', 'P of eq. 40', **NONNEG),
    'manipulability_d': P('1/s', 'D of eq. 40', **NONNEG),
    'manipulability_period': P('ticks', 'between manipulability observer updates', minimum=1,
                               integer=True),
    'joint_damping': P('1/s', 'arm damping in the last null space', **NONNEG),
    'dob_enabled': P('-', 'joint disturbance observer on every coordinate'),
    'dob_cutoff': P('rad/s', 'joint DOB cut-off', **POS),
    'torque_rate_limit': P('N m/s', 'largest change of a joint torque', **POS),
    'max_condition': P('-', 'cond(J M^-1 J^T) beyond which the task is singular', **POS),
    'brake_arm_damping': P('N m s/rad', 'arm damping in the safe brake', **NONNEG),
    'brake_wheel_damping': P('N m s/rad', 'wheel damping in the safe brake', **NONNEG),
    'zmp_damping': P('s', 'zmp_shaping: the ZMP target moves by this times (v0 - v0_cmd)',
                     **NONNEG),
    'zmp_damping_filter': P('s', 'low-pass of (v0 - v0_cmd) in that term', **NONNEG),
    'zmp_yaw_damping': P('m s/rad', "... and by this times the yaw rate's fast part", **NONNEG),
    'zmp_yaw_washout': P('s', 'the yaw rate less its low-pass of this time constant', **NONNEG),
    'zmp_offset_filter': P('s', "low-pass of the observer's ZMP minus the predicted one",
                           **NONNEG),
    'zmp_target_approach': P('s', 'time constant of the target approaching zmp_des from '
                             'where the ZMP was', **NONNEG),
    'zmp_target_window': P('m', 'the target stays this close to the static ZMP', **NONNEG),
    'zmp_max_acceleration': P('m/s^2', "bound on the shaping's base acceleration", **NONNEG),
    'zmp_max_angular_acceleration': P('rad/s^2', "bound on the shaping's yaw acceleration",
                                      **NONNEG),
    'breakaway_friction': P('N m', 'identified friction given at once to an arm joint at rest '
                            'that is to accelerate; 0 = off', **NONNEG),
    'breakaway_acceleration': P('rad/s^2', 'commanded joint acceleration that counts for it',
                                **NONNEG),
    'breakaway_velocity': P('rad/s', 'slower = at rest', **POS),
}

STABILITY: dict[str, Param | None] = {
    'k_ps': P('1/s', 'eq. 28: ZMP error -> forward velocity', **POS),
    'k_ds': P('1/s', 'eq. 28: (COM - ZMP) damping, < k_ps', **NONNEG),
    'k_ppsi': P('1/s', 'eq. 29: ZMP angle -> heading rate', **NONNEG),
    'k_dpsi': P('1/s', 'eq. 29: (psi_z - psi_c) damping, >= -k_ppsi'),
    'zmp_des': P('m', 'desired ZMP (x, y) in base_link; inside the support polygon'),
    'zmp_des_margin': None,
    'heading_min_distance': None,
    'damping_washout': P('s', 'high-pass time constant of the damping terms; 0 = paper form',
                         **NONNEG),
}

ZMP_OBSERVER: dict[str, Param | None] = {
    'dob_cutoff': P('rad/s', 'joint disturbance observer cut-off', **POS),
    'coulomb_friction': P('N m', 'identified Coulomb friction of the arm joints when moving',
                          ros_name='friction.coulomb', **NONNEG),
    'friction_velocity_threshold': P('rad/s', 'below this joint speed the static friction is '
                                     'unknown and taken as 0',
                                     ros_name='friction.velocity_threshold', **POS),
    'static_friction_band': P('N m', "a stuck joint's friction is within +- this; of its "
                              "disturbance only what lies beyond it is the wrench's (eq. 15)",
                              ros_name='friction.static_band', **NONNEG),
    'stuck_joint_weight': P('-', "a joint at rest's weight in eq. 15's least squares; 1 with "
                            "wrench_hold 0 = the paper's pseudo-inverse", minimum=0.0,
                            maximum=1.0),
    'stuck_memory': P('s', 'a joint counts as at rest this long after it last was', **NONNEG),
    'wrench_hold': P('m', 'pull toward the last wrench of what the moving joints cannot see',
                     **NONNEG),
    'acceleration_cutoff': P('rad/s', 'low-pass on the differenced velocities; 0 = none',
                             **NONNEG),
    'wrench_damping': P('-', 'damping of the pseudo-inverse of J^T (eq. 15); 0 = exact',
                        **NONNEG),
    'wheel_spin': P('-', "add the wheels' spin momentum rate"),
    'zmp_form': P('-', "which DOB form /zmp publishes: 'exact' (single fraction), 'paper' "
                  "(eqs. 16-19 additive) or 'classic' (eqs. 9-10)",
                  choices=('paper', 'exact', 'classic')),
    'max_dt': P('s', 'a longer gap between states restarts the observer', **POS),
}
