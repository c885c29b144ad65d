"""The optimised controller computes what the original one did.

``_Reference*`` below is a slow, frozen copy of the original algorithm (controller.py,
opspace.py, diffdrive.py and dob.py as of commit 46b2f1f, before the speed work). Both run the
same random sequences of states and must agree to 1e-9 relative on the torques and every other
field of the command. The manipulability observer may schedule its work differently (it is
judged by test_manipulability.py and the closed-loop bounds), so here both controllers use the
same fixed q* and q* velocity: what is compared is the rest of the step.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from zmp_mm_control.core.controller import (
    NU,
    BaseCommand,
    ControllerConfig,
    Observation,
    Reference,
    WholeBodyController,
    feedforward_base_command,
)
from zmp_mm_control.core.model import ARM, NQ, RobotModel
from zmp_mm_control.core.opspace import SingularTaskError, task_bias_force, task_dynamics

RTOL = 1e-9
ARM_HOME = np.array([0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0])


# --- the original algorithm, frozen ---------------------------------------------------------
def _ref_S_b(psi0):
    c, s = math.cos(psi0), math.sin(psi0)
    return np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])


def _ref_J_k(base):
    R, W = base.wheel_radius, base.wheel_gauge
    return np.array([[R / 2, R / 2], [R / W, -R / W]])


def _ref_J_k_inverse(base):
    R, W = base.wheel_radius, base.wheel_gauge
    return np.array([[1 / R, W / (2 * R)], [1 / R, -W / (2 * R)]])


def _ref_J_d(base, psi0):
    R, W = base.wheel_radius, base.wheel_gauge
    c, s = math.cos(psi0), math.sin(psi0)
    return np.array([[c / R, c / R], [s / R, s / R], [W / (2 * R), -W / (2 * R)]])


def _ref_B_n(base):
    R, W = base.wheel_radius, base.wheel_gauge
    b = base.total_mass * R**2 / 4 + base.wheel_inertia + R**2 / W**2 * base.yaw_inertia
    return np.diag([b, b])


def _ref_task_dynamics(J, M_inv, max_condition=1e8):
    """Returns (Lambda, Jtilde, N, condition)."""
    Lambda_inv = J @ M_inv @ J.T
    if not np.all(np.isfinite(Lambda_inv)):
        raise SingularTaskError('task inertia is not finite', float('inf'))
    eig = np.linalg.eigvalsh(0.5 * (Lambda_inv + Lambda_inv.T))
    condition = float(eig[-1] / eig[0]) if eig[0] > 0 else float('inf')
    if not condition < max_condition:
        raise SingularTaskError(f'task is singular: cond(J M^-1 J^T) = {condition:.3g}',
                                condition)
    Lambda = np.linalg.inv(Lambda_inv)
    Lambda = 0.5 * (Lambda + Lambda.T)
    Jtilde = M_inv @ J.T @ Lambda
    N = np.eye(J.shape[1]) - Jtilde @ J
    return Lambda, Jtilde, N, condition


class _ReferenceDOB:
    def __init__(self, n, cutoff):
        self.cutoff = cutoff
        self.estimate = np.zeros(n)
        self._momentum = None
        self._h = None

    def update(self, M, h, tau_applied, qd, dt):
        # eq. 11's momentum balance (core/dob.py): the inertia's change M_k - M_{k-1} is taken
        # out of the momentum difference, which leaves M_{k-1} (qd_k - qd_{k-1})
        if self._momentum is not None:
            raw = tau_applied - self._h - self._momentum @ (qd - self._qd) / dt
            a = math.exp(-self.cutoff * dt)
            self.estimate = a * self.estimate + (1.0 - a) * raw
        self._momentum, self._qd = np.array(M), np.array(qd)
        self._h = np.array(h, dtype=float)
        return self.estimate


class _ReferenceController:
    """The original WholeBodyController._compute / reduced_dynamics, q* given from outside."""

    def __init__(self, model: RobotModel, config: ControllerConfig, base, effort_limit,
                 wheel_spin_inertia):
        self.model, self.config, self.base = model, config, base
        self.n_task = 6 if config.task == 'pose' else 3
        self.effort_limit = effort_limit
        self.wheel_spin_inertia = wheel_spin_inertia
        self.dob = _ReferenceDOB(NU, config.dob_cutoff)
        self.last_effort = None
        self.q_star = None
        self.q_star_velocity = np.zeros(7)

    def reduced_dynamics(self, q, nu):
        model, data = self.model.model, self.model.data
        yaw = float(q[2])
        v0, w0 = float(nu[0]), float(nu[1])
        S = np.zeros((NQ, NU))
        S[:3, :2] = _ref_S_b(yaw)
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
        drift = np.concatenate([acc.linear, acc.angular])[:self.n_task]
        M = S.T @ A @ S
        M[:2, :2] += self.wheel_spin_inertia
        return dict(M=M, h=S.T @ (h + A @ Sdot_nu), J=(J_full @ S)[:self.n_task], drift=drift,
                    S=S, Sdot_nu=Sdot_nu, qdot=qdot, J_full=J_full, oMe=oMe)

    def step(self, obs: Observation, ref: Reference, base_cmd: BaseCommand | None, dt: float):
        """The tracking branch of the original step; returns (effort, saturated, fields)."""
        cfg = self.config
        if base_cmd is None:
            base_cmd = feedforward_base_command(ref, float(obs.base_pose[2]))
        q = np.concatenate([obs.base_pose, obs.arm_position])
        yaw = float(obs.base_pose[2])
        nu = np.concatenate([obs.base_velocity, obs.arm_velocity])
        rd = self.reduced_dynamics(q, nu)
        M, hr, J, drift, J_full, qdot, oMe = (rd['M'], rd['h'], rd['J'], rd['drift'],
                                              rd['J_full'], rd['qdot'], rd['oMe'])
        M_inv = np.linalg.inv(M)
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
        Lambda, Jtilde, N, _ = _ref_task_dynamics(J, M_inv, cfg.max_condition)
        mu = Lambda @ (J @ M_inv @ hr - drift)
        h_c = Lambda @ alpha + mu
        nud_task = Jtilde @ (alpha - drift)
        wheel_v_rl = np.asarray(obs.wheel_velocity, float)[::-1]
        Jinv = _ref_J_k_inverse(self.base)
        thetadd_ref = (cfg.wheel_velocity_gain
                       * (Jinv @ np.array([base_cmd.v0, base_cmd.psi0_dot]) - wheel_v_rl)
                       + Jinv @ np.array([base_cmd.v0_dot, base_cmd.psi0_ddot]))
        Jb = np.zeros((2, NU))
        Jb[:, :2] = np.eye(2)
        if cfg.base_share == 'paper':
            tau_w = _ref_B_n(self.base) @ thetadd_ref
            tau_b = _ref_J_d(self.base, yaw) @ tau_w
            tau_null_base = np.zeros(NU)
            tau_null_base[:2] = _ref_S_b(yaw).T @ tau_b
            nud_base = nud_task + M_inv @ N.T @ tau_null_base
            # corrected (d26f5e2+1): the posture in the null space of the task and the base
            # both; with N alone the base torque cancelled out (issue #17)
            _, _, N_b, _ = _ref_task_dynamics(Jb @ N, M_inv, cfg.max_condition)
            N2 = N @ N_b
        else:
            alpha_base = _ref_J_k(self.base) @ thetadd_ref
            _, Jtilde_b, N_b, _ = _ref_task_dynamics(Jb @ N, M_inv, cfg.max_condition)
            nud_base = nud_task + Jtilde_b @ (alpha_base - Jb @ nud_task)
            N2 = N @ N_b
        a_posture = np.zeros(NU)
        a_posture[2:] = (cfg.manipulability_p * (self.q_star - obs.arm_position)
                         + cfg.manipulability_d * (self.q_star_velocity - obs.arm_velocity)
                         - cfg.joint_damping * obs.arm_velocity)
        nud = nud_base + N2 @ (a_posture - nud_base)
        tau_null = hr + M @ (nud - nud_task)
        tau = J.T @ h_c + N.T @ tau_null
        if cfg.dob_enabled and obs.applied_effort is not None:
            applied = np.asarray(obs.applied_effort, float)
            tau_applied = np.concatenate([_ref_J_k_inverse(self.base).T @ applied[7:][::-1],
                                          applied[:7]])
            dhat = self.dob.update(M, hr, tau_applied, nu, dt)
            tau = tau + dhat
        else:
            dhat = np.zeros(NU)
        tau_w_rl = _ref_J_k(self.base).T @ tau[:2]
        effort = np.concatenate([tau[2:], tau_w_rl[::-1]])
        raw_effort = effort.copy()
        clipped = np.clip(effort, -self.effort_limit, self.effort_limit)
        saturated = bool(np.any(clipped != effort))
        if self.last_effort is not None:
            step = cfg.torque_rate_limit * dt
            limited = np.clip(clipped, self.last_effort - step, self.last_effort + step)
            saturated = saturated or bool(np.any(limited != clipped))
            clipped = limited
        self.last_effort = clipped.copy()
        J_arm = self.model.ee_jacobian(q)[:3, ARM]     # ManipulabilityObserver.manipulability
        manipulability = float(np.sqrt(max(np.linalg.det(J_arm @ J_arm.T), 0.0)))
        return dict(manipulability=manipulability, effort=clipped, raw_effort=raw_effort,
                    saturated=saturated,
                    ee_position=oMe.translation.copy(),
                    ee_quaternion=pin.Quaternion(oMe.rotation).coeffs().copy(),
                    ee_twist=ee_twist, disturbance=dhat.copy())


# --- random states --------------------------------------------------------------------------
def _random_tick(model: RobotModel, rng, previous_effort):
    arm = np.clip(ARM_HOME + rng.normal(scale=0.4, size=7), model.limits.lower + 0.05,
                  model.limits.upper - 0.05)
    base = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi)])
    obs = Observation(t=0.0, arm_position=arm, arm_velocity=rng.normal(scale=0.3, size=7),
                      wheel_velocity=rng.normal(scale=2.0, size=2), base_pose=base,
                      base_velocity=rng.normal(scale=0.3, size=2),
                      applied_effort=previous_effort)
    oMe = model.ee_placement(np.concatenate([base, arm]))
    R = oMe.rotation @ pin.exp3(rng.normal(scale=0.02, size=3))
    ref = Reference(position=oMe.translation + rng.normal(scale=0.005, size=3),
                    quaternion=pin.Quaternion(R).coeffs().copy(),
                    linear_velocity=rng.normal(scale=0.2, size=3),
                    angular_velocity=rng.normal(scale=0.2, size=3),
                    linear_acceleration=rng.normal(scale=0.5, size=3),
                    angular_acceleration=rng.normal(scale=0.5, size=3))
    base_cmd = None if rng.uniform() < 0.5 else BaseCommand(
        v0=rng.normal(scale=0.3), psi0_dot=rng.normal(scale=0.2), v0_dot=rng.normal(scale=0.5),
        psi0_ddot=rng.normal(scale=0.5))
    q_star = np.clip(arm + rng.normal(scale=0.1, size=7), model.limits.lower,
                     model.limits.upper)
    return obs, ref, base_cmd, q_star, rng.normal(scale=0.1, size=7)


def _fix_q_star(ctrl: WholeBodyController, q_star, q_star_velocity):
    """Make the controller use exactly this q* (and q* velocity) this tick."""
    obs = ctrl.manipulability
    obs.q_star = q_star.copy()
    obs.update = lambda q, target: obs.q_star
    obs.advance = lambda q, target: False          # the update spread over ticks: never ends
    ctrl._q_star_prev = None              # the velocity is the one given, not a difference
    ctrl._q_star_velocity = q_star_velocity.copy()


def _close(a, b, what):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.linalg.norm(b), 1e-12)
    assert np.linalg.norm(a - b) <= RTOL * scale, (
        f'{what}: relative difference {np.linalg.norm(a - b) / scale:.3g}\n{a}\n{b}')


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def _own(model: RobotModel) -> RobotModel:
    """The reference's own model: with the controller's pinocchio data shared, a value one of
    them leaves in data (the drift's accelerations once) hides a missing computation."""
    return RobotModel(model.urdf_text)


# The original algorithm has no break-away friction and no payload estimate (additions:
# test_breakaway.py, test_payload.py). Random joint rates are almost never below the break-away's
# 1 mrad/s, but the comparison must not hang on that.
ORIGINAL = dict(breakaway_friction=0.0, payload_estimation=False)
CONFIGS = [
    ControllerConfig(**ORIGINAL),
    ControllerConfig(task='position', **ORIGINAL),
    ControllerConfig(base_share='paper', **ORIGINAL),
    ControllerConfig(task='position', base_share='paper', dob_enabled=False, **ORIGINAL),
    ControllerConfig(torque_rate_limit=1e9, **ORIGINAL),
]


@pytest.mark.parametrize('config', CONFIGS, ids=lambda c: f'{c.task}-{c.base_share}-'
                         f'dob{int(c.dob_enabled)}-rate{c.torque_rate_limit:g}')
def test_step_matches_the_original_algorithm(model, config):
    rng = np.random.default_rng(2024)
    ctrl = WholeBodyController(model, config)
    if config.torque_rate_limit > 1e6:
        ctrl.effort_limit = np.full(9, 1e12)   # compare the unsaturated torques
    reference = _ReferenceController(_own(model), config, ctrl.base, ctrl.effort_limit.copy(),
                                     ctrl._wheel_spin_inertia.copy())
    previous = None
    unsaturated = 0
    n = 60
    hold = None
    for k in range(n):
        obs, ref, base_cmd, q_star, q_star_velocity = _random_tick(model, rng, previous)
        reference.q_star, reference.q_star_velocity = q_star, q_star_velocity
        _fix_q_star(ctrl, q_star, q_star_velocity)
        if rng.uniform() < 0.2:        # no reference: hold the pose where the hold began
            if hold is None:
                oMe = model.ee_placement(np.concatenate([obs.base_pose, obs.arm_position]))
                hold = Reference(position=oMe.translation.copy(),
                                 quaternion=pin.Quaternion(oMe.rotation).coeffs().copy())
            expected = reference.step(obs, hold, BaseCommand(), 1e-3)
            cmd = ctrl.step(obs, None, base_cmd, 1e-3)
            assert cmd.mode == 'hold', cmd.reason
        else:
            hold = None
            expected = reference.step(obs, ref, base_cmd, 1e-3)
            cmd = ctrl.step(obs, ref, base_cmd, 1e-3)
            assert cmd.mode == 'tracking', cmd.reason
        _close(cmd.effort, expected['effort'], f'tick {k} effort')
        assert cmd.saturated == expected['saturated'], k
        for name in ('ee_position', 'ee_quaternion', 'ee_twist', 'disturbance',
                     'manipulability'):
            _close(getattr(cmd, name), expected[name], f'tick {k} {name}')
        unsaturated += not expected['saturated']
        previous = expected['effort'] + rng.normal(scale=0.5, size=9)   # what was applied
    if config.torque_rate_limit > 1e6:
        assert unsaturated == n          # the comparison is not hidden behind saturation


def test_reduced_dynamics_match_the_original(model):
    rng = np.random.default_rng(7)
    for task in ('pose', 'position'):
        ctrl = WholeBodyController(model, ControllerConfig(task=task))
        reference = _ReferenceController(_own(model), ctrl.config, ctrl.base, ctrl.effort_limit,
                                         ctrl._wheel_spin_inertia)
        for _ in range(20):
            q = model.random_configuration(rng)
            nu = rng.normal(scale=0.5, size=NU)
            expected = reference.reduced_dynamics(q, nu)
            rd = ctrl.reduced_dynamics(q, nu)
            for name in ('M', 'h', 'J', 'drift', 'S', 'Sdot_nu', 'qdot', 'J_full'):
                _close(getattr(rd, name), expected[name], name)
            _close(rd.oMe.homogeneous, expected['oMe'].homogeneous, 'oMe')


def test_task_dynamics_match_the_original(model):
    rng = np.random.default_rng(8)
    ctrl = WholeBodyController(model)
    for _ in range(20):
        q = model.random_configuration(rng)
        nu = rng.normal(scale=0.5, size=NU)
        rd = ctrl.reduced_dynamics(q, nu)
        M_inv = np.linalg.inv(rd.M)
        Lambda, Jtilde, N, condition = _ref_task_dynamics(rd.J, M_inv)
        task = task_dynamics(rd.J, M_inv)
        _close(task.Lambda, Lambda, 'Lambda')
        _close(task.Jtilde, Jtilde, 'Jtilde')
        _close(task.N, N, 'N')
        assert task.condition == pytest.approx(condition, rel=1e-6)
        drift = rng.normal(size=rd.J.shape[0])
        _close(task_bias_force(task, M_inv, rd.h, drift),
               Lambda @ (rd.J @ M_inv @ rd.h - drift), 'mu')


def test_singular_threshold_is_the_original_one():
    """The brake decision (cond >= max_condition) is taken at the same condition number."""
    for c in (1e3, 1e7, 0.999e8, 1.001e8, 1e10):
        J = np.diag([1.0, 1.0 / math.sqrt(c)])
        try:
            _ref_task_dynamics(J, np.eye(2))
            expected = True
        except SingularTaskError:
            expected = False
        try:
            task_dynamics(J, np.eye(2))
            got = True
        except SingularTaskError:
            got = False
        assert got == expected, c


# --- the manipulability observer: its own schedule, the same arithmetic ---------------------
def _observer_case(model, dims):
    from zmp_mm_control.core.manipulability import ManipulabilityConfig, ManipulabilityObserver
    observer = ManipulabilityObserver(model, ManipulabilityConfig(task_dims=dims))
    q = np.concatenate([[0.3, -0.2, 0.4], ARM_HOME])
    oMe = model.ee_placement(q)
    target = pin.SE3(oMe.rotation, oMe.translation + np.array([0.05, 0.02, -0.03]))
    return observer, q, target


@pytest.mark.parametrize('dims', [6, 3])
def test_spread_update_equals_one_update(model, dims):
    """begin_update + advance (one half-iteration a tick) ends at update()'s q*."""
    a, q, target = _observer_case(model, dims)
    b, _, _ = _observer_case(model, dims)
    for _ in range(3):
        expected = a.update(q, target)
        b.begin_update()
        done = [b.advance(q, target) for _ in range(2 * b.config.iterations)]
        assert done[-1] and not any(done[:-1]) and not b.updating
        np.testing.assert_array_equal(b.q_star, expected)


@pytest.mark.parametrize('measure_rows', [3, 6])
def test_analytic_gradient_matches_finite_differences(model, measure_rows):
    """The analytic gradient of the objective against central differences of objective()."""
    from zmp_mm_control.core.manipulability import ManipulabilityConfig, ManipulabilityObserver
    observer = ManipulabilityObserver(model, ManipulabilityConfig(measure_rows=measure_rows))
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = np.concatenate([[0.0, 0.0, 0.3], np.clip(
            ARM_HOME + rng.normal(scale=0.5, size=7), observer._lo + 0.1, observer._hi - 0.1)])
        grad = observer._gradient(q[ARM], model.ee_jacobian(q)[:, ARM])
        h = 1e-6
        fd = np.array([(observer.objective(q + h * e) - observer.objective(q - h * e)) / (2 * h)
                       for e in np.eye(NQ)[ARM]])
        # the barrier keeps its forward difference (eps 1e-5): O(eps) apart from central
        np.testing.assert_allclose(grad, fd, atol=1e-3 * max(1.0, np.abs(fd).max()))


@pytest.mark.parametrize('share', ['consistent', 'paper'])
def test_the_base_command_moves_the_torques_in_both_base_shares(model, share):
    """A zero base command and (v0 0.5, v0dot 1, psi0dot 0.3, psi0ddot 0.5) on the same tick:
    the efforts differ (before the fix the paper share gave efforts 9e-17 apart)."""
    rng = np.random.default_rng(5)
    obs, ref, _, q_star, q_star_velocity = _random_tick(model, rng, None)
    efforts = []
    for cmd in (BaseCommand(), BaseCommand(v0=0.5, psi0_dot=0.3, v0_dot=1.0, psi0_ddot=0.5)):
        ctrl = WholeBodyController(model, ControllerConfig(base_share=share,
                                                           breakaway_friction=0.0))
        _fix_q_star(ctrl, q_star, q_star_velocity)
        efforts.append(ctrl.step(obs, ref, cmd, 1e-3).effort)
    gap = np.abs(efforts[1] - efforts[0])
    print(f'\n{share}: wheel efforts {np.round(gap[7:], 3)} N m apart, arm at most '
          f'{gap[:7].max():.3f}')
    assert gap[7:].max() > 1.0
