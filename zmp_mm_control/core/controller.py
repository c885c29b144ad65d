"""The whole-body operational-space torque controller (sections II-A, II-C, II-D.1, II-E).

``WholeBodyController.step(observation, reference, stability, dt) -> Command`` on plain data.

Every tick, in reduced coordinates ``nu = [v0, psi0_dot, qd_1 .. qd_7]`` (9; the base moves
only along its heading, see ``diffdrive.py``) with ``qdot = S nu``:

1. Nominal dynamics from pinocchio: ``M_r = S^T A S`` (+ the wheels' spin inertia),
   ``h_r = S^T (h + A Sdot nu)``, the tool Jacobian ``J_r = J S`` and its drift.
2. Priority 1, the end-effector (eq. 20 -> eqs. 1-4): ``alpha_c = rdd_d + K_D (rd_d - v) +
   K_P (r_d - p)`` (with the orientation error as log3 when the task is the pose), Lambda, mu,
   Jtilde, ``tau = J^T h_c + N^T tau_null`` (eq. 3).
3. Priority 2, the base (eqs. 21-30 and 33), inside ``tau_null``: the base command
   ``[v0_cmd, psi0dot_cmd, v0dot_cmd]`` from the stability controller (or, without it, the
   reference's feed-forward, eqs. 28-30 with the ZMP terms zero) becomes a wheel acceleration
   reference through the wheel velocity controller of eq. 27. ``base_share='consistent'`` turns
   it into a force with the base's inertia seen from the task's null space (so the base gets
   the acceleration it asks for); ``base_share='paper'`` uses ``B_n`` of eq. 26 and
   ``tau_b = J_d tau_w`` of eq. 33 as the paper does.
4. Priority 3, the arm's manipulability (eq. 40), in the null space of both.
5. A joint disturbance observer on every coordinate adds its estimate; torques are saturated
   at the URDF limits and rate limited.

A tick that cannot be computed (non-finite input, singular task) returns a defined safe command
(``mode='brake'``: arm gravity-compensated and damped, wheels braked) with the reason; nothing
raises out of ``step``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, replace

import numpy as np
import pinocchio as pin

from . import diffdrive as dd
from .dob import JointDisturbanceObserver
from .manipulability import ManipulabilityConfig, ManipulabilityObserver
from .model import ARM, NQ, RobotModel
from .opspace import SingularTaskError, task_bias_force, task_dynamics
from .robot_parameters import RobotParameters

NU = 9   # reduced coordinates [v0, psi0_dot, q1..q7]


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits; units in brackets. ``validate()`` names the culprit."""
    task: str = 'pose'                 # 'pose' (6) or 'position' (3)
    kp_position: float = 1600.0        # [1/s^2] K_Pr
    kd_position: float = 80.0          # [1/s] K_Dr
    kp_orientation: float = 400.0      # [1/s^2]
    kd_orientation: float = 40.0       # [1/s]
    base_share: str = 'consistent'     # 'consistent' or 'paper' (B_n, eq. 26)
    wheel_velocity_gain: float = 20.0  # [1/s] K_v of eq. 27
    manipulability_p: float = 25.0     # [1/s^2] P of eq. 40 (acceleration level)
    manipulability_d: float = 10.0     # [1/s] D of eq. 40
    manipulability_period: int = 10    # [ticks] between manipulability observer updates
    joint_damping: float = 2.0         # [1/s] extra damping of the arm's last null space
    dob_enabled: bool = True
    dob_cutoff: float = 100.0          # [rad/s] joint DOB cut-off
    torque_rate_limit: float = 20000.0  # [N m/s] largest change of a joint torque
    max_condition: float = 1e8         # [-] J M^-1 J^T condition beyond which the task is singular
    brake_arm_damping: float = 20.0    # [N m s/rad] arm damping in the safe brake
    brake_wheel_damping: float = 20.0  # [N m s/rad] wheel damping in the safe brake

    def validate(self) -> None:
        if self.task not in ('pose', 'position'):
            raise ValueError(f"controller parameter task must be 'pose' or 'position', "
                             f"got {self.task!r}")
        if self.base_share not in ('consistent', 'paper'):
            raise ValueError(f"controller parameter base_share must be 'consistent' or "
                             f"'paper', got {self.base_share!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (str, bool)):
                continue
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'controller parameter {f.name} must be a finite number >= 0, '
                                 f'got {v}')
        for name in ('dob_cutoff', 'torque_rate_limit', 'max_condition', 'kp_position'):
            if getattr(self, name) <= 0:
                raise ValueError(f'controller parameter {name} must be > 0')
        if int(self.manipulability_period) < 1:
            raise ValueError('controller parameter manipulability_period must be >= 1')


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


