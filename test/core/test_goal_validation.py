"""core.goal_validation: every rejection code with its reason, and accepted goals' plans."""
import math
from dataclasses import replace

import numpy as np
import pytest

from zmp_mm_control.core.goal_validation import (
    Code,
    Context,
    Goal,
    GoalPoint,
    Workspace,
    check_workspace,
    goal_digest,
    validate_goal,
    waypoints_of,
)
from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.trajectory import Limits, ReferenceSample, Waypoint

DOWN = (0.0, 1.0, 0.0, 0.0)
HOME = np.array([0.6, 0.0, 0.95])
LIMITS = Limits(0.25, 1.0, 50.0, 0.5, 2.0, 50.0)
NOW = 50 * 10**9


@pytest.fixture(scope='module')
def workspace():
    return Workspace.from_model(RobotModel.from_urdf())


def context(base=(0.0, 0.0, 0.0), state=None):
    state = state or ReferenceSample.at_rest(HOME, DOWN)
    return Context(now_ns=NOW, base_pose=base, state_at=lambda t: state)


def point(pos, quat=DOWN, t=0.0, stop=True, vel=None):
    vels = ((0.0,) * 6,) if stop else ()
    if vel is not None:
        vels = (vel,)
    return GoalPoint(positions=(tuple(pos),), quaternions=(tuple(quat),), velocities=vels,
                     time_from_start_ns=int(round(t * 1e9)))


def goal(*points, names=('ee_link',), frame='odom', stamp=0):
    return Goal(joint_names=names, frame_id=frame, stamp_ns=stamp, points=tuple(points))


def verdict_of(g, workspace, **kw):
    return validate_goal(g, kw.pop('ctx', context()), LIMITS, workspace, **kw)


def test_workspace_comes_from_the_urdf(workspace):
    assert workspace.shoulder_height == pytest.approx(0.60)
    assert workspace.reach == pytest.approx(0.95)      # 0.40 + 0.40 + 0.15
    assert workspace.max_height == pytest.approx(0.60 + 0.95 - 0.05)


TARGET = tuple(HOME + [0.2, 0.0, 0.0])


@pytest.mark.parametrize('g, code, words', [
    (goal(), Code.NO_POINTS, 'no points'),
    (goal(point(TARGET), names=('tool0',)), Code.INVALID_JOINT_NAMES, "'tool0'"),
    (goal(point(TARGET), names=()), Code.INVALID_JOINT_NAMES, '[]'),
    (goal(point(TARGET), names=('ee_link', 'ee_link')), Code.INVALID_JOINT_NAMES, 'ee_link'),
    (goal(point(TARGET), frame='base_link'), Code.INVALID_FRAME, "'base_link'"),
    (goal(GoalPoint(positions=(), quaternions=())), Code.MALFORMED_POINT, 'exactly one'),
    (goal(point((math.nan, 0, 1))), Code.NON_FINITE, 'position'),
    (goal(point(TARGET, (0, math.inf, 0, 0))), Code.NON_FINITE, 'orientation'),
    (goal(point(TARGET, vel=(0, 0, -math.inf, 0, 0, 0))), Code.NON_FINITE, 'velocity'),
    (goal(point(TARGET, (0, 0, 0, 0))), Code.INVALID_QUATERNION, 'zero quaternion'),
    (goal(point(TARGET, (0, 1.01, 0, 0))), Code.INVALID_QUATERNION, 'norm 1.01'),
    (goal(point(TARGET, t=1.0), point(HOME, t=1.0)), Code.NON_INCREASING_TIMES, 'point 1'),
    (goal(point(TARGET, t=1.0), point(HOME, t=0.0)), Code.NON_INCREASING_TIMES, 'point 1'),
    (goal(point(TARGET, t=-1.0)), Code.NON_INCREASING_TIMES, 'point 0'),
    (goal(point(TARGET, vel=(0.1, 0, 0, 0, 0, 0))), Code.UNSUPPORTED_WAYPOINT_MOTION,
     'point 0'),
    (goal(point((0.6, 0.0, 1.6))), Code.OUT_OF_REACH_HEIGHT, 'z = 1.600 m'),
    (goal(point((0.6, 0.0, 0.01))), Code.OUT_OF_REACH_HEIGHT, 'z = 0.010 m'),
    (goal(point((6.0, 8.1, 0.95))), Code.OUT_OF_REACH_HORIZONTAL,
     'point 0: 10.080 m from the base at (0.000, 0.000) m'),
    (goal(point((0.6, 0.0, 0.95)), point((-10.5, 0.0, 0.95))), Code.OUT_OF_REACH_HORIZONTAL,
     'point 1: 10.500 m'),
    (goal(point((1.6, 0.0, 0.95), t=1.0)), Code.INFEASIBLE_TIMING, '1 s given'),
    (goal(point(TARGET, t=1.0), stamp=NOW - 2 * 10**9), Code.STAMP_IN_PAST, 'lies in the past'),
    (goal(point(TARGET), stamp=NOW - 20 * 10**9), Code.STAMP_IN_PAST, 'lies in the past'),
    (goal(point(TARGET, t=1.0), point(HOME, t=5.0), stamp=NOW - 2 * 10**9),
     Code.INFEASIBLE_TIMING, 'point 0 was due'),
])
def test_rejections_have_their_code_and_reason(g, code, words, workspace):
    v = verdict_of(g, workspace)
    assert not v.accepted
    assert v.code == code, v
    assert words in v.reason, v.reason
    assert v.trajectory is None


