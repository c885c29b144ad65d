"""core.zmp_prediction and check 6 of core.goal_validation: the predicted ZMP, re-timing,
UNSTABLE_TIMING."""
import math

import numpy as np
import pytest

from zmp_mm_control.core.goal_validation import (
    Code,
    Context,
    Goal,
    GoalPoint,
    Workspace,
    validate_goal,
)
from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.reachability import HOME_ARM
from zmp_mm_control.core.trajectory import Limits, ReferenceSample, Waypoint, plan
from zmp_mm_control.core.zmp_prediction import (
    GRAVITY,
    StabilityLimits,
    com_in_base,
    horizontal_shift,
    predict,
)

PAPER_ARM = tuple(HOME_ARM)
DOWN = (0.0, 1.0, 0.0, 0.0)
HOME = np.array([0.6, 0.0, 0.95])
FAST = Limits(1.0, 3.0, 50.0, 0.5, 2.0, 50.0)
NOW = 50 * 10**9


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


@pytest.fixture(scope='module')
def stability(model):
    return StabilityLimits.from_model(model)


@pytest.fixture(scope='module')
def workspace(model):
    return Workspace.from_model(model)


@pytest.fixture(scope='module')
def com(model):
    return com_in_base(model, PAPER_ARM)


def _context(com):
    """The generator holding the paper's start pose, base at the origin, COM at `com`."""
    return Context(now_ns=NOW, base_pose=(0.0, 0.0, 0.0),
                   state_at=lambda t: ReferenceSample.at_rest(HOME, np.array(DOWN)), com=com)


def _rigid_zmp_x(model, arm, a_x):
    """Independent of the module: the ZMP of every body translating at a_x, from the bodies'
    own masses and centres, sum m_i (g x_i - z_i a) / (g sum m_i)."""
    m, c = model.link_coms(model.configuration((0.0, 0.0, 0.0), arm))
    return float(np.sum(m * (GRAVITY * c[:, 0] - c[:, 2] * a_x)) / (GRAVITY * m.sum()))


def test_the_shift_is_the_rigid_robots_zmp_from_its_bodies(model, com):
    # the paper's pose: COM 0.203 m ahead of the axle, 0.435 m high (44.3 mm per m/s^2; the
    # paper's controller swings 44 mm per m/s^2, docs/speed_scaling.md)
    assert com[0] == pytest.approx(0.203, abs=1e-3) and com[2] == pytest.approx(0.435, abs=1e-3)
    for a in (-2.0, 0.5, 1.5):
        shift = horizontal_shift(np.array([[0.3, 0.0, 0.0]]), np.array([[a, 0.0, 0.0]]), com[2])
        assert com[0] + shift[0, 0] == pytest.approx(_rigid_zmp_x(model, PAPER_ARM, a), abs=1e-9)
        assert shift[0, 1] == 0.0


def test_the_shift_follows_the_path_not_the_odom_axes():
    h = 0.4
    # moving along +y (the base heads along it): accelerating moves the ZMP back, along -x
    s = horizontal_shift(np.array([[0.0, 0.5, 0.0]]), np.array([[0.0, 2.0, 0.0]]), h)
    np.testing.assert_allclose(s[0], [-h / GRAVITY * 2.0, 0.0], atol=1e-12)
    # turning left along +x: the centripetal acceleration points left, the ZMP goes right
    s = horizontal_shift(np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]), h)
    np.testing.assert_allclose(s[0], [0.0, -h / GRAVITY], atol=1e-12)
    # from rest, the direction is the acceleration's
    s = horizontal_shift(np.zeros((1, 3)), np.array([[-1.0, 0.0, 0.0]]), h)
    np.testing.assert_allclose(s[0], [-h / GRAVITY, 0.0], atol=1e-12)


def _line(limits, length=1.5, timed=None):
    start = ReferenceSample.at_rest(HOME, np.array(DOWN))
    return plan(start, [Waypoint(HOME + [length, 0.0, 0.0], np.array(DOWN), True, timed)],
                limits)


def _front_bound(com, st):
    """The acceleration at which braking brings the ZMP to the traction front less the model
    margin, by hand: k = mu h / L, front = (x + k x_c) / (1 + k)."""
    k = st.traction_coefficient * com[2] / 0.45
    front = (com[0] + k * 0.45) / (1 + k)
    return GRAVITY * (front - st.model_margin - com[0]) / com[2]


def test_prediction_of_a_line_is_the_hand_computation(com, stability):
    traj = _line(Limits(1.0, 1.0, 50.0, 0.5, 2.0, 50.0))
    pred = predict(traj, com, stability)
    h_g = com[2] / GRAVITY
    # 1 m/s^2 both ways: to the axle (back) and toward the casters (front) by 44.3 mm
    assert pred.peak_acceleration == pytest.approx(1.0, abs=1e-6)
    assert pred.static_margin == pytest.approx(min(com[0], 0.2), abs=2e-3)
    assert pred.margin == pytest.approx(com[0] - h_g * 1.0, abs=1e-4)     # the axle
    k = stability.traction_coefficient * com[2] / 0.45
    front = (com[0] + k * 0.45) / (1 + k)
    assert pred.traction == pytest.approx(front - com[0] - h_g, abs=1e-4)
    assert pred.holds
    assert pred.scale == pytest.approx(_front_bound(com, stability) / 1.0, rel=1e-3)


