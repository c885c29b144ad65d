"""The ZMP disturbance observer against PyBullet's centre of pressure, with the true robot's
default model errors (COM, mass and inertia errors on the arm, a 1.5 kg payload at the tool).

The robot is driven in-process: wheel torques for an accelerate / cruise / brake profile with
1 m/s^2 (a forward-velocity loop on the nominal total mass) and the arm held in its home pose by
a joint-space PD through the nominal inertia plus the nominal gravity, Coriolis and base
coupling terms: everything the controller knows, nothing it does not.
"""
import math

import numpy as np
import pytest
import yaml

from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.robot_parameters import RobotParameters
from zmp_mm_control.core.zmp import ZmpSums, to_base_frame
from zmp_mm_control.core.zmp_dob import (
    WindowAcceleration,
    ZmpObserver,
    ZmpObserverParams,
    corrected_zmp,
    tool_wrench,
)
from zmp_mm_control.paths import scenario_path
from zmp_mm_control.sim.model_errors import ModelErrors, apply_model_errors
from zmp_mm_control.sim.world import PlantConfig, World

MODEL = RobotModel.from_urdf()
HOME = np.array(yaml.safe_load(scenario_path('paper').read_text())['plant']
                ['initial_arm_positions'])
ROBOT = RobotParameters.from_model(MODEL).as_dict()
SETTLE = 300          # [steps] DOB settling before errors are counted (its cut-off is 100 rad/s)


def acceleration_profile(t, peak=1.0, start=0.2, accel=0.5, cruise=0.8, ramp=0.05):
    """[m/s^2]: +peak for `accel` s, 0 for `cruise` s, -peak for `accel` s, 50 ms ramps."""
    def plateau(t0, t1):
        return np.clip((t - t0) / ramp, 0, 1) - np.clip((t - t1) / ramp, 0, 1)
    t1 = start + accel
    t2 = t1 + cruise
    return peak * (plateau(start, t1) - plateau(t2, t2 + accel))


def drive(errors: ModelErrors, seconds: float, peak: float):
    """Run the true robot; returns the per-step samples the observer needs plus the CoP."""
    world = World(apply_model_errors(MODEL.urdf_text, errors), PlantConfig())
    state = world.reset(HOME)
    dt = world.config.dt
    R, W = ROBOT['wheel_radius'], ROBOT['wheel_gauge']
    m_total, i_yaw = ROBOT['total_mass'], ROBOT['yaw_inertia']
    v_ref = 0.0
    samples = []
    for k in range(int(round(seconds / dt))):
        a_ref = acceleration_profile(k * dt, peak)
        q, v = world.model_configuration(state)
        samples.append((q, v, state.effort[:7].copy(), state.velocity[7:].copy(),
                        state.cop.copy(), state.tipped))
        psi = q[2]
        v_fwd = v[0] * math.cos(psi) + v[1] * math.sin(psi)
        force = m_total * (a_ref + 20.0 * (v_ref - v_fwd))          # [N] forward
        torque_z = i_yaw * (-20.0 * v[2] - 50.0 * psi)             # [N m] hold the heading
        tau_r = force * R / 2 + torque_z * R / W
        tau_l = force * R / 2 - torque_z * R / W
        a_des = np.zeros(10)
        a_des[0], a_des[1] = a_ref * math.cos(psi), a_ref * math.sin(psi)
        a_des[3:] = 400.0 * (HOME - q[3:]) - 40.0 * v[3:]
        tau_arm = (MODEL.mass_matrix(q) @ a_des + MODEL.nonlinear_effects(q, v))[3:]
        state = world.step(np.concatenate([tau_arm, [tau_l, tau_r]]))
        v_ref += a_ref * dt
    world.close()
    return samples


def observe(samples, params=ZmpObserverParams()):
    obs = ZmpObserver(MODEL, params)
    rows = []
    for q, v, tau, wheels, cop, _ in samples:
        est = obs.update(q, v, tau, 1e-3, wheels)
        rows.append((est, cop))
    return rows


def rms_errors(rows):
    """RMS of the planar distance to the CoP [m] for classic / paper / exact, after SETTLE."""
    out = {}
    for name in ('zmp_classic', 'zmp', 'zmp_exact'):
        e = np.array([getattr(est, name)[:2] - cop[:2] for est, cop in rows[SETTLE:]])
        out[name] = float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
    return out


@pytest.fixture(scope='module')
def moving_run():
    return drive(ModelErrors.default(), seconds=2.4, peak=1.0)


