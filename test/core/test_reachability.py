"""core.reachability and the generator's check 5 (core.goal_validation): a tool pose is reached
with every arm joint a margin inside its limits, or named as beyond it; a plan may lead out of
such a pose, not into one. Solutions are checked by forward kinematics on a model of their own."""
import numpy as np
import pinocchio as pin
import pytest

from zmp_mm_control.core.goal_validation import (
    Code,
    Context,
    Goal,
    GoalPoint,
    Workspace,
    validate_goal,
)
from zmp_mm_control.core.model import ARM, RobotModel
from zmp_mm_control.core.reachability import HOME_ARM, ReachChecker, ReachConfig
from zmp_mm_control.core.trajectory import Limits, ReferenceSample

DOWN = (0.0, 1.0, 0.0, 0.0)
LIMITS = Limits(0.25, 1.0, 50.0, 0.5, 2.0, 50.0)
# Random-goal 1:69 of the campaign (seed 1) before this check: tool down 1.213 m high, 1.02 m
# ahead; the arm drove arm_joint_6 into its 2.6 rad limit and the robot fell.
HIGH_DOWN = (1.023, -0.287, 1.213)


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


@pytest.fixture(scope='module')
def checker(model):
    return ReachChecker(model)


def pose_of(model, q):
    oMe = model.ee_placement(q)
    return oMe.translation.copy(), pin.Quaternion(oMe.rotation).coeffs().copy()


def test_poses_of_configurations_inside_the_margin_are_reached(model, checker):
    rng = np.random.default_rng(3)
    other = RobotModel.from_urdf()          # forward kinematics on its own data
    margin = checker.config.joint_margin
    lo, hi = model.limits.lower + margin, model.limits.upper - margin
    errors = []
    for _ in range(20):
        q = np.concatenate([[rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)],
                            rng.uniform(lo, hi)])
        p, quat = pose_of(model, q)
        r = checker.reach(p, quat, (0.0, 0.0, 0.0))
        assert r.reached, (q, r)
        assert np.all(r.q[ARM] >= lo - 1e-12) and np.all(r.q[ARM] <= hi + 1e-12)
        got = other.ee_placement(r.q)
        errors.append(np.linalg.norm(got.translation - p))
        R = pin.Quaternion(quat[3], *quat[:3]).toRotationMatrix()
        assert np.linalg.norm(pin.log3(R @ got.rotation.T)) <= checker.config.orientation_tolerance
    print(f'\n20 random poses reached, position error at most {max(errors) * 1e3:.3f} mm')
    assert max(errors) <= checker.config.position_tolerance


def test_a_high_tool_down_pose_is_beyond_the_wrist(model, checker):
    r = checker.reach(HIGH_DOWN, DOWN, (0.0, 0.0, 0.0))
    print(f'\n{HIGH_DOWN} tool down: {r.position_error * 1e3:.1f} mm, '
          f'{r.orientation_error:.3f} rad off, {r.limiting_joint} at its bound')
    assert not r.reached and r.limiting_joint == 'arm_joint_6'
    # not the margin's doing: with none at all it is still off (tool down, the wrist's limit
    # puts the ceiling near 1.19 m here; 1.13 m with the 0.25 rad margin)
    bare = ReachChecker(model, ReachConfig(joint_margin=0.0)).reach(HIGH_DOWN, DOWN, (0, 0, 0))
    assert not bare.reached and bare.position_error > 0.02, bare


def test_bad_margins_are_refused(model):
    for bad in (-0.1, float('nan'), 2.0):
        with pytest.raises(ValueError, match='joint_margin'):
            ReachChecker(model, ReachConfig(joint_margin=bad))


def _goal(*positions):
    pts = tuple(GoalPoint(positions=(tuple(p),), quaternions=(DOWN,),
                          velocities=((0.0,) * 6,)) for p in positions)
    return Goal(joint_names=('ee_link',), frame_id='odom', stamp_ns=0, points=pts)


def _context(model, arm, base=(0.0, 0.0, 0.0)):
    p, quat = pose_of(model, RobotModel.configuration(base, arm))
    start = ReferenceSample.at_rest(p, quat)
    return Context(now_ns=0, base_pose=tuple(base), state_at=lambda _t: start), p


def test_the_generator_rejects_a_plan_into_the_limits_and_names_it(model):
    ws = Workspace.from_model(model)
    ctx, start = _context(model, HOME_ARM)
    v = validate_goal(_goal(HIGH_DOWN), ctx, LIMITS, ws)
    print(f'\n{v.code.name}: {v.reason}')
    assert v.code == Code.OUT_OF_REACH_JOINT_LIMITS
    assert 'arm_joint_6 at its bound' in v.reason and '0.25 rad inside' in v.reason
    # the same goal passes the older checks (height, reach from the shoulder)
    assert validate_goal(_goal(HIGH_DOWN), ctx, LIMITS,
                         Workspace.from_model(model, joint_margin=None)).accepted
    # a goal along the way, low enough, is accepted
    assert validate_goal(_goal(start + [0.3, 0.0, 0.0]), ctx, LIMITS, ws).accepted


def test_a_plan_may_lead_out_of_a_pose_beyond_the_margin(model):
    ws = Workspace.from_model(model)
    # tool down 1.17 m high: reached only with arm_joint_6 past 2.35 rad (2.6 - 0.25)
    there = ReachChecker(model, ReachConfig(joint_margin=0.0)).reach((1.023, -0.287, 1.17),
                                                                       DOWN, (0, 0, 0))
    assert there.reached and there.q[ARM][5] > 2.35, there
    ctx, start = _context(model, there.q[ARM], there.q[:3])
    assert not ws.joints.reach(start, DOWN, there.q[:3]).reached
    v = validate_goal(_goal(start - [0.0, 0.0, 0.2]), ctx, LIMITS, ws)
    assert v.accepted, v.reason
    # ... and not to stay there: a goal that ends beside it is refused
    v = validate_goal(_goal(start + [0.0, 0.0, 0.005]), ctx, LIMITS, ws)
    assert v.code == Code.OUT_OF_REACH_JOINT_LIMITS, v.reason
    assert 'final pose' in v.reason
