"""Property tests of the jerk-limited trajectory planner (core.trajectory)."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from zmp_mm_control.core import trajectory as tr
from zmp_mm_control.core.trajectory import (
    InfeasibleTiming,
    Limits,
    ReferenceSample,
    Waypoint,
    plan,
    quat_from_rotvec,
    quat_multiply,
    rotate,
)

DT = 1e-3           # [s] sampling step of the checks
SLACK = 1e-6        # relative, floating point only
DOWN = np.array([0.0, 1.0, 0.0, 0.0])

coord = st.floats(-1.0, 1.0, allow_nan=False)
angle = st.floats(-1.2, 1.2, allow_nan=False)


@st.composite
def limits(draw):
    return Limits(linear_velocity=draw(st.floats(0.05, 0.5)),
                  linear_acceleration=draw(st.floats(0.2, 3.0)),
                  linear_jerk=draw(st.floats(5.0, 200.0)),
                  angular_velocity=draw(st.floats(0.2, 1.5)),
                  angular_acceleration=draw(st.floats(0.5, 5.0)),
                  angular_jerk=draw(st.floats(5.0, 200.0)))


@st.composite
def waypoint_sets(draw, timed=False):
    n = draw(st.integers(1, 4))
    out = []
    q = DOWN
    t = 0.0
    for i in range(n):
        p = np.array([draw(coord), draw(coord), draw(coord)]) * 0.5
        if draw(st.booleans()):
            q = quat_multiply(quat_from_rotvec([draw(angle), draw(angle) * 0.5, draw(angle)]),
                              DOWN)
        stop = draw(st.booleans()) or i == n - 1
        tfs = None
        if timed:
            t += draw(st.floats(0.5, 4.0))
            tfs = t
        out.append(Waypoint(p, q, stop, tfs))
    return out


def dense(traj, extra=0.05):
    ts = np.arange(0.0, traj.duration + extra, DT)
    return ts, traj.sample_many(ts)


def check_limits(s, lim: Limits, label=''):
    """Norms within the limits at every sample; acceleration jumps within jerk * dt."""
    k = 1 + SLACK
    v = np.linalg.norm(s['linear_velocity'], axis=1).max()
    a = np.linalg.norm(s['linear_acceleration'], axis=1).max()
    w = np.linalg.norm(s['angular_velocity'], axis=1).max()
    al = np.linalg.norm(s['angular_acceleration'], axis=1).max()
    jl = np.linalg.norm(np.diff(s['linear_acceleration'], axis=0), axis=1).max(initial=0) / DT
    ja = np.linalg.norm(np.diff(s['angular_acceleration'], axis=0), axis=1).max(initial=0) / DT
    assert v <= lim.linear_velocity * k, (label, v)
    assert a <= lim.linear_acceleration * k, (label, a)
    assert jl <= lim.linear_jerk * k, (label, jl)
    assert w <= lim.angular_velocity * k, (label, w)
    assert al <= lim.angular_acceleration * k, (label, al)
    # the angular acceleration of a sum of rotations about different axes has a cross term
    # whose jerk is not piecewise constant; the planner checks it on a 0.5 ms grid
    assert ja <= lim.angular_jerk * (1 + 1e-3), (label, ja)
    return dict(v=v / lim.linear_velocity, a=a / lim.linear_acceleration,
                j=jl / lim.linear_jerk, w=w / lim.angular_velocity,
                al=al / lim.angular_acceleration, ja=ja / lim.angular_jerk)


def check_integrals(ts, s, lim: Limits, n_breakpoints: int):
    """position = integral of velocity, velocity = integral of acceleration (trapezoid rule:
    exact for the piecewise-linear acceleration but for the steps holding a breakpoint, each
    off by at most |jerk jump| dt^2 / 8 <= j_max dt^2 / 4; for the position the error is
    bounded by T dt^2 / 12 max|jerk|)."""
    T = ts[-1]
    p, v, a = s['position'], s['linear_velocity'], s['linear_acceleration']
    pi = p[0] + np.concatenate([np.zeros((1, 3)),
                                np.cumsum((v[1:] + v[:-1]) / 2 * DT, axis=0)])
    vi = v[0] + np.concatenate([np.zeros((1, 3)),
                                np.cumsum((a[1:] + a[:-1]) / 2 * DT, axis=0)])
    ep = np.abs(pi - p).max()
    ev = np.abs(vi - v).max()
    assert ep <= T * DT**2 / 12 * lim.linear_jerk * 2 + 1e-9, ep
    assert ev <= 1e-12 + (n_breakpoints + 1) * lim.linear_jerk * DT**2 / 4, ev
    # orientation: q(t + dt) = exp(w dt) q(t) to first order, w the mid-step angular velocity
    q, w = s['quaternion'], s['angular_velocity']
    wm = (w[1:] + w[:-1]) / 2
    qpred = quat_multiply(quat_from_rotvec(wm * DT), q[:-1])
    dots = np.abs(np.sum(qpred * q[1:], axis=1))
    eq = float(np.max(2 * np.arccos(np.clip(dots, -1, 1))))
    assert eq <= 1e-6, eq
    # angular acceleration = d/dt angular velocity
    alm = (s['angular_acceleration'][1:] + s['angular_acceleration'][:-1]) / 2
    ew = np.abs(np.diff(w, axis=0) / DT - alm).max()
    assert ew <= lim.angular_jerk * DT + 1e-9, ew
    return ep, ev, eq


def check_waypoints(traj, waypoints, lim: Limits):
    for k, wp in enumerate(waypoints):
        s = traj.sample(traj.waypoint_times[k])
        if wp.stop or wp.time_from_start is not None:
            assert np.allclose(s.position, wp.position, atol=1e-9), (k, s.position)
            assert abs(abs(float(s.quaternion @ wp.quaternion)) - 1) < 1e-9
            assert np.allclose(s.linear_velocity, 0, atol=1e-9)
            assert np.allclose(s.linear_acceleration, 0, atol=1e-9)
        else:
            # passed by within the reported corner deviation (a few mm at these limits)
            dev = np.linalg.norm(s.position - wp.position)
            assert dev <= traj.waypoint_deviation[k] + 1e-9
            # the blend lasts at most one acceleration phase, v/a + a/j
            v, a, j = lim.linear_velocity, lim.linear_acceleration, lim.linear_jerk
            assert dev <= v * (v / a + a / j) + 1e-9
    end = traj.sample(traj.duration + 1.0)
    assert np.allclose(end.position, waypoints[-1].position, atol=1e-12)
    assert not np.any(end.linear_velocity) and not np.any(end.linear_acceleration)
    assert not np.any(end.angular_velocity) and not np.any(end.angular_acceleration)


START = ReferenceSample.at_rest([0.0, 0.0, 0.0], DOWN)
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(lim=limits(), wps=waypoint_sets())
def test_untimed_plans_keep_limits_integrate_and_hit_waypoints(lim, wps):
    traj = plan(START, wps, lim)
    ts, s = dense(traj)
    check_limits(s, lim)
    check_integrals(ts, s, lim, len(traj.breakpoints()))
    check_waypoints(traj, wps, lim)


@SETTINGS
@given(lim=limits(), wps=waypoint_sets(timed=True))
def test_timed_plans_are_honoured_or_refused(lim, wps):
    try:
        traj = plan(START, wps, lim)
    except InfeasibleTiming as exc:
        # refused only if the segment is really too short for the limits
        prev = wps[exc.segment - 1] if exc.segment else None
        p0 = prev.position if prev else START.position
        length = np.linalg.norm(wps[exc.segment].position - p0)
        assert exc.needed > exc.given
        assert exc.needed >= tr.minimum_duration(length, lim.linear_velocity,
                                                 lim.linear_acceleration,
                                                 lim.linear_jerk) - 1e-9
        return
    for k, wp in enumerate(wps):
        assert traj.waypoint_times[k] == pytest.approx(wp.time_from_start, abs=1e-12)
    assert traj.duration == pytest.approx(wps[-1].time_from_start, abs=1e-9)
    ts, s = dense(traj)
    check_limits(s, lim)
    check_integrals(ts, s, lim, len(traj.breakpoints()))
    check_waypoints(traj, wps, lim)


@SETTINGS
@given(lim=limits(), first=waypoint_sets(), second=waypoint_sets(),
       frac=st.floats(0.02, 0.98))
def test_scalar_sample_equals_the_vectorised_one(lim, first, second, frac):
    """sample(t) (Python floats, the 1 kHz path) is sample_many([t]) (numpy) at every time,
    before the start, across every breakpoint and after the end; also on a preempted plan,
    whose braking components start it moving and rotating."""
    a = plan(START, first, lim)
    b = plan(a.sample(a.duration * frac), second, lim)
    for traj in (a, b):
        ts = np.concatenate([[-0.1], np.linspace(0.0, traj.duration + 0.1, 97),
                             traj.breakpoints(), traj.breakpoints() + 1e-7])
        many = traj.sample_many(ts)
        for k, t in enumerate(ts):
            one = traj.sample(t)
            for name, value in many.items():
                assert np.allclose(getattr(one, name), value[k], rtol=0, atol=1e-12), \
                    (name, t, getattr(one, name), value[k])


@SETTINGS
@given(lim=limits(), first=waypoint_sets(), second=waypoint_sets(),
       frac=st.floats(0.02, 0.98))
def test_preemption_is_continuous_and_keeps_limits(lim, first, second, frac):
    check_preemption(lim, first, second, frac)


def check_preemption(lim, first, second, frac):
    """Plan `first`, preempt it at `frac` of its duration by `second`: continuous at the
    switch, within the limits, the new plan's waypoints exact."""
    a = plan(START, first, lim)
    t_switch = a.duration * frac
    state = a.sample(t_switch)
    b = plan(state, second, lim)
    s0 = b.sample(0.0)
    for name in ('position', 'linear_velocity', 'linear_acceleration', 'angular_velocity',
                 'angular_acceleration'):
        assert np.allclose(getattr(s0, name), getattr(state, name), atol=1e-12), name
    assert abs(abs(float(s0.quaternion @ state.quaternion)) - 1) < 1e-12
    # the old plan up to the switch, then the new one: no jump larger than the limits allow
    ts_a = np.arange(max(t_switch - 0.2, 0.0), t_switch, DT)
    ts_b = np.arange(0.0, b.duration + 0.05, DT)
    sa, sb = a.sample_many(ts_a), b.sample_many(ts_b)
    joined = {k: np.concatenate([sa[k], sb[k]]) for k in sa}
    # |v| may exceed v_max only while a still-accelerating state is braked: at most
    # a0^2 / (2 j_share), bounded here by a_max^2 / j_max (the orthogonal split halves j)
    lim_v = Limits(lim.linear_velocity + lim.linear_acceleration**2 / lim.linear_jerk,
                   lim.linear_acceleration, lim.linear_jerk,
                   lim.angular_velocity + lim.angular_acceleration**2 / lim.angular_jerk,
                   lim.angular_acceleration, lim.angular_jerk)
    check_limits(joined, lim_v)
    check_integrals(ts_b, sb, lim, len(b.breakpoints()))
    check_waypoints(b, second, lim)
    return b