def test_dob_halves_the_zmp_error_along_a_1_m_s2_motion(moving_run):
    samples = moving_run
    assert not any(s[5] for s in samples), 'the robot must stay upright'
    v = np.array([s[1] for s in samples])
    psi = np.array([s[0][2] for s in samples])
    v_fwd = v[:, 0] * np.cos(psi) + v[:, 1] * np.sin(psi)
    a_fwd = np.convolve(np.diff(v_fwd) / 1e-3, np.ones(20) / 20, mode='valid')
    assert a_fwd.max() > 0.9 and a_fwd.min() < -0.9, 'the motion must reach ~1 m/s^2'
    params = ZmpObserverParams()
    rows = observe(samples, params)
    rms = rms_errors(rows)
    print(f"\nRMS |ZMP - CoP| under ModelErrors.default(), +-1 m/s^2: classic "
          f"{rms['zmp_classic'] * 1e3:.2f} mm, DOB paper form {rms['zmp'] * 1e3:.2f} mm, "
          f"DOB exact form {rms['zmp_exact'] * 1e3:.2f} mm")
    published = 'zmp_exact' if params.zmp_form == 'exact' else 'zmp'
    # measured 2.54 mm against the classic 15.17 (6.0x): asserted with a 1.5x margin
    assert rms[published] < 1.5 * 2.54e-3
    assert rms[published] * 6.0 / 1.5 <= rms['zmp_classic']
    # the default form is the one closer to the ground truth
    assert rms[published] <= min(rms['zmp'], rms['zmp_exact'])
    # the estimate is there all along, not only on average: at the acceleration peaks too
    err = np.array([np.linalg.norm(est.zmp_selected[:2] - cop[:2]) for est, cop in rows])
    err_classic = np.array([np.linalg.norm(est.zmp_classic[:2] - cop[:2]) for est, cop in rows])
    assert np.percentile(err[SETTLE:], 95) < np.percentile(err_classic[SETTLE:], 50)


def test_dob_sees_the_payload(moving_run):
    """The equivalent tool wrench carries (about) the payload's and the link errors' weight,
    downwards on the robot: the sign eqs. 18-19 need."""
    rows = observe(moving_run[:SETTLE])
    est = rows[-1][0]
    errors = ModelErrors.default()
    payload_weight = errors.payload_mass * MODEL.gravity
    assert -1.3 * payload_weight < est.wrench[2] < -0.8 * payload_weight
    # and the corrected ZMP moves from the classic one towards the payload (ahead, +x base)
    assert est.zmp_selected_base[0] > est.zmp_classic_base[0] + 5e-3
    assert est.ground_force[2] == pytest.approx(est.sums.den - est.wrench[2])


def test_static_robot_dob_is_closer_to_the_cop_than_classic():
    samples = drive(ModelErrors.default(), seconds=0.8, peak=0.0)
    rows = observe(samples)
    rms = rms_errors(rows)
    print(f"\nstatic, ModelErrors.default(): RMS |ZMP - CoP| classic {rms['zmp_classic'] * 1e3:.2f}"
          f" mm, paper {rms['zmp'] * 1e3:.2f} mm, exact {rms['zmp_exact'] * 1e3:.2f} mm")
    # measured: exact 4.20 mm, paper 9.78, classic 14.98 (1.5x margins)
    assert rms['zmp_exact'] < 1.5 * 4.20e-3
    assert rms['zmp_exact'] * 3.57 / 1.5 < rms['zmp_classic']
    assert rms['zmp'] < rms['zmp_classic']
    est, cop = rows[-1]
    assert np.linalg.norm(est.zmp_selected[:2] - cop[:2]) \
        < np.linalg.norm(est.zmp_classic[:2] - cop[:2])


def test_without_model_errors_the_correction_is_small():
    samples = drive(ModelErrors.none(), seconds=1.6, peak=1.0)
    rows = observe(samples)
    forces = np.array([np.linalg.norm(est.wrench[:3]) for est, _ in rows[SETTLE:]])
    shift = np.array([np.linalg.norm(est.zmp_exact[:2] - est.zmp_classic[:2])
                      for est, _ in rows[SETTLE:]])
    print(f'\nno model errors: |f_dis| median {np.median(forces):.2f} N, '
          f'|exact - classic| max {shift.max() * 1e3:.2f} mm')
    # vs the 1.5 kg payload's 14.7 N and a ~13 mm shift with the default errors
    assert np.median(forces) < 1.5
    assert np.median(shift) < 1e-3


