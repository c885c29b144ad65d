"""Unit, description and bounds of the config dataclasses whose own files do not carry them:
ControllerConfig (core/controller.py), StabilityGains (core/stability.py), ZmpObserverParams
(core/zmp_dob.py). The default stays the dataclass's; every field needs an entry here (None:
no ROS parameter), which test/ros/test_parameter_sources.py checks.
"""
from __future__ import annotations

from typing import Any

from .parameters import Param


def positive(unit: str, description: str, **kwargs: Any) -> Param:
    """A Param for a number > 0."""
    return Param(unit, description, minimum=0.0, exclusive_minimum=True, **kwargs)


def non_negative(unit: str, description: str, **kwargs: Any) -> Param:
    """A Param for a number >= 0."""
    return Param(unit, description, minimum=0.0, **kwargs)


P, POS, NN = Param, positive, non_negative

CONTROLLER: dict[str, Param | None] = {
    'task': P('-', "end-effector task: 'pose' (6-dof) or 'position' (3-dof)",
              choices=('pose', 'position')),
    'kp_position': POS('1/s^2', 'K_Pr of eq. 20'),
    'kd_position': NN('1/s', 'K_Dr of eq. 20'),
    'kp_orientation': NN('1/s^2', 'orientation stiffness'),
    'kd_orientation': NN('1/s', 'orientation damping'),
    'base_share': P('-', "'consistent' (null-space inertia) or 'paper' (B_n of eq. 26)",
                    choices=('consistent', 'paper')),
    'wheel_velocity_gain': NN('1/s', 'K_v of eq. 27'),
    'manipulability_p': NN('1/s^2', 'P of eq. 40'),
    'manipulability_d': NN('1/s', 'D of eq. 40'),
    'manipulability_period': P('ticks', 'between manipulability observer updates',
                               minimum=1, integer=True),
    'joint_damping': NN('1/s', 'arm damping in the last null space'),
    'dob_enabled': P('-', 'joint disturbance observer on every coordinate'),
    'dob_cutoff': POS('rad/s', 'joint DOB cut-off'),
    'dob_limit_band': POS('rad', 'within this of a position limit the joint DOB does not '
                          'push the joint toward it'),
    'payload_estimation': P('-', "learn the tool's payload from the joint DOB into the "
                            "controller's model"),
    'payload_time_constant': POS('s', "the model's payload approaches the fit with this"),
    'payload_window': POS('s', 'forgetting time of the samples of the payload fit'),
    'payload_max_mass': NN('kg', 'the payload fit is held within this'),
    'payload_dead_band': NN('kg', "of the payload fit the controller's model is not given"),
    'payload_offset': NN('m', 'the model holds the payload this far along the tool axis'),
    'torque_rate_limit': POS('N m/s', 'largest change of a joint torque'),
    'max_condition': POS('-', 'cond(J M^-1 J^T) beyond which the task is singular'),
    'brake_arm_damping': NN('N m s/rad', 'arm damping in the safe brake'),
    'brake_wheel_damping': NN('N m s/rad', 'wheel damping in the safe brake'),
    'zmp_damping': NN('s', 'zmp_shaping: the ZMP target moves by this times (v0 - v0_cmd)'),
    'zmp_damping_filter': NN('s', 'low-pass of (v0 - v0_cmd) in that term'),
    'zmp_yaw_damping': NN('m s/rad', "... and by this times the yaw rate's fast part"),
    'zmp_yaw_washout': NN('s', 'the yaw rate less its low-pass of this time constant'),
    'zmp_offset_filter': NN('s', "low-pass of the observer's ZMP minus the predicted one"),
    'zmp_target_approach': NN('s', 'time constant of the target approaching zmp_des from '
                              'where the ZMP was'),
    'zmp_target_window': NN('m', 'the target stays this close to the static ZMP'),
    'reach_deadband': NN('m', "change of the tool's reach from the arm's mount the reach loop "
                         'leaves alone'),
    'bearing_deadband': NN('rad', "change of the tool's bearing from the heading it leaves "
                           'alone'),
    'reach_stiffness': NN('1/s^2', 'reach loop: base acceleration per unit beyond the band'),
    'reach_damping': NN('1/s', 'reach loop: base acceleration per unit rate beyond it'),
    'reach_damping_ramp': POS('-', 'share of the deadband over which the damping fades in'),
    'reach_deceleration': POS('m/s^2', 'the band applies to the change at which the present '
                              'rate could be stopped at this rate (rad/s^2 for the bearing)'),
    'reach_elbow_min': NN('rad', 'reach loop: the band moves so that the elbow (arm_joint_4) '
                          'stays at least this bent'),
    'reach_elbow_max': NN('rad', '... and at most this bent'),
    'reverse_heading_gain': NN('1/s', "with the tool moving backward: heading error from its "
                               "reversed direction of motion -> yaw rate; 0: off"),
    'reverse_yaw_damping': NN('1/s', '... yaw rate error -> yaw acceleration'),
    'zmp_band': NN('m', 'the shaping keeps the predicted ZMP this far inside the polygon'),
    'traction_coefficient': NN('-', 'wheel-floor friction the ZMP band counts on (the ZMP is '
                                    'kept where the wheels brake without slipping); 0: off'),
    'zmp_max_acceleration': NN('m/s^2', "bound on the shaping's base acceleration"),
    'zmp_max_angular_acceleration': NN('rad/s^2', "bound on the shaping's yaw acceleration"),
    'breakaway_friction': NN('N m', 'identified friction given at once to an arm joint at '
                             'rest that is to accelerate; 0 = off'),
    'breakaway_acceleration': NN('rad/s^2', 'commanded joint acceleration that counts for it'),
    'breakaway_velocity': POS('rad/s', 'slower = at rest'),
}

