"""The controller's plain data: what it reads (Observation, Reference, BaseCommand), what it
gives (Command) and the reduced dynamics of a tick."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

NU = 9   # reduced coordinates [v0, psi0_dot, q1..q7]


@dataclass
class Observation:
    """What the controller reads at one tick (SI units, odom / joint order as docs say)."""
    t: float                          # [s] sim time
    arm_position: np.ndarray          # (7,) [rad]
    arm_velocity: np.ndarray          # (7,) [rad/s]
    wheel_velocity: np.ndarray        # (2,) [left, right] [rad/s]
    base_pose: np.ndarray             # (3,) x [m], y [m], yaw [rad] in odom
    base_velocity: np.ndarray         # (2,) forward speed [m/s], yaw rate [rad/s]
    applied_effort: np.ndarray | None = None   # (9,) joint order, applied over the last tick


@dataclass
class Reference:
    """End-effector reference in odom: pose, twist, acceleration."""
    position: np.ndarray                       # (3,) [m]
    quaternion: np.ndarray                     # (4,) x y z w
    linear_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))       # [m/s]
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))      # [rad/s]
    linear_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))   # [m/s^2]
    angular_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [rad/s^2]


@dataclass(frozen=True)
class BaseCommand:
    """The base's command (eqs. 28-30): forward speed, yaw rate and their rates."""
    v0: float = 0.0           # [m/s]
    psi0_dot: float = 0.0     # [rad/s]
    v0_dot: float = 0.0       # [m/s^2]
    psi0_ddot: float = 0.0    # [rad/s^2]


@dataclass(frozen=True)
class ZmpShapingInput:
    """ZMP shaping on for a tick (core/zmp_shaping.py): the base gets the accelerations that
    hold the predicted ZMP at `target` instead of following the base command's rates; its
    v0 and psi0_dot are then the velocities the shaping's damping refers to."""
    target: tuple = (0.2, 0.0)          # [m] base_link
    measured: tuple | None = None       # [m] base_link, the observer's ZMP of the last interval
    reference_velocity: tuple = (0.0, 0.0)   # [m/s] odom, the tool reference's (x, y)


@dataclass
class Command:
    effort: np.ndarray            # (9,) joint order [N m], saturated and rate limited
    mode: str                     # 'hold', 'tracking' or 'brake'
    reason: str = ''
    saturated: bool = False
    base_command: BaseCommand = BaseCommand()
    ee_position: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    ee_quaternion: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    ee_twist: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))  # odom [lin; ang]
    manipulability: float = float('nan')
    disturbance: np.ndarray = field(default_factory=lambda: np.zeros(NU))     # DOB estimate
    payload_mass: float = 0.0     # [kg] the payload in the controller's model ...
    payload_com: np.ndarray = field(default_factory=lambda: np.zeros(3))      # [m] ... ee_link
    compute_time: float = 0.0     # [s] wall time of this step


@dataclass(frozen=True)
class ReducedDynamics:
    M: np.ndarray          # (9, 9) [kg, kg m, kg m^2]
    h: np.ndarray          # (9,)
    J: np.ndarray          # (n, 9) tool Jacobian on nu
    drift: np.ndarray      # (n,)
    S: np.ndarray          # (10, 9) qdot = S nu
    Sdot_nu: np.ndarray    # (10,)
    qdot: np.ndarray       # (10,)
    J_full: np.ndarray     # (6, 10) tool Jacobian on qdot, odom axes
    oMe: pin.SE3           # tool placement in odom


class Dynamics(NamedTuple):
    """ReducedDynamics's fields in its order, for the controller's own use."""
    M: np.ndarray
    h: np.ndarray
    J: np.ndarray
    drift: np.ndarray
    S: np.ndarray
    Sdot_nu: np.ndarray
    qdot: np.ndarray
    J_full: np.ndarray
    oMe: pin.SE3