def test_exact_form_is_frame_invariant_and_paper_form_is_not():
    rng = np.random.default_rng(1)
    sums = ZmpSums(num_x=0.3 * 440.0, num_y=-0.02 * 440.0, den=440.0, com=np.zeros(3),
                   momentum_rate=np.zeros(6))
    wrench = np.array([2.0, -1.0, -15.0, 0.3, 0.5, 0.0])
    tool = np.array([0.9, 0.1, 1.0])
    _, exact = corrected_zmp(sums, wrench, tool)
    for _ in range(5):
        pose = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)])
        paper_b, exact_b = corrected_zmp(sums, wrench, tool, pose)
        np.testing.assert_allclose(exact_b, exact, atol=1e-12)
        # paper - exact = classic (in the frame of the sums) * (-f_z) / (D - f_z)
        classic_b = to_base_frame(sums.zmp, pose)
        expected = classic_b[:2] * (-wrench[2]) / (sums.den - wrench[2])
        got = to_base_frame(paper_b, pose)[:2] - to_base_frame(exact, pose)[:2]
        np.testing.assert_allclose(got, expected, atol=1e-12)


def test_payload_correction_by_hand():
    """A point payload m at p, static: the single fraction is the COM of robot + payload."""
    m_robot, m_p, g = 44.0, 1.5, 9.81
    com = np.array([0.2, 0.01, 0.6])
    sums = ZmpSums(num_x=com[0] * m_robot * g, num_y=com[1] * m_robot * g, den=m_robot * g,
                   com=com, momentum_rate=np.zeros(6))
    p = np.array([0.7, -0.1, 0.9])
    _, exact = corrected_zmp(sums, np.array([0, 0, -m_p * g, 0, 0, 0]), p)
    np.testing.assert_allclose(exact[:2], (m_robot * com[:2] + m_p * p[:2]) / (m_robot + m_p),
                               atol=1e-12)


def _tool_jacobian():
    import pinocchio as pin
    q = MODEL.configuration([0.3, -0.2, 0.4], HOME)
    return pin.computeFrameJacobian(MODEL.model, MODEL.data, q, MODEL.ee_frame_id,
                                    pin.LOCAL_WORLD_ALIGNED)[:, 3:]


def _plain(J, d, lam=1e-3):
    return -np.linalg.solve(J @ J.T + lam ** 2 * np.eye(6), J @ d)


def test_stuck_joints_friction_is_not_read_as_a_tool_wrench():
    """Eq. 15 with joints 1 and 6 stuck, holding 0.4 N m of friction the DOB cannot tell from
    a wrench: the plain pseudo-inverse turns it into a tool wrench, the weighted one does not;
    with every joint moving both are the damped pseudo-inverse."""
    J = _tool_jacobian()
    wrench_true = np.array([0.5, -1.0, -14.7, 0.05, -0.1, 0.02])   # on the robot, at the tool
    d = J.T @ -wrench_true
    reg = (1e-3 ** 2 + 0.03 ** 2) * np.eye(6)
    moving = np.ones(7)
    np.testing.assert_allclose(tool_wrench(J, d, moving, 0.5, 1e-6 * np.eye(6), 0.0,
                                           np.zeros(6)), _plain(J, d), atol=1e-9)
    friction = np.zeros(7)
    friction[[0, 5]] = [0.4, -0.4]
    stuck = np.where(friction != 0, 0.0, 1.0)
    plain = _plain(J, d + friction)
    weighted = tool_wrench(J, d + friction, stuck, 0.5, reg, 0.03, -wrench_true)
    err_plain = np.abs(plain - wrench_true)
    err_weighted = np.abs(weighted - wrench_true)
    print(f'\nstuck friction 0.4 N m on joints 1, 6: tool wrench error, plain pseudo-inverse '
          f'{np.round(err_plain, 3)}, weighted {np.round(err_weighted, 4)} [N, N m]')
    assert err_plain.max() > 0.3
    assert err_weighted.max() < 0.02 * err_plain.max()
    # what the five moving joints cannot see is held at the previous wrench, not pulled to 0
    held = tool_wrench(J, d + friction, stuck, 0.5, reg, 0.03, np.zeros(6))
    assert np.abs(held - wrench_true).max() > 10 * err_weighted.max()