STABILITY: dict[str, Param | None] = {
    'k_ps': POS('1/s', 'eq. 28: ZMP error -> forward velocity'),
    'k_ds': NN('1/s', 'eq. 28: (COM - ZMP) damping, < k_ps'),
    'k_ppsi': NN('1/s', 'eq. 29: ZMP angle -> heading rate'),
    'k_dpsi': P('1/s', 'eq. 29: (psi_z - psi_c) damping, >= -k_ppsi'),
    'zmp_des': P('m', 'desired ZMP (x, y) in base_link; inside the support polygon'),
    'zmp_des_margin': None,
    'heading_min_distance': None,
    'damping_washout': NN('s', 'high-pass time constant of the damping terms; 0 = paper form'),
}

ZMP_OBSERVER: dict[str, Param | None] = {
    'dob_cutoff': POS('rad/s', 'joint disturbance observer cut-off'),
    'coulomb_friction': NN('N m', 'identified Coulomb friction of the arm joints when moving',
                           ros_name='friction.coulomb'),
    'friction_velocity_threshold': POS('rad/s', 'below this joint speed the static friction '
                                       'is unknown and taken as 0',
                                       ros_name='friction.velocity_threshold'),
    'static_friction_band': NN('N m', "a stuck joint's friction is within +- this; of its "
                               "disturbance only what lies beyond it is the wrench's (eq. 15)",
                               ros_name='friction.static_band'),
    'stuck_joint_weight': P('-', "a joint at rest's weight in eq. 15's least squares; 1 with "
                            "wrench_hold 0 = the paper's pseudo-inverse", minimum=0.0,
                            maximum=1.0),
    'stuck_memory': NN('s', 'a joint counts as at rest this long after it last was'),
    'wrench_hold': NN('m', 'pull toward the last wrench of what the moving joints cannot see'),
    'acceleration_cutoff': NN('rad/s', 'low-pass on the differenced velocities; 0 = none'),
    'acceleration_window': P('samples', 'velocities differenced over 1 or 2 sampling intervals '
                             '(2: centred, blind to a period-2 torque chatter)', minimum=1,
                             maximum=2, integer=True),
    'wrench_damping': NN('-', 'damping of the pseudo-inverse of J^T (eq. 15); 0 = exact'),
    'wheel_spin': P('-', "add the wheels' spin momentum rate"),
    'zmp_form': P('-', "which DOB form /zmp publishes: 'exact' (single fraction), 'paper' "
                  "(eqs. 16-19 additive) or 'classic' (eqs. 9-10)",
                  choices=('paper', 'exact', 'classic')),
    'max_dt': POS('s', 'a longer gap between states restarts the observer'),
}


def _scaling(unit: str, description: str, **kwargs: Any) -> Param:
    return Param(unit, description, read_only=True, **kwargs)


SPEED_SCALING: dict[str, Param | None] = {
    name: _scaling(unit, text, ros_name=f'speed_scaling.{name}')
    for name, unit, text in (
        ('enabled', '-', 'stability slows the task (false: the plan at its own pace)'),
        ('margin_slow', 'm', 'ZMP margin below which the task slows'),
        ('margin_stop', 'm', 'ZMP margin at which it stops'),
        ('reach_slow', 'm', "projected change of the tool's reach beyond which it slows"),
        ('reach_stop', 'm', '... at which it stops'),
        ('bearing_slow', 'rad', "projected change of the tool's bearing beyond which it "
         'slows'),
        ('bearing_stop', 'rad', '... at which it stops'),
        ('joint_limit_slow', 'rad', "an arm joint's projected slack to its limit below which "
         'it slows'),
        ('joint_limit_stop', 'rad', '... at which it stops'),
        ('joint_limit_deceleration', 'rad/s^2', 'the slack is projected at this stopping rate'),
        ('acceleration_limit', 'm/s^2', "the plan's tool acceleration is scaled to at most "
         'this'),
        ('preview', 's', 'plan time looked ahead for that'),
        ('preview_rate', '1/s', 'largest rate at which the scaling falls for the preview'),
        ('fall_rate', '1/s', 'largest rate at which the scaling falls'),
        ('rise_rate', '1/s', 'largest rate at which it recovers'),
        ('max_f_acceleration', '1/s^2', "bound on the scaling's second derivative"),
        ('time_constant', 's', "the scaling's approach to its target"),
        ('stall_timeout', 's', 'a plan that advanced less than stall_level times this in '
         'the last stall_timeout is aborted (stalled or crawling)'),
        ('stall_level', '-', 'see stall_timeout'),
        ('settle_zmp', 'm', 'a plan from rest waits until the observed ZMP is this close to '
         "the shaping's target ..."),
        ('settle_speed', 'm/s', '... the base slower than this ...'),
        ('settle_yaw_rate', 'rad/s', '... and turning slower than this ...'),
        ('settle_time', 's', '... for this long'),
        ('settle_timeout', 's', 'it waits at most this long, then starts unsettled; 0: no '
         'wait'),
    )
}