# hypothesis' falsifying example: the first plan only rotates; preempted while rotating (at
# 0.5: cruising, |w| = 0.68 rad/s, no acceleration), the braking takes 1.47 s while the new
# segment (0.25 m, a little rotation) took 1.22 s and was started at once, so it "arrived"
# while the braking was still rotating the end-effector (1.2e-5 off in |q . q_wp|)
ROT_LIM = Limits(linear_velocity=0.5, linear_acceleration=1.0, linear_jerk=5.0,
                 angular_velocity=1.0, angular_acceleration=0.5, angular_jerk=5.0)
ROT_Q = np.array([0.0, 0.87758256, 0.47942554, 0.0])


@pytest.mark.parametrize('frac', [0.5, 0.54, 0.58, 0.3])
def test_preemption_while_rotating_ends_on_the_waypoint(frac):
    first = [Waypoint(np.array([0.0, 0.0, 0.0]), ROT_Q, True)]
    second = [Waypoint(np.array([0.0, 0.0, 0.25]), ROT_Q, True)]
    b = check_preemption(ROT_LIM, first, second, frac)
    # the waypoint is reached once the braking has ended too, and the plan ends there
    assert b.waypoint_times[0] >= max(c.end for c in b.components)
    assert b.waypoint_times[0] == b.duration