def feedforward_base_command(reference: Reference, yaw: float) -> BaseCommand:
    """Eqs. 28-30 with the ZMP terms zero: follow the reference's motion along the heading."""
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    return BaseCommand(v0=float(heading @ reference.linear_velocity[:2]),
                       psi0_dot=0.0,
                       v0_dot=float(heading @ reference.linear_acceleration[:2]))


class WholeBodyController:
    """``step(observation, reference, base_command, dt) -> Command`` (see the module doc)."""

    def __init__(self, model: RobotModel, config: ControllerConfig = ControllerConfig(),
                 manipulability: ManipulabilityConfig | None = None):
        config.validate()
        self.model = model
        self.config = config
        params = RobotParameters.from_model(model)
        self.base = dd.DiffDriveParameters(
            wheel_gauge=params.wheel_gauge, wheel_radius=params.wheel_radius,
            total_mass=params.total_mass, wheel_inertia=params.wheel_inertia,
            yaw_inertia=params.yaw_inertia)
        self.wheel_controller = dd.WheelVelocityController(self.base, config.wheel_velocity_gain)
        self.n_task = 6 if config.task == 'pose' else 3
        mconf = manipulability or ManipulabilityConfig(task_dims=self.n_task)
        self.manipulability = ManipulabilityObserver(model, replace(mconf, task_dims=self.n_task))
        self.dob = JointDisturbanceObserver(NU, config.dob_cutoff)
        self.effort_limit = np.concatenate([model.limits.effort,
                                            np.full(2, _wheel_effort_limit(model))])
        Jkinv = dd.J_k_inverse(self.base)
        # Wheels' spin kinetic energy 1/2 I_W |thetad|^2 with thetad = J_k^-1 nu_b.
        self._wheel_spin_inertia = self.base.wheel_inertia * Jkinv.T @ Jkinv
        self._hold: Reference | None = None
        self._last_effort: np.ndarray | None = None
        self._ticks = 0
        self._q_star_velocity = np.zeros(7)
        self._q_star_prev: np.ndarray | None = None

    # --- public ---------------------------------------------------------------------
    def reset(self) -> None:
        self.dob.reset()
        self.manipulability.reset()
        self._hold = None
        self._last_effort = None
        self._ticks = 0
        self._q_star_prev = None
        self._q_star_velocity[:] = 0.0

    def step(self, obs: Observation, reference: Reference | None,
             base_command: BaseCommand | None, dt: float) -> Command:
        """One control tick. reference None: hold the current pose, base still.
        base_command None: the reference's feed-forward (eqs. 28-30 with the ZMP terms zero)."""
        start = time.perf_counter()
        try:
            _check_finite(obs)
            if reference is None:
                if self._hold is None:
                    self._hold = self._hold_reference(obs)
                reference = self._hold
                base_command = BaseCommand()
                mode = 'hold'
            else:
                _check_finite_reference(reference)
                self._hold = None
                mode = 'tracking'
            if base_command is None:
                base_command = feedforward_base_command(reference, float(obs.base_pose[2]))
            command = self._compute(obs, reference, base_command, dt, mode)
        except (SingularTaskError, ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            command = self.brake(obs, f'{type(exc).__name__}: {exc}')
        command.compute_time = time.perf_counter() - start
        return command

    def brake(self, obs: Observation, reason: str) -> Command:
        """The defined safe command: arm gravity-compensated and damped, wheels braked."""
        cfg = self.config
        effort = np.zeros(9)
        try:
            q = self._q(obs)
            tau_g = self.model.gravity_torques(q)[ARM]
            if not np.all(np.isfinite(tau_g)):
                tau_g = np.zeros(7)
        except Exception:   # the safe command must never raise
            tau_g = np.zeros(7)
        arm_v = np.nan_to_num(np.asarray(obs.arm_velocity, float))
        wheel_v = np.nan_to_num(np.asarray(obs.wheel_velocity, float))
        effort[:7] = tau_g - cfg.brake_arm_damping * arm_v
        effort[7:] = -cfg.brake_wheel_damping * wheel_v
        effort, saturated = self._limit(effort, 1e-3)
        self._hold = None
        self.dob.reset()
        return Command(effort=effort, mode='brake', reason=reason, saturated=saturated)

    def reduced_dynamics(self, q: np.ndarray, nu: np.ndarray) -> 'ReducedDynamics':
        """Nominal dynamics in reduced coordinates nu = [v0, psi0_dot, qd_arm] at q (10).

        ``M nud + h = tau_r`` with ``qdot = S nu``, ``qdd = S nud + Sdot nu``; J, drift: the
        tool Jacobian on nu and ``J nud + drift`` its (classical) acceleration.
        """
        model, data = self.model.model, self.model.data
        yaw = float(q[2])
        v0, w0 = float(nu[0]), float(nu[1])
        S = np.zeros((NQ, NU))
        S[:3, :2] = dd.S_b(yaw)
        S[3:, 2:] = np.eye(7)
        qdot = S @ nu
        Sdot_nu = np.zeros(NQ)
        Sdot_nu[0] = -math.sin(yaw) * w0 * v0
        Sdot_nu[1] = math.cos(yaw) * w0 * v0
        pin.computeAllTerms(model, data, q, qdot)
        A = np.triu(data.M) + np.triu(data.M, 1).T
        h = data.nle.copy()
        J_full = pin.getFrameJacobian(model, data, self.model.ee_frame_id,
                                      pin.LOCAL_WORLD_ALIGNED).copy()
        oMe = pin.SE3(data.oMf[self.model.ee_frame_id])
        pin.forwardKinematics(model, data, q, qdot, Sdot_nu)
        acc = pin.getFrameClassicalAcceleration(model, data, self.model.ee_frame_id,
                                                pin.LOCAL_WORLD_ALIGNED)
        drift = np.concatenate([acc.linear, acc.angular])[:self.n_task]  # Jdot qdot + J Sdot nu
        M = S.T @ A @ S
        M[:2, :2] += self._wheel_spin_inertia
        return ReducedDynamics(M=M, h=S.T @ (h + A @ Sdot_nu), J=(J_full @ S)[:self.n_task],
                               drift=drift, S=S, Sdot_nu=Sdot_nu, qdot=qdot, J_full=J_full,
                               oMe=oMe)

    # --- internals -----------------------------------------------------------------
    @staticmethod
    def _q(obs: Observation) -> np.ndarray:
        return np.concatenate([obs.base_pose, obs.arm_position])

    def _hold_reference(self, obs: Observation) -> Reference:
        oMe = self.model.ee_placement(self._q(obs))
        return Reference(position=oMe.translation.copy(),
                         quaternion=pin.Quaternion(oMe.rotation).coeffs().copy())

    def _compute(self, obs: Observation, ref: Reference, base_cmd: BaseCommand, dt: float,
                 mode: str) -> Command:
        cfg = self.config
        q = self._q(obs)
        yaw = float(obs.base_pose[2])
        nu = np.concatenate([obs.base_velocity, obs.arm_velocity])
        rd = self.reduced_dynamics(q, nu)
        M, hr, J, drift, J_full, qdot, oMe = rd.M, rd.h, rd.J, rd.drift, rd.J_full, rd.qdot, rd.oMe
        M_inv = np.linalg.inv(M)

        # 2. priority 1: the end-effector, eq. 20 and eqs. 1-4
        ee_twist = J_full @ qdot
        e_pos = ref.position - oMe.translation
        alpha = (ref.linear_acceleration + cfg.kd_position * (ref.linear_velocity - ee_twist[:3])
                 + cfg.kp_position * e_pos)
        if self.n_task == 6:
            R_ref = pin.Quaternion(np.asarray(ref.quaternion, float)).normalized()
            e_rot = pin.log3(R_ref.toRotationMatrix() @ oMe.rotation.T)
            alpha_rot = (ref.angular_acceleration
                         + cfg.kd_orientation * (ref.angular_velocity - ee_twist[3:])
                         + cfg.kp_orientation * e_rot)
            alpha = np.concatenate([alpha, alpha_rot])
        task = task_dynamics(J, M_inv, cfg.max_condition)
        mu = task_bias_force(task, M_inv, hr, drift)
        h_c = task.Lambda @ alpha + mu                                  # eq. 1
        nud_task = task.Jtilde @ (alpha - drift)                        # what h_c accelerates

        # 3. priority 2: the base, in the null space of the task
        wheel_v_rl = np.asarray(obs.wheel_velocity, float)[::-1]        # [right, left]
        thetadd_ref = self.wheel_controller.reference_acceleration(
            np.array([base_cmd.v0, base_cmd.psi0_dot]),
            np.array([base_cmd.v0_dot, base_cmd.psi0_ddot]), wheel_v_rl)   # eq. 27
        Jb = np.zeros((2, NU))
        Jb[:, :2] = np.eye(2)
        if cfg.base_share == 'paper':
            tau_w = dd.B_n(self.base) @ thetadd_ref                     # eqs. 25-27
            tau_b = dd.J_d(self.base, yaw) @ tau_w                      # eq. 33
            tau_null_base = np.zeros(NU)
            tau_null_base[:2] = dd.S_b(yaw).T @ tau_b
            nud_base = nud_task + M_inv @ task.NT @ tau_null_base
            N2 = task.N
        else:
            alpha_base = dd.J_k(self.base) @ thetadd_ref                # [v0dot, psi0ddot] ref
            Jb_1 = Jb @ task.N
            base_task = task_dynamics(Jb_1, M_inv, cfg.max_condition)
            nud_base = nud_task + base_task.Jtilde @ (alpha_base - Jb @ nud_task)
            N2 = task.N @ base_task.N

        # 4. priority 3: the arm toward greatest manipulability, eq. 40
        if self._ticks % int(cfg.manipulability_period) == 0 or self.manipulability.q_star is None:
            target = pin.SE3(pin.Quaternion(np.asarray(ref.quaternion, float)).normalized()
                             .toRotationMatrix(), np.asarray(ref.position, float))
            q_star = self.manipulability.update(q, target)
            if self._q_star_prev is not None:
                self._q_star_velocity = (q_star - self._q_star_prev) / (
                    dt * int(cfg.manipulability_period))
            self._q_star_prev = q_star.copy()
        q_star = self.manipulability.q_star
        a_posture = np.zeros(NU)
        a_posture[2:] = (cfg.manipulability_p * (q_star - obs.arm_position)
                         + cfg.manipulability_d * (self._q_star_velocity - obs.arm_velocity)
                         - cfg.joint_damping * obs.arm_velocity)
        nud = nud_base + N2 @ (a_posture - nud_base)
        tau_null = hr + M @ (nud - nud_task)          # lies in range(N^T): M N = N^T M
        tau = J.T @ h_c + task.NT @ tau_null          # eq. 3

        # 5. disturbance observer on every coordinate
        if cfg.dob_enabled and obs.applied_effort is not None:
            applied = np.asarray(obs.applied_effort, float)
            tau_applied = np.concatenate([
                dd.wheel_torques_to_reduced_force(self.base, applied[7:][::-1]), applied[:7]])
            dhat = self.dob.update(M, hr, tau_applied, nu, dt)
            tau = tau + dhat
        else:
            dhat = np.zeros(NU)

        # reduced forces -> actuator torques (joint order: arm, left, right)
        tau_w_rl = dd.reduced_force_to_wheel_torques(self.base, tau[:2])
        effort = np.concatenate([tau[2:], tau_w_rl[::-1]])
        if not np.all(np.isfinite(effort)):
            raise FloatingPointError('computed torque is not finite')
        effort, saturated = self._limit(effort, dt)
        self._ticks += 1
        return Command(effort=effort, mode=mode, saturated=saturated, base_command=base_cmd,
                       ee_position=oMe.translation.copy(),
                       ee_quaternion=pin.Quaternion(oMe.rotation).coeffs().copy(),
                       ee_twist=ee_twist, manipulability=self.manipulability.manipulability(q),
                       disturbance=dhat.copy())

    def _limit(self, effort: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        """Saturate at the URDF limits, then limit the change since the last command."""
        clipped = np.clip(effort, -self.effort_limit, self.effort_limit)
        saturated = bool(np.any(clipped != effort))
        if self._last_effort is not None:
            step = self.config.torque_rate_limit * dt
            limited = np.clip(clipped, self._last_effort - step, self._last_effort + step)
            saturated = saturated or bool(np.any(limited != clipped))
            clipped = limited
        self._last_effort = clipped.copy()
        return clipped, saturated


def _wheel_effort_limit(model: RobotModel) -> float:
    import xml.etree.ElementTree as ET
    root = ET.fromstring(model.urdf_text)
    for joint in root.findall('joint'):
        if joint.get('name') == 'left_wheel_joint':
            return float(joint.find('limit').get('effort'))
    raise ValueError('URDF lacks left_wheel_joint')


def _check_finite(obs: Observation) -> None:
    for name in ('arm_position', 'arm_velocity', 'wheel_velocity', 'base_pose', 'base_velocity'):
        value = np.asarray(getattr(obs, name), float)
        if not np.all(np.isfinite(value)):
            raise ValueError(f'observation {name} is not finite: {value}')
    if obs.applied_effort is not None and not np.all(np.isfinite(obs.applied_effort)):
        raise ValueError('observation applied_effort is not finite')


def _check_finite_reference(ref: Reference) -> None:
    for name in ('position', 'quaternion', 'linear_velocity', 'angular_velocity',
                 'linear_acceleration', 'angular_acceleration'):
        value = np.asarray(getattr(ref, name), float)
        if not np.all(np.isfinite(value)):
            raise ValueError(f'reference {name} is not finite: {value}')
    if np.linalg.norm(ref.quaternion) < 1e-6:
        raise ValueError('reference quaternion is zero')