def test_an_untimed_fast_goal_is_re_timed_to_the_hand_bound(workspace, stability, com):
    ctx = _context(com)
    g = Goal(('ee_link',), 'odom', 0, (GoalPoint(positions=(tuple(HOME + [1.5, 0, 0]),),
                                                 quaternions=(DOWN,)),))
    v = validate_goal(g, ctx, FAST, workspace, stability=stability)
    assert v.accepted, v.reason
    bound = _front_bound(com, stability)
    assert v.retimed[0] == 3.0
    # within the backoff of the bound (0.98 per attempt), never above it
    assert 0.95 * bound <= v.retimed[1] <= bound
    assert v.prediction.holds and v.prediction.traction >= stability.model_margin - 1e-6
    assert 're-timed for stability: linear acceleration 3 -> ' in v.reason
    assert v.trajectory.duration > _line(FAST).duration + 0.2
    # off: the plan at the limits asked for
    off = validate_goal(g, ctx, FAST, workspace)
    assert off.accepted and off.retimed is None and off.prediction is None
    assert off.trajectory.duration == pytest.approx(_line(FAST).duration)


def _timed(ctx, workspace, stability, t):
    g = Goal(('ee_link',), 'odom', 0, (GoalPoint(positions=(tuple(HOME + [1.5, 0, 0]),),
                                                 quaternions=(DOWN,), velocities=((0.0,) * 6,),
                                                 time_from_start_ns=int(t * 1e9)),))
    return validate_goal(g, ctx, FAST, workspace, stability=stability)


def test_a_timed_goal_keeps_its_times_or_is_unstable_timing(workspace, stability, com):
    ctx = _context(com)
    bound = _front_bound(com, stability)
    # 1.5 m at 1 m/s needs 1.5 + 1 / a s: 1.83 s at 3 m/s^2, ~2.23 s at the bound
    tight = _timed(ctx, workspace, stability, 2.0)
    assert tight.code == Code.UNSTABLE_TIMING, tight.reason
    assert tight.reason.startswith('point 0: predicted ZMP margin ')
    assert 'behind the traction front' in tight.reason and 'with the given times' in tight.reason
    assert 'segment 0 needs 2.2' in tight.reason and 'given 2.000 s' in tight.reason
    loose = _timed(ctx, workspace, stability, 2.5)
    assert loose.accepted and loose.timed, loose.reason
    assert loose.trajectory.duration == pytest.approx(2.5)
    assert 'm/s^2, within its times; predicted ZMP margin' in loose.reason
    assert loose.prediction.holds and loose.retimed[1] <= bound
    # the minimum duration at the re-timed acceleration is what the reason said was needed
    assert 1.5 + 1.0 / loose.retimed[1] == pytest.approx(2.25, abs=0.03)


def test_slow_goals_are_left_alone(workspace, stability, com):
    ctx = _context(com)
    g = Goal(('ee_link',), 'odom', 0, (GoalPoint(positions=(tuple(HOME + [0.5, 0.3, 0]),),
                                                 quaternions=(DOWN,)),))
    slow = Limits(0.25, 1.0, 50.0, 0.5, 2.0, 50.0)
    v = validate_goal(g, ctx, slow, workspace, stability=stability)
    plain = validate_goal(g, ctx, slow, workspace)
    assert v.accepted and v.retimed is None and v.prediction.holds
    assert v.trajectory.duration == plain.trajectory.duration
    assert 'predicted ZMP margin' in v.reason and 'required 70 mm' in v.reason


def test_a_start_outside_the_requirement_is_not_rated(workspace, stability):
    # the nominal COM 30 mm from the axle: no timing keeps 70 mm, so the check says so and
    # leaves the goal to the controller's speed scaling rather than strand the robot
    ctx = _context((0.03, 0.0, 0.435))
    g = Goal(('ee_link',), 'odom', 0, (GoalPoint(positions=(tuple(HOME + [0.5, 0, 0]),),
                                                 quaternions=(DOWN,)),))
    v = validate_goal(g, ctx, FAST, workspace, stability=stability)
    assert v.accepted and v.retimed is None
    assert 'stability not predicted: at rest the nominal ZMP is 30.0 mm inside' in v.reason


def test_limits_problems():
    from zmp_mm_control.core.support_polygon import SupportPolygon
    poly = SupportPolygon(np.array([[0, -0.2], [0.4, -0.2], [0.4, 0.2], [0, 0.2]]), tuple('abcd'))
    assert StabilityLimits(poly).problems() == []
    bad = StabilityLimits(poly, band=-1.0, spacing=math.nan)
    assert len(bad.problems()) == 2
    assert StabilityLimits(poly, traction_coefficient=0.0).traction_front((0.2, 0, 0.4)) == \
        math.inf