def test_preemption_while_moving_ends_on_a_rotation_only_waypoint():
    # the linear counterpart: braking 0.5 m/s takes 0.7 s, a small pure rotation 0.23 s; the
    # segment started at once reported arriving 7 cm short and still moving at 0.37 m/s
    lim = Limits(0.5, 1.0, 5.0, 1.5, 5.0, 200.0)
    a = plan(START, [Waypoint(np.array([2.0, 0.0, 0.0]), DOWN)], lim)
    state = a.sample(a.duration / 2)
    assert np.allclose(state.position, [1.0, 0.0, 0.0]) and state.is_at_rest(0.5 + 1e-9)
    stop_at = np.array([1.175, 0.0, 0.0])   # braked symmetrically: 0.5 m/s * 0.7 s / 2 ahead
    q = quat_multiply(quat_from_rotvec([0.05, 0.0, 0.0]), DOWN)
    b = check_preemption(lim, [Waypoint(np.array([2.0, 0.0, 0.0]), DOWN)],
                         [Waypoint(stop_at, q)], 0.5)
    assert b.waypoint_times[0] == pytest.approx(0.7, abs=1e-12)


@SETTINGS
@given(lim=limits(), first=waypoint_sets(), second=waypoint_sets(),
       frac=st.floats(0.02, 0.98), lower=st.floats(0.2, 1.0))
