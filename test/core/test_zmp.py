"""Multi-body ZMP (eqs. 9-10), its centroidal form, the COM (eq. 32), frames, the support
polygon and the force-angle measure; the static ZMP against PyBullet's centre of pressure."""
import math

import numpy as np
import pinocchio as pin
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.robot_parameters import ARM_HOME, RobotParameters
from zmp_mm_control.core.support_polygon import (
    SupportPolygon,
    force_angle,
    force_angle_from_zmp,
    polygon_from_points,
    support_polygon_from_urdf,
)
from zmp_mm_control.core.zmp import (
    AccelerationEstimator,
    ZmpCalculator,
    to_base_frame,
    to_odom_frame,
    wheel_momentum_rate,
)
from zmp_mm_control.core.zmp_dob import ZmpObserver
from zmp_mm_control.paths import scenario_path
from zmp_mm_control.sim.world import PlantConfig, World

MODEL = RobotModel.from_urdf()
CALC = ZmpCalculator(MODEL)
ROBOT = {**RobotParameters.from_model(MODEL).as_dict(),
         'arm_home': list(ARM_HOME)}
PAPER_HOME = yaml.safe_load(scenario_path('paper').read_text())['plant']['initial_arm_positions']


def random_state(seed):
    rng = np.random.default_rng(seed)
    q = MODEL.random_configuration(rng)
    v = rng.normal(size=10) * np.r_[0.5, 0.5, 0.5, np.full(7, 1.0)]
    a = rng.normal(size=10) * np.r_[1.0, 1.0, 1.0, np.full(7, 3.0)]
    return q, v, a


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_multibody_sums_equal_the_centroidal_momentum_rate(seed):
    q, v, a = random_state(seed)
    s_mb = CALC.sums_multibody(q, v, a)
    s_cm = CALC.sums_centroidal(q, v, a)
    assert s_cm.den > 0.2 * MODEL.total_mass * MODEL.gravity   # a meaningful ZMP
    np.testing.assert_allclose([s_mb.num_x, s_mb.num_y, s_mb.den],
                               [s_cm.num_x, s_cm.num_y, s_cm.den], rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_mb.zmp, s_cm.zmp, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_mb.momentum_rate, s_cm.momentum_rate, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_mb.com, s_cm.com, rtol=0, atol=1e-12)