def test_a_payload_at_rest_is_seen_through_the_friction_band():
    """Every joint stuck (a robot standing still), the 1.5 kg payload's torque on the shoulder
    and elbow far beyond the 0.5 N m band: starting from no wrench at all, the estimate becomes
    one that leaves every joint's disturbance within the band, and so most of the weight (the
    band leaves the rest uncertain: the least wrench that friction could make up for)."""
    J = _tool_jacobian()
    wrench_true = np.array([0.0, 0.0, -14.7, 0.0, 0.0, 0.0])
    friction = np.random.default_rng(3).uniform(-0.5, 0.5, 7)
    d = J.T @ -wrench_true + friction
    reg = (1e-3 ** 2 + 0.03 ** 2) * np.eye(6)
    previous = np.zeros(6)
    for _ in range(200):                        # 0.2 s of samples
        w = tool_wrench(J, d, np.zeros(7), 0.5, reg, 0.03, previous)
        previous = -w
    residual = d - J.T @ previous
    print(f'\nall joints stuck, 1.5 kg payload: f_z {w[2]:.2f} N (true {wrench_true[2]}), '
          f'largest unexplained joint disturbance {np.abs(residual).max():.3f} N m')
    assert np.abs(residual).max() < 0.5 + 1e-3
    assert -1.2 * 14.7 < w[2] < -0.7 * 14.7
    # with no band (friction assumed known) a joint at rest would teach nothing
    w0 = tool_wrench(J, J.T @ -wrench_true, np.zeros(7), 0.0, reg, 0.03, np.zeros(6))
    assert abs(w0[2]) < 1e-6


def test_bad_input_and_parameters_are_refused():
    with pytest.raises(ValueError, match='dob_cutoff'):
        ZmpObserver(MODEL, ZmpObserverParams(dob_cutoff=0.0))
    with pytest.raises(ValueError, match='zmp_form'):
        ZmpObserverParams(zmp_form='average').validate()
    with pytest.raises(ValueError, match='coulomb_friction'):
        ZmpObserverParams(coulomb_friction=float('nan')).validate()
    with pytest.raises(ValueError, match='stuck_joint_weight'):
        ZmpObserverParams(stuck_joint_weight=1.5).validate()
    with pytest.raises(ValueError, match='stuck_memory'):
        ZmpObserverParams(stuck_memory=-1.0).validate()
    with pytest.raises(ValueError, match='static_friction_band'):
        ZmpObserverParams(static_friction_band=float('inf')).validate()
    with pytest.raises(ValueError, match='wrench_hold must be > 0'):
        ZmpObserverParams(wrench_damping=0.0, wrench_hold=0.0).validate()
    obs = ZmpObserver(MODEL)
    q = MODEL.configuration([0, 0, 0], HOME)
    first = obs.update(q, np.zeros(10), np.zeros(7), 1e-3)
    assert not first.dynamic
    bad = np.zeros(10)
    bad[4] = np.nan
    with pytest.raises(ValueError, match='non-finite'):
        obs.update(q, bad, np.zeros(7), 1e-3)
    with pytest.raises(ValueError, match='dt'):
        obs.update(q, np.zeros(10), np.zeros(7), 0.0)
    # the refused samples changed nothing: the next good one is the second sample
    second = obs.update(q, np.zeros(10), np.zeros(7), 1e-3)
    assert second.dynamic
    np.testing.assert_allclose(second.zmp_classic, first.zmp_classic, atol=1e-12)


def test_the_two_interval_acceleration_is_centred_and_blind_to_period_2_chatter():
    """acceleration_window 2: a = (v_k - v_{k-2}) / (2 dt) at the middle sample; a constant
    acceleration exactly, an alternation at the sampling period not at all (window 1 reads it
    whole); right after a reset one interval first."""
    dt, a_true = 1e-3, 0.7
    for window in (1, 2):
        est = WindowAcceleration(window)
        assert est.update(np.zeros(2), np.zeros(2), dt, 'first') is None
        q1, v1, a, then, span = est.update(np.ones(2), np.full(2, a_true * dt), dt, 'second')
        assert span == dt and then == 'first' and a == pytest.approx([a_true] * 2)
        out = est.update(2 * np.ones(2), np.full(2, 2 * a_true * dt), dt, 'third')
        assert out[2] == pytest.approx([a_true] * 2)
        assert out[4] == pytest.approx(window * dt)
        assert out[3] == ('first' if window == 2 else 'second')
        np.testing.assert_array_equal(out[0], np.ones(2))   # the middle (2), the start (1)
    chatter = [0.0, 1e-3, 0.0, 1e-3, 0.0]          # [rad/s] velocity alternating each sample
    reads = {}
    for window in (1, 2):
        est = WindowAcceleration(window)
        reads[window] = [est.update(np.zeros(1), np.array([v]), dt) for v in chatter][-1][2][0]
    assert reads[2] == pytest.approx(0.0, abs=1e-12)
    assert abs(reads[1]) == pytest.approx(1.0)      # [rad/s^2] all of it
    with pytest.raises(ValueError, match='window'):
        WindowAcceleration(3)
    with pytest.raises(ValueError, match='acceleration_window'):
        ZmpObserverParams(acceleration_window=3).validate()