def test_preemption_with_lowered_limits_ramps_down_then_keeps_them(lim, first, second, frac,
                                                                    lower):
    """Limits lowered below the preempted motion: the braking first ramps the acceleration
    down at the new jerk limit (|a| may exceed the new a_max only then, shrinking at j_max),
    then everything keeps the new limits; the new plan is still exact at its waypoints."""
    _check_lowered_preemption(lim, first, second, frac, lower)


def _wp(position, quaternion, stop=False):
    return Waypoint(np.array(position, float), np.array(quaternion, float), stop=stop)


_TURNED = (0.0, 0.96891242, 0.24740396, 0.0)
_HALF = (-0.47942554, 0.87758256, 0.0, 0.0)
# Found by Hypothesis in a CI run on 2026-12-25 (code unchanged since f54ca2f): braking an
# orientation in motion to lowered limits, the angular acceleration leaves the bound of a
# ramp-down at the new jerk limit (0.81 rad/s^2 from a limit of 0.25 at 1.25 rad/s^3) and its
# jerk reaches 1.7208 of 1.71875 rad/s^3. Open: core/trajectory.py's braking profile.
_FOUND = [
    (Limits(0.375, 2.0, 5.0, 0.75, 4.0, 5.0),
     [_wp((0, 0, 0), (0.0, 0.84777686, 0.47436222, -0.23718111)), _wp((0.5, 0, 0), _TURNED),
      _wp((-0.375, 0, -0.25), _TURNED), _wp((0.125, 0, 0.25), _TURNED, stop=True)],
     0.2265625, 0.34375),
    (Limits(0.375, 1.0, 5.0, 1.0, 1.0, 5.0),
     [_wp((0, 0, 0.5), (-0.47436222, 0.84777686, 0.0, -0.23718111)), _wp((0, 0.5, 0), _HALF),
      _wp((0, 0, -0.5), _HALF), _wp((0, 0, 0), _HALF, stop=True)],
     0.25, 0.25),
]


@pytest.mark.xfail(strict=True, reason='open: the braking of an orientation in motion to '
                   'lowered limits overshoots their ramp-down (found by Hypothesis, see _FOUND)')
@pytest.mark.parametrize('case', range(len(_FOUND)))
def test_preemption_with_lowered_limits_found_cases(case):
    lim, first, frac, lower = _FOUND[case]
    _check_lowered_preemption(lim, first, [_wp((0, 0, 0), (0, 1, 0, 0), stop=True)], frac,
                              lower)


def _check_lowered_preemption(lim, first, second, frac, lower):
    a = plan(START, first, lim)
    state = a.sample(a.duration * frac)
    low = Limits(*(lower * getattr(lim, f) for f in (
        'linear_velocity', 'linear_acceleration', 'linear_jerk', 'angular_velocity',
        'angular_acceleration', 'angular_jerk')))
    b = plan(state, second, low)
    s0 = b.sample(0.0)
    for name in ('position', 'linear_velocity', 'linear_acceleration', 'angular_velocity',
                 'angular_acceleration'):
        assert np.allclose(getattr(s0, name), getattr(state, name), atol=1e-12), name
    ts, s = dense(b)
    k = 1 + SLACK
    for kind, amax, jmax in (('linear', low.linear_acceleration, low.linear_jerk),
                             ('angular', low.angular_acceleration, low.angular_jerk)):
        a0 = np.linalg.norm(getattr(state, kind + '_acceleration'))
        an = np.linalg.norm(s[kind + '_acceleration'], axis=1)
        # above the new limit only while ramping down from |a0| at the jerk limit
        assert np.all(an <= np.maximum(amax, a0 - jmax * ts) * k), kind
        # the velocity: what the old limits allowed plus the overshoot of braking |a0|
        v0 = np.linalg.norm(getattr(state, kind + '_velocity'))
        vmax = getattr(low, kind + '_velocity')
        vn = np.linalg.norm(s[kind + '_velocity'], axis=1)
        assert np.all(vn <= max(vmax + amax**2 / jmax, v0 + a0**2 / jmax) * k), kind
    jl = np.linalg.norm(np.diff(s['linear_acceleration'], axis=0), axis=1).max(initial=0) / DT
    ja = np.linalg.norm(np.diff(s['angular_acceleration'], axis=0), axis=1).max(initial=0) / DT
    assert jl <= low.linear_jerk * k, jl
    assert ja <= low.angular_jerk * (1 + 1e-3), ja
    check_integrals(ts, s, low, len(b.breakpoints()))
    check_waypoints(b, second, low)


