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
4. Priority 3, the arm's manipulability (eq. 40), in the null space of both. The observer's
   q* is refreshed once every ``manipulability_period`` ticks, its work spread over the first
   ticks of the period (see ``_observe_manipulability``).
5. A joint disturbance observer on every coordinate adds its estimate; torques are saturated
   at the URDF limits and rate limited.

Speed (bench/bench_controller.py): pinocchio is a small share of a tick; most of it is numpy's
per-call overhead on 2- to 10-sized arrays, so the code keeps the number of array operations
down (one dynamics pass, constants built once, 2- to 6-vectors in plain floats, small closed
forms instead of np.linalg where they are exact enough, no full update of the observer on any
one tick). Matrix products are written ``a.dot(b)``: at these sizes ``a @ b`` costs about twice
as much per call (matmul's gufunc set-up), for the same BLAS result.
test/core/test_controller_equivalence.py holds the original algorithm and checks that the
torques agree.

A tick that cannot be computed (non-finite input, singular task) returns a defined safe command
(``mode='brake'``: arm gravity-compensated and damped, wheels braked) with the reason; nothing
raises out of ``step``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace

import numpy as np
import pinocchio as pin

from . import diffdrive as dd
from .dob import JointDisturbanceObserver
from .manipulability import ManipulabilityConfig, ManipulabilityObserver
from .model import ARM, ARM_FRICTION, NQ, RobotModel
from .opspace import SingularTaskError, TaskDynamics, task_bias_force, task_dynamics
from .payload import PayloadEstimator
from .robot_parameters import RobotParameters
from .small_arrays import all_finite, floats
from .support_polygon import support_polygon_from_urdf
from .types import (
    NU,
    BaseCommand,
    Command,
    Observation,
    ReducedDynamics,
    Reference,
    ZmpShapingInput,
)
from .types import Dynamics as _Dynamics
from .zmp_shaping import ZmpShaping


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits; units in brackets. ``validate()`` names the culprit."""
    task: str = 'pose'                 # 'pose' (6) or 'position' (3)
    kp_position: float = 2500.0        # [1/s^2] K_Pr: stiff enough for the shaped base's
                                       # accelerations (docs/zmp.md)
    kd_position: float = 100.0         # [1/s] K_Dr (2 sqrt(K_Pr): critically damped)
    kp_orientation: float = 400.0      # [1/s^2]
    kd_orientation: float = 40.0       # [1/s]
    base_share: str = 'consistent'     # 'consistent' or 'paper' (B_n, eq. 26)
    wheel_velocity_gain: float = 5.0   # [1/s] K_v of eq. 27 (ZMP loop: K_v k (k_ps - k_ds) < 1)
    manipulability_p: float = 25.0     # [1/s^2] P of eq. 40 (acceleration level)
    manipulability_d: float = 10.0     # [1/s] D of eq. 40
    manipulability_period: int = 10    # [ticks] between manipulability observer updates
    joint_damping: float = 2.0         # [1/s] extra damping of the arm's last null space
    dob_enabled: bool = True
    dob_cutoff: float = 400.0          # [rad/s] joint DOB cut-off: fast enough for the
                                       # shaped base's accelerations (docs/zmp.md)
    dob_limit_band: float = 0.005      # [rad] within this of a position limit the DOB does not
                                       # push the joint toward it (its stop is no disturbance)
    # The payload (core/payload.py): learnt from the DOB into the controller's model, so
    # that its inertia is known when the tool accelerates (the DOB alone lags it)
    payload_estimation: bool = True
    payload_time_constant: float = 0.2   # [s] the model's approach to the fit
    payload_window: float = 0.5          # [s] forgetting time of the samples
    payload_max_mass: float = 15.0       # [kg] the fit is held within this
    payload_dead_band: float = 0.5       # [kg] of the fit the model is not given (the links'
                                         # errors fake a few hundred grams)
    payload_offset: float = 0.05         # [m] the model holds it this far along the tool axis
    torque_rate_limit: float = 20000.0  # [N m/s] largest change of a joint torque
    max_condition: float = 1e8         # [-] J M^-1 J^T condition beyond which the task is singular
    brake_arm_damping: float = 20.0    # [N m s/rad] arm damping in the safe brake
    brake_wheel_damping: float = 20.0  # [N m s/rad] wheel damping in the safe brake
    # ZMP shaping (ZmpShapingInput, core/zmp_shaping.py): the base accelerations
    # that hold the predicted ZMP at zmp_target, with these damping and model-error terms.
    zmp_damping: float = 0.05          # [s] ZMP target moves by this times (v0 - v0_cmd)
    zmp_damping_filter: float = 0.2    # [s] low-pass of (v0 - v0_cmd) in that term: the
                                       # damping acts on the reach oscillation (~0.5 Hz), less
                                       # on the 0.1 s pulses (docs/zmp.md)
    zmp_yaw_damping: float = 0.02      # [m s/rad] ... and by this times psi0dot's fast part
    zmp_yaw_washout: float = 0.5       # [s] psi0dot less its low-pass of this time constant
    zmp_offset_filter: float = 0.02    # [s] low-pass of the observer's minus the predicted ZMP
    zmp_target_approach: float = 1.0   # [s] time constant of the target's approach to
                                       # zmp_target from where the ZMP was when shaping began
    zmp_target_window: float = 0.02    # [m] the target stays this close to the static ZMP
                                       # (COM + model error): bounds the base's effort
    # The reach loops: the tool's horizontal distance from the arm's mount and its bearing
    # from the heading, kept within these bands around their values when tracking began
    reach_deadband: float = 0.07       # [m] the reach loop leaves this much change alone
    bearing_deadband: float = 0.15     # [rad]
    reach_stiffness: float = 30.0      # [1/s^2] base acceleration per unit beyond the band
    reach_damping: float = 10.0        # [1/s] ... per unit rate beyond it
    reach_damping_ramp: float = 0.3    # [-] share of the deadband over which the damping fades in
    reach_deceleration: float = 2.0    # [m/s^2, rad/s^2] the band applies to the change at
                                       # which the present rate could be stopped at this rate
    # ... and the elbow (arm_joint_4) kept within this range: the reach's band is moved
    # so that a tool that rises or sinks brings the base nearer or further
    reach_elbow_min: float = 0.9       # [rad] straighter is near the arm's singularity
    reach_elbow_max: float = 2.0       # [rad]
    # Reversing: eq. 29 and the bearing loop turn the base toward a tool that drifts sideways,
    # which for a tool moving backward turns the base round (and the wrist roll into its
    # limit); then the heading is held along the tool's reversed direction of motion
    reverse_heading_gain: float = 2.0  # [1/s] heading error -> yaw rate; 0: off
    reverse_yaw_damping: float = 5.0   # [1/s] yaw rate error -> yaw acceleration
    zmp_band: float = 0.04             # [m] the ZMP target stays this far inside the polygon
    traction_coefficient: float = 0.6  # [-] wheel-floor friction the band counts on: the ZMP
                                       # is kept where the wheels can brake without slipping
    zmp_max_acceleration: float = 4.0  # [m/s^2] bound on the shaping's base acceleration
    zmp_max_angular_acceleration: float = 3.0  # [rad/s^2]
    # Break-away: an arm joint at rest that is to accelerate gets its identified friction in
    # that direction at once (the DOB alone needs several ms to build it up, and the joint then
    # breaks away with a jerk that moves the ZMP sideways: 15-20 mrad peaks of the ZMP angle).
    breakaway_friction: float = ARM_FRICTION.dynamic  # [N m] identified arm friction; 0 = off
    breakaway_acceleration: float = 0.3  # [rad/s^2] commanded joint acceleration that counts
    breakaway_velocity: float = 1e-3     # [rad/s] slower = at rest (the plant's stiction speed)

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
        for name in ('dob_cutoff', 'dob_limit_band', 'torque_rate_limit', 'max_condition',
                     'kp_position', 'breakaway_velocity', 'reach_deceleration',
                     'reach_damping_ramp', 'payload_time_constant', 'payload_window'):
            if getattr(self, name) <= 0:
                raise ValueError(f'controller parameter {name} must be > 0')
        if not self.reach_elbow_min < self.reach_elbow_max <= math.pi:
            raise ValueError(f'controller parameters reach_elbow_min = {self.reach_elbow_min} '
                             f'and reach_elbow_max = {self.reach_elbow_max} must satisfy '
                             '0 <= reach_elbow_min < reach_elbow_max <= pi [rad]')
        if int(self.manipulability_period) < 1:
            raise ValueError('controller parameter manipulability_period must be >= 1')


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
        model = RobotModel(model.urdf_text)       # our own: the payload estimate changes it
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
        self.payload = PayloadEstimator(
            model, config.payload_time_constant, config.payload_window, config.payload_max_mass,
            config.payload_dead_band, (0.0, 0.0, config.payload_offset))
        self._arm_lower = model.limits.lower.tolist()      # [rad] the arm's position limits
        self._arm_upper = model.limits.upper.tolist()
        self.effort_limit = np.concatenate([model.limits.effort,
                                            np.full(2, _wheel_effort_limit(model))])
        Jkinv = dd.J_k_inverse(self.base)
        # Wheels' spin kinetic energy 1/2 I_W |thetad|^2 with thetad = J_k^-1 nu_b.
        self._wheel_spin_inertia = self.base.wheel_inertia * Jkinv.T @ Jkinv
        # Constant per-tick matrices, built once. Wheel vectors at the boundary are in joint
        # order [left, right]; the paper's are [right, left]: the reversal is folded in.
        J_k = dd.J_k(self.base)
        self._J_k_floats = J_k.tolist()                       # [thetadd_r, _l] -> base accel.
        # Joint-order efforts [arm, left, right] <-> reduced forces [f, tau_z, arm]: the wheel
        # maps and the reordering in one 9 x 9 each (one product instead of four operations)
        self._joint_to_reduced = np.zeros((NU, 9))
        self._joint_to_reduced[:2, 7:] = Jkinv.T[:, ::-1]     # [tau_l, tau_r] -> [f, tau_z]
        self._joint_to_reduced[2:, :7] = np.eye(7)
        self._reduced_to_joint = np.zeros((9, NU))
        self._reduced_to_joint[7:, :2] = J_k.T[::-1]          # [f, tau_z] -> [tau_l, tau_r]
        self._reduced_to_joint[:7, 2:] = np.eye(7)
        self._S_template = np.zeros((NQ, NU))    # S(yaw) but for cos/sin of the base block
        self._S_template[3:, 2:] = np.eye(7)
        self._S_template[2, 1] = 1.0
        self._lower = np.tri(NQ, k=-1, dtype=bool)   # the mask below the diagonal
        self._kp = np.array([config.kp_position] * 3 + [config.kp_orientation] * 3)[:self.n_task]
        self._kd = np.array([config.kd_position] * 3 + [config.kd_orientation] * 3)[:self.n_task]
        self._kp_floats, self._kd_floats = self._kp.tolist(), self._kd.tolist()
        mount = model.frame_placement(pin.neutral(model.model), 'arm_base_link').translation
        self.shaping = ZmpShaping(model, float(mount[0]),
                                  support_polygon_from_urdf(model.urdf_text).vertices,
                                  config.zmp_band)
        self._hold: Reference | None = None
        self._last_effort: np.ndarray | None = None     # the last command [N m]
        self._override: np.ndarray | None = None        # this tick's plant-applied effort
        self._ticks = 0
        self._q_star_velocity = np.zeros(7)
        self._q_star_prev: np.ndarray | None = None
        self._breakaway: np.ndarray | None = None   # the last tick's break-away torque [N m]

    # --- public ---------------------------------------------------------------------
    def begin_plan(self) -> None:
        """A new plan starts: the reach loops keep the tool's reach and bearing of now."""
        self.shaping.begin_plan()

    # the last tick's stability signals (ZmpShaping's): the controller's belief
    @property
    def predicted_zmp(self) -> tuple | None:
        return self.shaping.predicted_zmp

    @property
    def zmp_goal(self) -> tuple | None:
        """The ZMP the shaping holds now (base_link [m]; None without shaping)."""
        return self.shaping.goal

    @property
    def projected_reach(self) -> tuple:
        return self.shaping.projected_reach

    @property
    def band_active(self) -> bool:
        return self.shaping.band_active

    @property
    def held_reference(self) -> Reference | None:
        """The pose held while no reference is given (None while tracking one)."""
        return self._hold

    def hold_reference(self, obs: Observation) -> Reference:
        """The tool's present pose (nominal model) at rest: a reference to hold."""
        return self._hold_reference(obs)

    def take_over(self, effort) -> None:
        """The plant applies `effort` [N m] (9, e.g. its brake's), not our command: the next
        command is that effort, reached at the rate limit from the last command (the first
        command: it exactly), so neither the commands nor the applied torque step when the
        brake lets go. Called on every tick the plant overrides; a bad effort is ignored."""
        effort = np.asarray(effort, float)
        if effort.shape == (9,) and np.all(np.isfinite(effort)):
            effort = np.minimum(np.maximum(effort, -self.effort_limit), self.effort_limit)
            self._override = effort
            if self._last_effort is None:
                self._last_effort = effort.copy()

    def reset(self) -> None:
        """Forget filters, observers and the held pose; the last command stays, so the
        commands go on from it at the rate limit."""
        self.dob.reset()
        self.payload.reset()
        self.manipulability.reset()
        self._hold = None
        self._ticks = 0
        self.shaping.reset()
        self._q_star_prev = None
        self._q_star_velocity[:] = 0.0
        self._breakaway = None

    def step(self, obs: Observation, reference: Reference | None,
             base_command: BaseCommand | None, dt: float,
             shaping: ZmpShapingInput | None = None) -> Command:
        """One control tick. reference None: hold the current pose, base still.
        base_command None: the reference's feed-forward (eqs. 28-30 with the ZMP terms zero).
        shaping: ZMP shaping on this tick (core/zmp_shaping.py), else the base follows the
        command's rates."""
        start = time.perf_counter()
        try:
            _check_finite(obs)
            if reference is None:
                if self._hold is None:
                    self._hold = self._hold_reference(obs)
                reference = self._hold
                base_command, shaping = BaseCommand(), None
                mode = 'hold'
            else:
                _check_finite_reference(reference)
                self._hold = None
                mode = 'tracking'
            if base_command is None:
                base_command = feedforward_base_command(reference, float(obs.base_pose[2]))
            command = self._compute(obs, reference, base_command, shaping, dt, mode)
        except (SingularTaskError, ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            command = self.brake(obs, f'{type(exc).__name__}: {exc}')
        command.compute_time = time.perf_counter() - start
        return command

    def reconfigure(self, config: ControllerConfig) -> None:
        """New gains and limits from the next tick on (validated first: a bad config raises
        ValueError naming the culprit and changes nothing)."""
        config.validate()
        self.config = config
        self.wheel_controller.K_v = config.wheel_velocity_gain
        self.dob.cutoff = config.dob_cutoff
        self.shaping.set_band(config.zmp_band)
        p = self.payload
        p.time_constant, p.window = config.payload_time_constant, config.payload_window
        p.max_mass, p.dead_band = config.payload_max_mass, config.payload_dead_band
        p.com = np.array([0.0, 0.0, config.payload_offset])
        if not config.payload_estimation:
            self.model.set_payload(0.0, p.com)

    def brake(self, obs: Observation, reason: str, dt: float = 1e-3,
              arm_gravity: bool = True) -> Command:
        """The defined safe command: wheels braked; the arm damped and gravity-compensated
        (`arm_gravity` False: only damped, limp), rate-limited from the last command."""
        cfg = self.config
        effort = np.zeros(9)
        tau_g = np.zeros(7)
        try:
            if arm_gravity:
                tau_g = self.model.gravity_torques(self._q(obs))[ARM]
                if not np.all(np.isfinite(tau_g)):
                    tau_g = np.zeros(7)
        except Exception:   # the safe command must never raise
            tau_g = np.zeros(7)
        arm_v = np.nan_to_num(np.asarray(obs.arm_velocity, float))
        wheel_v = np.nan_to_num(np.asarray(obs.wheel_velocity, float))
        effort[:7] = tau_g - cfg.brake_arm_damping * arm_v
        effort[7:] = -cfg.brake_wheel_damping * wheel_v
        effort, saturated = self._limit(effort, dt)
        self._hold = None
        self.dob.reset()
        self._breakaway = None
        return Command(effort=effort, mode='brake', reason=reason, saturated=saturated)

    def reduced_dynamics(self, q: np.ndarray, nu: np.ndarray) -> ReducedDynamics:
        """Nominal dynamics in reduced coordinates nu = [v0, psi0_dot, qd_arm] at q (10).

        ``M nud + h = tau_r`` with ``qdot = S nu``, ``qdd = S nud + Sdot nu``; J, drift: the
        tool Jacobian on nu and ``J nud + drift`` its (classical) acceleration.
        """
        return ReducedDynamics(*self._reduced_dynamics(q, nu))

    def _reduced_dynamics(self, q: np.ndarray, nu: np.ndarray) -> _Dynamics:
        """reduced_dynamics as a named tuple (cheaper to build than the frozen dataclass)."""
        model, data, frame = self.model.model, self.model.data, self.model.ee_frame_id
        yaw = float(q[2])
        c, s = math.cos(yaw), math.sin(yaw)
        S = self._S_template.copy()
        S[0, 0], S[1, 0] = c, s                    # the base block S_b(yaw)
        qdot = S.dot(nu)
        v0w0 = float(nu[0]) * float(nu[1])
        Sdot_nu = np.zeros(NQ)
        Sdot_nu[0], Sdot_nu[1] = -s * v0w0, c * v0w0
        # RNEA at (q, qdot, Sdot nu) gives h + A Sdot nu directly; it leaves the accelerations
        # with gravity (data.a_gf), so the drift's come from forward kinematics. CRBA in world
        # convention also fills the joint Jacobians.
        h_plus = pin.rnea(model, data, q, qdot, Sdot_nu)          # h + A Sdot nu
        pin.forwardKinematics(model, data, q, qdot, Sdot_nu)
        pin.updateFramePlacement(model, data, frame)
        acc = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        drift = np.array(acc.vector[:self.n_task])                # Jdot qdot + J Sdot nu
        A = pin.crba(model, data, q, pin.Convention.WORLD)
        np.copyto(A, A.T, where=self._lower)     # symmetric whether or not crba fills below
        J_full = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        oMe = pin.SE3(data.oMf[frame])
        M = S.T.dot(A).dot(S)
        M[:2, :2] += self._wheel_spin_inertia
        return _Dynamics(M, S.T.dot(h_plus), J_full[:self.n_task].dot(S), drift, S, Sdot_nu, qdot,
                         J_full, oMe)

    # --- internals -----------------------------------------------------------------
    @staticmethod
    def _q(obs: Observation) -> np.ndarray:
        return np.concatenate([obs.base_pose, obs.arm_position])

    def _hold_reference(self, obs: Observation) -> Reference:
        oMe = self.model.ee_placement(self._q(obs))
        return Reference(position=oMe.translation.copy(),
                         quaternion=pin.Quaternion(oMe.rotation).coeffs().copy())

    def _compute(self, obs: Observation, ref: Reference, base_cmd: BaseCommand,
                 shaping: ZmpShapingInput | None, dt: float, mode: str) -> Command:
        cfg = self.config
        q = self._q(obs)
        nu = np.concatenate([obs.base_velocity, obs.arm_velocity])
        rd = self._reduced_dynamics(q, nu)
        M, hr, J, drift, J_full, oMe = rd.M, rd.h, rd.J, rd.drift, rd.J_full, rd.oMe
        M_inv = np.linalg.inv(M)

        # 2. priority 1: the end-effector, eq. 20 and eqs. 1-4
        R_ref = _rotation(ref.quaternion)
        ee_twist = J_full.dot(rd.qdot)
        alpha = self._task_acceleration(ref, R_ref, oMe, ee_twist)
        task = task_dynamics(J, M_inv, cfg.max_condition)
        mu = task_bias_force(task, M_inv, hr, drift)
        h_c = task.Lambda.dot(alpha) + mu                               # eq. 1
        nud_task = task.Jtilde.dot(alpha - drift)                       # what h_c accelerates

        # 3. priority 2: the base, in the null space of the task
        nud_base, N2, base_cmd = self._base_acceleration(obs, base_cmd, shaping, task, M_inv,
                                                         nud_task, q, rd, dt)

        # 4. priority 3: the arm toward greatest manipulability, eq. 40
        self._observe_manipulability(q, ref, R_ref, dt)
        a_posture = self._posture_acceleration(obs)
        nud = nud_base + N2.dot(a_posture - nud_base)
        tau_null = hr + M.dot(nud - nud_task)         # lies in range(N^T): M N = N^T M
        tau = J.T.dot(h_c) + task.NT.dot(tau_null)    # eq. 3

        # 5. disturbance observer on every coordinate; the break-away torque of the last tick
        # is known friction compensation, not a disturbance: the DOB is told the rest
        if cfg.dob_enabled and obs.applied_effort is not None:
            applied = np.asarray(obs.applied_effort, float)
            tau_applied = self._joint_to_reduced.dot(applied)
            if self._breakaway is not None:
                tau_applied = tau_applied - self._breakaway
            dhat = self.dob.update(M, hr, tau_applied, nu, dt)
            free = self._limit_windup(obs.arm_position, dhat)
            tau = tau + dhat
            if cfg.payload_estimation:
                self.payload.update(q, rd.qdot, dhat, dt, usable=free)
        else:
            dhat = np.zeros(NU)
        self._breakaway = self._breakaway_torque(nu, nud)
        if self._breakaway is not None:
            tau = tau + self._breakaway

        # reduced forces -> actuator torques (joint order: arm, left, right)
        effort = self._reduced_to_joint.dot(tau)
        if not all_finite(effort):
            raise FloatingPointError('computed torque is not finite')
        effort, saturated = self._limit(effort, dt)
        self._ticks += 1
        pose = pin.SE3ToXYZQUAT(oMe)       # [x y z qx qy qz qw], one call for both fields
        return Command(effort=effort, mode=mode, saturated=saturated, base_command=base_cmd,
                       ee_position=pose[:3], ee_quaternion=pose[3:],
                       ee_twist=ee_twist, disturbance=dhat.copy(),
                       payload_mass=self.model.payload_mass,
                       payload_com=self.model.payload_com.copy(),
                       # w at q from this tick's Jacobian (no second kinematics pass)
                       manipulability=self.manipulability.measure(J_full[:, ARM]))

    def _task_acceleration(self, ref: Reference, R_ref: np.ndarray, oMe: pin.SE3,
                           ee_twist: np.ndarray) -> np.ndarray:
        """alpha_c of eq. 20: feed-forward + PD on the pose error (orientation as log3), with
        the position and orientation gains side by side in one vector each."""
        e_pos = ref.position - oMe.translation
        if self.n_task == 3:
            return (ref.linear_acceleration + self._kd * (ref.linear_velocity - ee_twist[:3])
                    + self._kp * e_pos)
        # The 6 components in floats (the same products and sums as the vector form): joining
        # the references' 3-vectors into 6-vectors first cost more than the arithmetic.
        error = e_pos.tolist() + pin.log3(R_ref.dot(oMe.rotation.T)).tolist()
        velocity = floats(ref.linear_velocity) + floats(ref.angular_velocity)
        acceleration = floats(ref.linear_acceleration) + floats(ref.angular_acceleration)
        return np.array([a + kd * (v - w) + kp * e for a, v, w, e, kp, kd in zip(
            acceleration, velocity, ee_twist.tolist(), error, self._kp_floats, self._kd_floats,
            strict=True)])

    def _base_acceleration(self, obs: Observation, base_cmd: BaseCommand,
                           shaping: ZmpShapingInput | None, task: TaskDynamics,
                           M_inv: np.ndarray, nud_task: np.ndarray, q: np.ndarray,
                           rd: _Dynamics, dt: float
                           ) -> tuple[np.ndarray, np.ndarray, BaseCommand]:
        """Priority 2 (eqs. 21-27, 33): (nud with the base's share, the null space left, the
        base command the velocity loop followed)."""
        cfg = self.config
        wheel_v = obs.wheel_velocity
        wheel_rl = (float(wheel_v[1]), float(wheel_v[0]))
        # The base task's Jacobian is [I_2 0]: seen through the task's null space it is the
        # first two rows of N, and its velocity the first two entries.
        base_task = task_dynamics(task.N[:2], M_inv, cfg.max_condition)
        if shaping is not None:
            base_cmd = self.shaping.command(cfg, obs, base_cmd, shaping, base_task, nud_task, q,
                                            rd, dt)
        else:
            self.shaping.off()
        if cfg.base_share == 'paper':
            thetadd_ref = self.wheel_controller.reference_acceleration(   # eq. 27, [r, l]
                (base_cmd.v0, base_cmd.psi0_dot), (base_cmd.v0_dot, base_cmd.psi0_ddot),
                wheel_rl)
            yaw = float(obs.base_pose[2])
            tau_w = dd.B_n(self.base) @ thetadd_ref                     # eqs. 25-27
            tau_b = dd.J_d(self.base, yaw) @ tau_w                      # eq. 33
            tau_null_base = np.zeros(NU)
            tau_null_base[:2] = dd.S_b(yaw).T @ tau_b
            # the posture acts in what both the task and the base leave free: with the task's
            # N alone it would cancel the base torque (N M^-1 N^T tau_b is in N's range)
            return (nud_task + M_inv @ task.NT @ tau_null_base, task.N.dot(base_task.N),
                    base_cmd)
        # eq. 27's wheel accelerations [right, left] -> the base's [v0dot, psi0ddot] reference,
        # less the task's share: 2-vectors, in floats
        acc_r, acc_l = self.wheel_controller.reference_acceleration_floats(
            (base_cmd.v0, base_cmd.psi0_dot), (base_cmd.v0_dot, base_cmd.psi0_ddot), wheel_rl)
        (k00, k01), (k10, k11) = self._J_k_floats
        task_v0dot, task_psi0ddot = nud_task[:2].tolist()
        shortfall = np.array((k00 * acc_r + k01 * acc_l - task_v0dot,
                              k10 * acc_r + k11 * acc_l - task_psi0ddot))
        nud_base = nud_task + base_task.Jtilde.dot(shortfall)
        return nud_base, task.N.dot(base_task.N), base_cmd

    def _breakaway_torque(self, nu: np.ndarray, nud: np.ndarray) -> np.ndarray | None:
        """The identified friction [N m] (reduced coordinates) for the arm joints at rest that
        are to accelerate, in the direction of their commanded acceleration; None: none."""
        cfg = self.config
        if cfg.breakaway_friction == 0:
            return None
        out = None
        v_rest, a_min, f = cfg.breakaway_velocity, cfg.breakaway_acceleration, \
            cfg.breakaway_friction
        qd, qdd = nu[2:].tolist(), nud[2:].tolist()   # 7 floats: cheaper than numpy masks
        for i in range(7):
            if abs(qd[i]) < v_rest and abs(qdd[i]) > a_min:
                if out is None:
                    out = np.zeros(NU)
                out[2 + i] = math.copysign(f, qdd[i])
        return out

    def _observe_manipulability(self, q: np.ndarray, ref: Reference, R_ref: np.ndarray,
                                dt: float) -> None:
        """Advance the manipulability observer's q* (and its rate) toward the reference pose.

        Every `manipulability_period` ticks q* gets one observer update (`iterations` steps);
        its half-steps run one a tick from the start of the period (more only if the period
        is too short for them), so no tick carries a whole update. The first tick (no q* yet)
        runs a whole update: q* is needed at once.
        """
        observer, period = self.manipulability, int(self.config.manipulability_period)
        if observer.q_star is None:
            target = pin.SE3(R_ref, np.asarray(ref.position, float))
            self._publish_q_star(observer.update(q, target), dt * period)
            return
        if self._ticks % period == 0:
            observer.begin_update()
        if not observer.updating:
            return
        target = pin.SE3(R_ref, np.asarray(ref.position, float))
        stages_per_tick = -(-2 * observer.config.iterations // period)     # ceil
        for _ in range(stages_per_tick):
            if observer.advance(q, target):
                self._publish_q_star(observer.q_star, dt * period)
                return

    def _publish_q_star(self, q_star: np.ndarray, interval: float) -> None:
        if self._q_star_prev is not None:
            self._q_star_velocity = (q_star - self._q_star_prev) / interval
        self._q_star_prev = q_star.copy()

    def _limit_windup(self, arm_position, dhat: np.ndarray) -> bool:
        """Anti-windup at the arm's position limits: a joint's stop holds it against what the
        DOB would add (it learns the stop's reaction as a disturbance, and pushed at the
        effort limit the reaction turns the base); within dob_limit_band of a limit, the
        estimate (and the observer's state) toward that limit is cut to zero, in place.
        True when no joint is within the band."""
        band = self.config.dob_limit_band
        q = arm_position
        lower, upper = self._arm_lower, self._arm_upper
        free = True                                   # no joint within the band of a limit
        for j in range(7):
            i = 2 + j
            if q[j] <= lower[j] + band:
                free = False
                if dhat[i] < 0.0:
                    dhat[i] = 0.0
            elif q[j] >= upper[j] - band:
                free = False
                if dhat[i] > 0.0:
                    dhat[i] = 0.0
        return free

    def _posture_acceleration(self, obs: Observation) -> np.ndarray:
        """Eq. 40 on the arm coordinates, plus damping of the last null space."""
        cfg = self.config
        a_posture = np.zeros(NU)
        a_posture[2:] = (cfg.manipulability_p * (self.manipulability.q_star - obs.arm_position)
                         + cfg.manipulability_d * (self._q_star_velocity - obs.arm_velocity)
                         - cfg.joint_damping * obs.arm_velocity)
        return a_posture

    def _limit(self, effort: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        """Saturate at the URDF limits, then limit the change since the last command."""
        # np.minimum / np.maximum: np.clip without its overhead; "did it change" as a list
        # comparison (one C loop over 9 floats, where (a != b).any() is two numpy calls)
        limit = self.effort_limit
        clipped = np.minimum(np.maximum(effort, -limit), limit)
        if self._override is not None:     # the plant overrides us: command what it applies
            clipped, self._override = self._override, None
        clipped_list = clipped.tolist()
        saturated = clipped_list != effort.tolist()
        if self._last_effort is not None:
            step = self.config.torque_rate_limit * dt
            last = self._last_effort
            limited = np.minimum(np.maximum(clipped, last - step), last + step)
            saturated = saturated or limited.tolist() != clipped_list
            clipped = limited
        self._last_effort = clipped.copy()
        return clipped, saturated


def _rotation(quaternion) -> np.ndarray:
    """The rotation matrix of a (possibly unnormalised) quaternion x y z w."""
    return pin.Quaternion(np.asarray(quaternion, float)).normalized().toRotationMatrix()


def _wheel_effort_limit(model: RobotModel) -> float:
    return model.wheel_effort_limit


_OBSERVATION_FIELDS = ('arm_position', 'arm_velocity', 'wheel_velocity', 'base_pose',
                       'base_velocity')
_REFERENCE_FIELDS = ('position', 'quaternion', 'linear_velocity', 'angular_velocity',
                     'linear_acceleration', 'angular_acceleration')


def _all_finite(values) -> bool:
    """Whether every entry of these 1-d arrays is finite, in one sum on floats (the common
    case: a sum is finite only if every term is); False if they are not all 1-d arrays of
    numbers or a finite sum overflowed, so that the caller's per-field check decides (names the
    culprit, or raises as it always did)."""
    try:
        return math.isfinite(sum([sum(value.tolist()) for value in values]))
    except (TypeError, ValueError, AttributeError, OverflowError):
        return False


def _check_finite(obs: Observation) -> None:
    values = [getattr(obs, name) for name in _OBSERVATION_FIELDS]
    if obs.applied_effort is not None:
        values.append(obs.applied_effort)
    if _all_finite(values):
        return
    for name in _OBSERVATION_FIELDS:
        value = np.asarray(getattr(obs, name), float)
        if not np.all(np.isfinite(value)):
            raise ValueError(f'observation {name} is not finite: {value}')
    if obs.applied_effort is not None and not np.all(np.isfinite(obs.applied_effort)):
        raise ValueError('observation applied_effort is not finite')


def _check_finite_reference(ref: Reference) -> None:
    if not _all_finite([getattr(ref, name) for name in _REFERENCE_FIELDS]):
        for name in _REFERENCE_FIELDS:
            value = np.asarray(getattr(ref, name), float)
            if not np.all(np.isfinite(value)):
                raise ValueError(f'reference {name} is not finite: {value}')
    if math.hypot(*np.asarray(ref.quaternion, float).ravel().tolist()) < 1e-6:
        raise ValueError('reference quaternion is zero')