def test_all_structural_problems_are_reported_one_line_each(workspace):
    v = verdict_of(goal(point((math.nan, 0, 1)), point(TARGET, (0, 0, 0, 0)), frame='map'),
                   workspace)
    assert [p.code for p in v.problems] == [Code.INVALID_FRAME, Code.NON_FINITE,
                                            Code.INVALID_QUATERNION]
    assert v.code == Code.INVALID_FRAME


def test_quaternion_tolerance_is_a_parameter(workspace):
    g = goal(point(TARGET, (0, 1.0005, 0, 0)))
    assert verdict_of(g, workspace).accepted
    assert verdict_of(g, workspace, quaternion_tolerance=1e-4).code == Code.INVALID_QUATERNION


@pytest.mark.parametrize('target', [
    (3.6, 0.0, 0.95),       # ahead
    (0.6, 2.0, 0.95),       # 2 m to the left: the base turns toward it
    (0.6, -2.0, 0.95),      # ... to the right
    (-1.4, 0.0, 0.95),      # 2 m behind
    (-0.9, 1.5, 0.95),      # behind to the left
])
def test_goals_anywhere_on_the_floor_are_in_reach(target, workspace):
    """The base turns and drives: only the height and the distance limit bound a goal."""
    v = verdict_of(goal(point(target)), workspace)
    assert v.accepted, v.reason
    turned = context(base=(0.0, 0.0, math.pi / 2),
                     state=ReferenceSample.at_rest((0.0, 0.6, 0.95), DOWN))
    assert verdict_of(goal(point(target)), workspace, ctx=turned).accepted


def test_the_distance_limit_is_from_the_base_and_a_parameter(workspace):
    near = replace(workspace, max_distance=2.0)
    at = [Waypoint(np.array([1.0, 2.0 - 1e-3, 0.95]), np.array(DOWN))]
    beyond = [Waypoint(np.array([1.0, 2.0 + 1e-3, 0.95]), np.array(DOWN))]
    assert check_workspace(at, (1.0, 0.0, 0.3), near) == []
    bad = check_workspace(beyond, (1.0, 0.0, 0.3), near)
    assert [p.code for p in bad] == [Code.OUT_OF_REACH_HORIZONTAL]
    assert 'within 2 m of it (workspace.max_distance)' in bad[0].reason


def test_accepted_goal_starts_now_or_at_its_future_stamp(workspace):
    v = verdict_of(goal(point(TARGET)), workspace)
    assert v.accepted and v.start_ns == NOW and not v.timed
    assert np.allclose(v.trajectory.final_sample.position, TARGET)
    later = verdict_of(goal(point(TARGET), stamp=NOW + 3 * 10**9), workspace)
    assert later.accepted and later.start_ns == NOW + 3 * 10**9


def test_a_late_timed_goal_keeps_its_absolute_times(workspace):
    # stamped 1 s ago, waypoints at 3 s and 6 s: reached 2 s and 5 s from now
    g = goal(point(TARGET, t=3.0), point(HOME, t=6.0), stamp=NOW - 10**9)
    v = verdict_of(g, workspace)
    assert v.accepted and v.timed and v.start_ns == NOW
    assert v.trajectory.waypoint_times == pytest.approx([2.0, 5.0])


def test_pass_through_waypoints_come_from_empty_velocities():
    g = goal(point(TARGET, stop=False), point(HOME, stop=False))
    wps, timed = waypoints_of(g)
    assert [w.stop for w in wps] == [False, True] and not timed


def test_digest_is_stable_and_content_sensitive():
    a = goal(point(TARGET))
    assert goal_digest(a) == goal_digest(goal(point(TARGET)))
    assert goal_digest(a) != goal_digest(goal(point(HOME)))
    assert goal_digest(a) != goal_digest(goal(point(TARGET), stamp=1))


def test_preempting_goal_plans_from_the_moving_state(workspace):
    moving = ReferenceSample(np.array(HOME), np.array(DOWN), np.array([0.2, 0, 0]),
                             np.zeros(3), np.array([0.5, 0.3, 0]), np.zeros(3))
    v = verdict_of(goal(point(HOME + [0, 0.2, 0])), workspace, ctx=context(state=moving))
    assert v.accepted
    s0 = v.trajectory.sample(0.0)
    assert np.allclose(s0.linear_velocity, moving.linear_velocity)
    assert np.allclose(s0.linear_acceleration, moving.linear_acceleration)