def test_paper_like_segment_reaches_the_limits_exactly():
    lim = Limits(0.1, 1.0, 50.0, 0.3, 1.0, 50.0)
    traj = plan(START, [Waypoint(np.array([0.8, 0.0, 0.0]), DOWN)], lim)
    ts, s = dense(traj)
    figures = check_limits(s, lim)
    assert figures['v'] == pytest.approx(1.0, abs=1e-9)
    assert figures['a'] == pytest.approx(1.0, abs=1e-9)
    # 0.8 m at 0.1 m/s plus one acceleration phase (v/a + a/j)
    assert traj.duration == pytest.approx(8.0 + 0.1 + 0.02, abs=1e-12)


def test_timed_segment_too_short_is_refused_with_numbers():
    lim = Limits(0.1, 1.0, 50.0, 0.3, 1.0, 50.0)
    with pytest.raises(InfeasibleTiming) as err:
        plan(START, [Waypoint(np.array([0.5, 0, 0]), DOWN, True, 2.0)], lim)
    assert err.value.given == 2.0
    assert err.value.needed == pytest.approx(5.12, abs=1e-9)


def test_blend_cuts_the_corner_but_saves_time():
    lim = Limits(0.1, 1.0, 50.0, 0.3, 1.0, 50.0)
    corner = np.array([0.5, 0.0, 0.0])
    for turn, blends in ((math.radians(45), True), (math.radians(90), False)):
        end = corner + 0.5 * np.array([math.cos(turn), math.sin(turn), 0.0])
        stopping = plan(START, [Waypoint(corner, DOWN, True), Waypoint(end, DOWN, True)], lim)
        blended = plan(START, [Waypoint(corner, DOWN, False), Waypoint(end, DOWN, True)], lim)
        ts, s = dense(blended)
        check_limits(s, lim)
        if blends:
            # a whole acceleration phase (v/a + a/j = 0.12 s) is saved, the corner cut by mm
            assert blended.duration == pytest.approx(stopping.duration - 0.12, abs=1e-9)
            assert 0 < blended.waypoint_deviation[0] < 0.01
        else:
            # at 90 degrees two overlapping acceleration phases would add up to sqrt(2) a_max:
            # the planner stops at the corner instead
            assert blended.duration == pytest.approx(stopping.duration, abs=1e-12)


def test_stop_from_reaches_rest_within_limits():
    for v0, a0 in ((0.1, 0.0), (0.1, 0.9), (0.05, -1.0), (-0.2, 0.5), (0.0, 1.0)):
        prof = tr.stop_from(v0, a0, 1.0, 50.0)
        x, v, a = prof.evaluate(np.array([prof.duration]))
        assert abs(v[0]) < 1e-12 and abs(a[0]) < 1e-12, (v0, a0)
        assert np.all(np.abs(prof.a) <= 1.0 + 1e-12)
        assert np.all(np.abs(prof.j) <= 50.0)


def test_rotation_helpers_agree():
    rng = np.random.default_rng(1)
    for _ in range(20):
        r = rng.normal(size=3)
        q = quat_from_rotvec(r)
        assert np.allclose(tr.rotvec_from_quat(q) if np.linalg.norm(r) < math.pi else r, r)
        v = rng.normal(size=3)
        # rotating by q equals Rodrigues' formula
        th = np.linalg.norm(r)
        k = r / th
        rod = v * math.cos(th) + np.cross(k, v) * math.sin(th) + k * (k @ v) * (1 - math.cos(th))
        assert np.allclose(rotate(q, v), rod)