def test_the_gyroscopic_term_matters():
    """The full kdot_i (with omega x I omega) is what makes the two forms agree: without it the
    per-link sum differs from the centroidal one at speed."""
    q, v, a = random_state(7)
    v = v * 5.0
    full = CALC.sums_multibody(q, v, a)
    pin.forwardKinematics(CALC.model, CALC.data, q, v, a)
    gyro_y = 0.0
    for j in range(1, CALC.model.njoints):
        inertia = CALC.model.inertias[j]
        w = CALC.data.v[j].angular
        gyro_y += (CALC.data.oMi[j].rotation @ np.cross(w, inertia.inertia @ w))[1]
    assert abs(gyro_y) > 1e-3
    np.testing.assert_allclose(full.num_x, CALC.sums_centroidal(q, v, a).num_x, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_com_of_eq32_is_pinocchios(seed):
    q, _, _ = random_state(seed)
    np.testing.assert_allclose(CALC.com_eq32(q), pin.centerOfMass(MODEL.model, MODEL.data, q),
                               atol=1e-12)
    masses, coms = MODEL.link_coms(q)
    np.testing.assert_allclose(CALC.com_eq32(q), masses @ coms / masses.sum(), atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_static_zmp_is_the_com_ground_projection(seed):
    q, _, _ = random_state(seed)
    zero = np.zeros(10)
    zmp = CALC.sums_centroidal(q, zero, zero).zmp
    com = CALC.com(q)
    np.testing.assert_allclose(zmp, [com[0], com[1], 0.0], atol=1e-12)
    np.testing.assert_allclose(CALC.sums_multibody(q, zero, zero).zmp, zmp, atol=1e-12)


def test_pure_base_acceleration_moves_the_zmp_back_by_h_over_g():
    """Rigid translation with a [m/s^2]: ZMP_x = COM_x - COM_z a / g (no angular momentum)."""
    q = MODEL.configuration([0.3, -0.2, 0.0], PAPER_HOME)
    a = np.zeros(10)
    a[0] = 1.0
    s = CALC.sums_centroidal(q, np.zeros(10), a)
    com = CALC.com(q)
    assert s.zmp[0] == pytest.approx(com[0] - com[2] * 1.0 / MODEL.gravity, abs=1e-12)
    assert s.zmp[1] == pytest.approx(com[1], abs=1e-12)
    assert s.den == pytest.approx(MODEL.total_mass * MODEL.gravity)


def test_frames_round_trip_and_base_frame_meaning():
    q = MODEL.configuration([1.0, 2.0, math.pi / 2], np.zeros(7))
    p = np.array([1.0, 2.5, 0.0])          # 0.5 m along odom y = straight ahead of the base
    np.testing.assert_allclose(to_base_frame(p, q), [0.5, 0.0, 0.0], atol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = MODEL.random_configuration(rng)
        p = rng.normal(size=3)
        np.testing.assert_allclose(to_odom_frame(to_base_frame(p, q), q), p, atol=1e-12)
    # base_link is the model's base frame: its origin is q[:2] on the ground
    q = MODEL.random_configuration(rng)
    origin = MODEL.frame_placement(q, 'base_link').translation
    np.testing.assert_allclose(to_base_frame(origin, q), [0, 0, 0], atol=1e-12)


def test_acceleration_estimator_and_wheel_momentum():
    est = AccelerationEstimator(2)
    assert est.update(np.zeros(2), np.zeros(2), 1e-3) is None
    q0, v0, a = est.update(np.ones(2), np.array([0.002, -0.001]), 1e-3)
    np.testing.assert_allclose(a, [2.0, -1.0])
    np.testing.assert_allclose(q0, 0.0)
    with pytest.raises(ValueError, match='cutoff'):
        AccelerationEstimator(2, -1.0)
    # both wheels spun up by 10 rad/s^2 facing +x: kdot about +y is 2 I_W 10
    k = wheel_momentum_rate(0.01, 0.0, (0.0, 0.0), 0.0, (0.01, 0.01), 1e-3)
    np.testing.assert_allclose(k, [0.0, 0.2, 0.0], atol=1e-12)


# --- against PyBullet -------------------------------------------------------------------------
ARM_POSES = {'paper_home': PAPER_HOME, 'robot_home': ROBOT['arm_home'],
             'reaching': [0.6, 1.0, 0.0, 0.4, 0.0, 0.6, 0.0]}


@pytest.mark.parametrize('pose', list(ARM_POSES))
def test_static_zmp_equals_pybullet_cop_without_model_errors(pose):
    """Nominal gravity compensation holds the true (= nominal) robot still: the classic and
    the corrected ZMP equal the centre of pressure within 1 mm at every step of 0.3 s (after
    the first 20 ms: reset() leaves the robot braked, and letting go of the brakes is a jolt)."""
    world = World(MODEL.urdf_text, PlantConfig())
    state = world.reset(ARM_POSES[pose])
    q, v = world.model_configuration(state)
    zero = np.zeros(10)
    zmp_static = CALC.sums_centroidal(q, zero, zero).zmp
    assert np.linalg.norm(zmp_static[:2] - state.cop[:2]) < 1e-3
    np.testing.assert_allclose(zmp_static[:2], CALC.com(q)[:2], atol=1e-12)
    errors = run_held(world, state, 320)[20:]
    world.close()
    worst = float(np.max(errors))
    print(f'{pose}: static |ZMP - CoP| max {worst * 1e3:.3f} mm (classic, paper, exact)')
    assert worst < 1e-3


def run_held(world, state, steps):
    """|ZMP - CoP| [m] (steps, 3 forms) with the arm held by nominal gravity compensation."""
    obs = ZmpObserver(MODEL)
    errors = []
    for _ in range(steps):
        q, v = world.model_configuration(state)
        est = obs.update(q, v, state.effort[:7], world.config.dt, state.velocity[7:])
        errors.append([np.linalg.norm(z[:2] - state.cop[:2])
                       for z in (est.zmp_classic, est.zmp, est.zmp_exact)])
        state = world.step(np.concatenate([MODEL.gravity_torques(q)[3:], [0.0, 0.0]]))
    return np.array(errors)


def test_static_zmp_at_another_base_pose_equals_the_cop_on_average():
    """At some base headings PyBullet's 4-contact solver chatters with period 2 (the CoP
    alternates by about +-3 mm around the COM projection of a robot at rest, and the measured
    velocities with it): the settled state and, after the brake release (20 ms), the mean over
    each pair of steps are within 1 mm."""
    world = World(MODEL.urdf_text, PlantConfig())
    state = world.reset(PAPER_HOME, base_xy_yaw=(0.4, -0.3, 0.5))
    q, _ = world.model_configuration(state)
    zero = np.zeros(10)
    assert np.linalg.norm(CALC.sums_centroidal(q, zero, zero).zmp[:2] - state.cop[:2]) < 1e-3
    obs = ZmpObserver(MODEL)
    zmps, cops = [], []
    for _ in range(300):
        q, v = world.model_configuration(state)
        est = obs.update(q, v, state.effort[:7], world.config.dt, state.velocity[7:])
        zmps.append(est.zmp_selected[:2])
        cops.append(state.cop[:2])
        state = world.step(np.concatenate([MODEL.gravity_torques(q)[3:], [0.0, 0.0]]))
    world.close()
    zmps, cops = np.array(zmps)[20:], np.array(cops)[20:]   # after the brake release
    pair = lambda x: 0.5 * (x[1:] + x[:-1])   # noqa: E731
    worst_pair = float(np.max(np.linalg.norm(pair(zmps) - pair(cops), axis=1)))
    worst_raw = float(np.max(np.linalg.norm(zmps - cops, axis=1)))
    print(f'yaw 0.5: |ZMP - CoP| max {worst_raw * 1e3:.2f} mm per step, '
          f'{worst_pair * 1e3:.3f} mm over step pairs')
    assert worst_pair < 1e-3


# --- support polygon --------------------------------------------------------------------------
POLY = support_polygon_from_urdf(MODEL.urdf_text)


def test_support_polygon_from_the_urdf_contacts():
    assert set(POLY.names) == {'left_wheel_link', 'right_wheel_link', 'caster_1_link',
                               'caster_2_link'}
    q = MODEL.configuration([0, 0, 0], np.zeros(7))
    for name, vertex in zip(POLY.names, POLY.vertices, strict=False):
        frame = MODEL.frame_placement(q, name).translation   # pinocchio's own kinematics
        np.testing.assert_allclose(vertex, frame[:2], atol=1e-12)
    left = POLY.vertices[POLY.names.index('left_wheel_link')]
    right = POLY.vertices[POLY.names.index('right_wheel_link')]
    assert np.linalg.norm(left - right) == pytest.approx(ROBOT['wheel_gauge'])
    # the wheel axle (base origin) lies on the rear edge, ZMP_des = (0.2, 0) well inside
    assert POLY.margin((0.0, 0.0))[0] == pytest.approx(0.0, abs=1e-12)
    assert POLY.contains((0.2, 0.0), margin=0.15)


def test_signed_edge_distances_on_a_square():
    sq = polygon_from_points([[1, 1], [-1, 1], [-1, -1], [1, -1]], ['a', 'b', 'c', 'd'])
    assert len(sq.vertices) == 4
    np.testing.assert_allclose(np.sort(sq.edge_distances((0, 0))), [1, 1, 1, 1])
    margin, edge = sq.margin((0.7, 0.1))
    assert margin == pytest.approx(0.3)
    p0, p1 = sq.vertices[edge], sq.vertices[(edge + 1) % 4]
    assert p0[0] == pytest.approx(1) and p1[0] == pytest.approx(1)   # the x = 1 edge
    margin, _ = sq.margin((1.5, 0.0))
    assert margin == pytest.approx(-0.5)
    assert not sq.contains((1.5, 0.0))
    with pytest.raises(ValueError, match='counter-clockwise'):
        SupportPolygon(np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]), ('a', 'b', 'c', 'd'))
    # an interior point does not become a vertex
    tri = polygon_from_points([[0, 0], [2, 0], [0, 2], [0.5, 0.5]], ['a', 'b', 'c', 'in'])
    assert 'in' not in tri.names


def test_force_angle_static_square():
    """COM at height h over the centre of a square of half-width w, gravity only:
    theta = atan(w / h) and beta = theta w m g on every edge."""
    w, h, m, g = 0.3, 0.8, 40.0, 9.81
    sq = polygon_from_points([[w, w], [-w, w], [-w, -w], [w, -w]], list('abcd'))
    fa = force_angle(sq, [0, 0, h], [0, 0, -m * g], [0, 0, 0])
    np.testing.assert_allclose(fa.theta, math.atan(w / h), atol=1e-12)
    np.testing.assert_allclose(fa.beta, math.atan(w / h) * w * m * g, rtol=1e-12)
    # the same from the ZMP form (the ground carries m g at the COM projection)
    fz = force_angle_from_zmp(sq, [0, 0, h], [0, 0], [0, 0, m * g])
    np.testing.assert_allclose(fz.beta, fa.beta, rtol=1e-12)


def test_force_angle_follows_the_zmp_to_an_edge():
    """Accelerating towards -x pushes the ZMP towards +x: the +x edge's measure falls to zero
    when the ZMP reaches it and is negative beyond; the opposite edge's grows."""
    w, h, m, g = 0.3, 0.8, 40.0, 9.81
    sq = polygon_from_points([[w, w], [-w, w], [-w, -w], [w, -w]], list('abcd'))
    com = np.array([0.0, 0.0, h])
    plus_x = [i for i in range(4) if sq.vertices[i][0] == w and sq.vertices[(i + 1) % 4][0] == w]
    minus_x = [i for i in range(4)
               if sq.vertices[i][0] == -w and sq.vertices[(i + 1) % 4][0] == -w]
    last = None
    for acc in (0.0, 1.0, 2.0, w * g / h, 5.0):
        ground = np.array([-m * acc, 0.0, m * g])          # F_g = m (cdd + g z)
        zmp = (com[0] - h * acc / g * -1.0, 0.0)           # ZMP_x = c_x - h cdd_x / g
        fa = force_angle_from_zmp(sq, com, zmp, ground)
        beta = fa.beta[plus_x[0]]
        if acc == pytest.approx(w * g / h):
            assert beta == pytest.approx(0.0, abs=1e-9)
        if last is not None:
            assert beta < last
            assert fa.beta[minus_x[0]] > 0
        last = beta
        assert np.sign(sq.margin(zmp)[0]) == np.sign(fa.minimum) or abs(fa.minimum) < 1e-9
    assert last < 0 and fa.edge == plus_x[0]


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.2, 0.7), st.floats(-0.4, 0.4), st.floats(0.3, 1.2))
def test_force_angle_sign_is_the_zmp_side_of_each_edge(x, y, h):
    """With a vertical ground force, an edge's angle is positive exactly when the ZMP is on the
    inside of that edge."""
    com = np.array([0.2, 0.0, h])
    fa = force_angle_from_zmp(POLY, com, (x, y), [0.0, 0.0, 400.0])
    dist = POLY.edge_distances((x, y))
    for i in range(len(dist)):
        if abs(dist[i]) > 1e-6:
            assert np.sign(fa.theta[i]) == np.sign(dist[i]), (i, dist[i], fa.theta[i])
