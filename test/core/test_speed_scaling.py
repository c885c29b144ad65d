"""core.speed_scaling: the factor f's target, its bounded rate and acceleration, the chain
rule of a scaled sample, the acceleration preview and the stall."""
import math

import numpy as np
import pytest

from zmp_mm_control.core.sampled_trajectory import PlanSamples, SampledTrajectory
from zmp_mm_control.core.speed_scaling import (
    PlanFollower,
    SpeedScaling,
    SpeedScalingConfig,
    StabilitySignals,
    joint_limit_slack,
    scale_sample,
    scaling_target,
)
from zmp_mm_control.core.trajectory import Limits, ReferenceSample, Waypoint, plan, rest_to_rest

CFG = SpeedScalingConfig()
DT = 0.001
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def line(length=0.4, limits=Limits(0.25, 1.0, 50.0, 0.5, 2.0, 50.0)):
    start = ReferenceSample.at_rest(np.array([0.6, 0.0, 0.95]), DOWN)
    return plan(start, [Waypoint(start.position + [length, 0.0, 0.0], DOWN)], limits)


def test_scaling_target_ramps_between_its_bands():
    c = CFG
    assert scaling_target(StabilitySignals(), c) == (1.0, '')
    mid = 0.5 * (c.margin_slow + c.margin_stop)
    for margin, f in ((c.margin_slow + 0.01, 1.0), (c.margin_slow, 1.0), (mid, 0.5),
                      (c.margin_stop, 0.0), (-0.2, 0.0)):
        target, reason = scaling_target(StabilitySignals(zmp_margin=margin), c)
        assert target == pytest.approx(f, abs=1e-12), margin
        assert reason == ('zmp_margin' if f < 1 else '')
    for sign in (1, -1):
        target, reason = scaling_target(
            StabilitySignals(reach=sign * 0.5 * (c.reach_slow + c.reach_stop)), c)
        assert target == pytest.approx(0.5) and reason == 'reach'
        target, reason = scaling_target(
            StabilitySignals(bearing=sign * (c.bearing_stop + 0.1)), c)
        assert target == 0.0 and reason == 'bearing'
    # the most restrictive signal decides
    target, reason = scaling_target(StabilitySignals(
        zmp_margin=c.margin_stop + 0.75 * (c.margin_slow - c.margin_stop),
        reach=c.reach_slow + 0.5 * (c.reach_stop - c.reach_slow)), c)
    assert target == pytest.approx(0.5) and reason == 'reach'
    # a signal that is not a number stops the task
    for signals in (StabilitySignals(zmp_margin=math.nan), StabilitySignals(reach=math.nan),
                    StabilitySignals(bearing=math.nan)):
        assert scaling_target(signals, c) == (0.0, 'not_finite'), signals


def run_scaling(targets, dt=DT, cfg=CFG):
    """f and f' over a run whose ZMP margin gives the target targets[k] at tick k."""
    s = SpeedScaling(cfg)
    span = cfg.margin_slow - cfg.margin_stop
    f, fd = [s.f], [s.f_dot]
    for target in targets:
        s.step(StabilitySignals(zmp_margin=cfg.margin_stop + target * span), dt)
        f.append(s.f)
        fd.append(s.f_dot)
    return np.array(f), np.array(fd)


@pytest.mark.parametrize('low', [0.2, 0.0])
def test_a_step_of_the_target_moves_f_within_its_rate_and_acceleration(low):
    n = 3000
    targets = [low] * n + [1.0] * n
    f, fd = run_scaling(targets)
    rate = np.diff(f) / DT
    f_ddot = np.diff(fd) / DT
    eps = 1e-9
    print(f'step 1 -> {low} -> 1: f in [{f.min():.4f}, {f.max():.4f}], rate in '
          f'[{rate.min():.3f}, {rate.max():.3f}] 1/s, |f\'\'| <= {np.abs(f_ddot).max():.3f} 1/s^2')
    assert f.min() >= 0.0 and f.max() <= 1.0
    assert rate.min() >= -CFG.fall_rate - eps and rate.max() <= CFG.rise_rate + eps
    # f'' within its bound, except on the tick f lands on 0 or 1: there f' is set to 0 (f
    # stays in [0, 1]) from at most one tick's bound away, twice the bound for that tick
    clamp = (f[1:] == 0.0) | (f[1:] == 1.0)
    landed = clamp & (fd[:-1] != 0.0)
    assert landed.sum() <= 2
    assert np.abs(f_ddot[~landed]).max() <= CFG.max_f_acceleration + eps
    assert np.abs(f_ddot).max() <= 2 * CFG.max_f_acceleration + eps
    # it got there: to the low target within 1 s, back to 1 within (1 - low) / rise_rate + 0.5 s
    assert abs(f[1000] - low) < 1e-3
    back = n + int(((1 - low) / CFG.rise_rate + 0.5) / DT)
    assert f[back] > 1 - 1e-3
    # the fall took at least (1 - low) / fall_rate: the rate bound was what limited it
    reached = int(np.argmax(f <= low + 1e-3))
    assert reached * DT >= (1 - low) / CFG.fall_rate


def test_disabled_scaling_stays_at_one():
    s = SpeedScaling(SpeedScalingConfig(enabled=False))
    assert s.step(StabilitySignals(zmp_margin=-1.0), DT) == 1.0 and s.reason == ''


def test_scale_sample_is_the_chain_rule_of_the_scaled_position():
    """A run over a line whose ZMP margin swings f between 1 and 0.2: the velocity f v and
    acceleration f^2 a + f' v of each scaled sample against central differences of the
    positions the run went through."""
    traj = line()
    follower = PlanFollower(traj, CFG)
    span = CFG.margin_slow - CFG.margin_stop
    p, v, a, fs = [], [], [], []
    k = 0
    while not follower.done and k < 20000:
        target = 0.6 + 0.4 * math.cos(2 * math.pi * k * DT / 1.0)
        # the sample of plan time t at the rate f reached: position, velocity and
        # acceleration of one instant
        s = follower.trajectory.sample(follower.t)
        scaled = scale_sample(s, follower.scaling.f, follower.scaling.f_dot)
        p.append(scaled.position)
        v.append(scaled.linear_velocity)
        a.append(scaled.linear_acceleration)
        fs.append(follower.scaling.f)
        follower.step(StabilitySignals(zmp_margin=CFG.margin_stop + target * span), DT)
        k += 1
    assert follower.done, 'the run did not end'
    p, v, a, fs = map(np.array, (p, v, a, fs))
    assert fs.min() < 0.3 and fs.max() == 1.0      # f did swing
    v_fd = (p[2:] - p[:-2]) / (2 * DT)
    a_fd = (p[2:] - 2 * p[1:-1] + p[:-2]) / DT ** 2
    ev = np.linalg.norm(v_fd - v[1:-1], axis=1).max()
    ea = np.linalg.norm(a_fd - a[1:-1], axis=1)
    # the position of tick k+1 is reached with tick k's new f, changed by f' dt (|f'| <=
    # fall_rate): the central difference is off by about |f'| dt |v| / 2 in velocity; in
    # acceleration by the one-tick change of f' v (|f''| dt |v| <= 20 * 0.001 * 0.25) and of
    # f^2 a (the plan's jerk 50 m/s^3 * dt): 0.005 + 0.05 / 2 + rounding, below 0.02
    bound_v = CFG.fall_rate * DT * 0.25 + 1e-6
    print(f'chain rule: velocity err {ev:.3g} m/s (bound {bound_v:.3g}), acceleration err '
          f'{ea.max():.3g} m/s^2 (bound 0.02)')
    assert ev < bound_v
    assert ea.max() < 0.02


def fast_segment_plan(accel=3.0, rest=1.0):
    """1 s at rest, then a rest-to-rest 0.3 m along x at up to 0.6 m/s and accel [m/s^2]."""
    prof = rest_to_rest(0.3, 0.6, accel, 50.0)
    t = np.arange(0.0, rest + prof.duration + 1e-12, 0.005)
    if t[-1] < rest + prof.duration - 1e-9:
        t = np.append(t, rest + prof.duration)
    x, v, a = prof.evaluate(np.maximum(t - rest, 0.0))
    n = len(t)
    z = np.zeros(n)
    pos = np.column_stack([0.6 + x, z, z + 0.95])
    return SampledTrajectory(PlanSamples(
        t, pos, np.tile(DOWN, (n, 1)), np.column_stack([v, z, z]), np.zeros((n, 3)),
        np.column_stack([a, z, z]), np.zeros((n, 3))))


def test_the_acceleration_preview_lowers_f_ahead_of_a_fast_segment():
    traj = fast_segment_plan()
    peak = np.abs(traj.samples.linear_accelerations[:, 0]).max()
    assert peak == pytest.approx(3.0, abs=1e-9)
    follower = PlanFollower(traj, CFG)
    ts, fs, acc, reasons = [], [], [], []
    while not follower.done:
        ts.append(follower.t)
        fs.append(follower.scaling.f)
        acc.append(abs(follower.trajectory.sample(follower.t).linear_acceleration[0]))
        follower.step(StabilitySignals(), DT)
        reasons.append(follower.scaling.reason)
    ts, fs, acc = map(np.array, (ts, fs, acc))
    scaled = fs ** 2 * acc
    margin = 0.01          # f approaches its cap with time constant 0.05 s: within 1 %
    fast = acc > CFG.acceleration_limit
    print(f'preview: f at the fast segment {fs[fast].min():.4f} .. {fs[fast].max():.4f} '
          f'(cap {math.sqrt(CFG.acceleration_limit / peak):.4f}), f^2 |a| <= {scaled.max():.4f} '
          f'm/s^2 (limit {CFG.acceleration_limit})')
    assert fast.any()
    assert scaled.max() <= CFG.acceleration_limit * (1 + margin)
    # lowered ahead: before the segment (plan time < 1 s, the plan at rest) f is already down
    before = ts < 1.0
    assert fs[before].min() <= math.sqrt(CFG.acceleration_limit / peak) * (1 + margin)
    assert 'acceleration' in reasons
    # and f is 1 while the fast segment is more than the preview ahead
    assert np.all(fs[ts < 1.0 - CFG.preview - 0.05] == 1.0)


def test_stall_after_stall_timeout():
    """Stalled once the plan advanced less than stall_level x stall_timeout over the last
    stall_timeout (to a tick); a free plan is not."""
    cfg = SpeedScalingConfig(stall_timeout=1.0)
    s = SpeedScaling(cfg)
    blocked = StabilitySignals(zmp_margin=cfg.margin_stop - 0.01)
    fs, stalled = [], []
    for _ in range(5000):
        fs.append(s.step(blocked, DT))
        stalled.append(s.stalled)
    k = stalled.index(True)
    window = int(round(cfg.stall_timeout / DT))
    progress = np.convolve(np.array(fs) * DT, np.ones(window), 'valid')   # each window's
    # the first tick whose last stall_timeout advanced less than stall_level x stall_timeout
    first = int(np.argmax(progress < cfg.stall_level * cfg.stall_timeout)) + window - 1
    assert abs(k - first) <= 1, (k, first)
    assert s.recent_progress < cfg.stall_level * cfg.stall_timeout
    for _ in range(int(round(1.5 * cfg.stall_timeout / DT))):   # let go: the window refills
        s.step(StabilitySignals(), DT)
    assert not s.stalled and s.f > cfg.stall_level


def test_a_crawl_stalls_too():
    """f that keeps rising above stall_level and falling back (the speed scaling held by a
    joint at its stop) advances the plan by less than stall_level on average: stalled."""
    cfg = SpeedScalingConfig(stall_timeout=1.0)
    span = cfg.margin_slow - cfg.margin_stop

    def run(period, free, level, ticks=6000):
        s, fs, first = SpeedScaling(cfg), [], None
        for k in range(ticks):
            blocked = k % period >= free
            margin = cfg.margin_stop - 0.01 if blocked else cfg.margin_stop + level * span
            fs.append(s.step(StabilitySignals(zmp_margin=margin), DT))
            if first is None and s.stalled:
                first = k
        return np.array(fs), first

    # let go 0.15 s of every 0.45 s (measured: f up to 0.075, mean 0.027): a crawl
    fs, first = run(450, 150, 0.2)
    assert first is not None
    last = fs[first + 1 - int(round(cfg.stall_timeout / DT)):first + 1]
    assert last.max() > cfg.stall_level          # never below stall_level all along
    assert last.mean() < cfg.stall_level
    # let go 0.3 s of every 0.6 s (f up to 0.15, mean 0.065): slow, not a stall
    fs, first = run(600, 300, 0.5)
    assert first is None and fs[2000:].mean() > cfg.stall_level


@pytest.mark.parametrize('field, value', [('fall_rate', 0.0), ('preview', -1.0),
                                          ('stall_timeout', math.inf), ('enabled', 1)])
def test_config_is_validated_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SpeedScalingConfig(**{field: value}).validate()
    with pytest.raises(ValueError, match='margin_stop'):
        SpeedScalingConfig(margin_stop=0.2).validate()


def test_joint_limit_slack_is_the_distance_ahead_less_the_stopping_distance():
    lower, upper = np.array([-2.0, -2.6, -3.0]), np.array([2.0, 2.6, 3.0])
    # moving up 1 rad/s 0.5 rad below the limit; moving down; at rest nearer the lower limit
    q, qd = np.array([1.5, 0.0, -2.7]), np.array([1.0, -2.0, 0.0])
    a = 5.0
    expected = min(0.5 - 1.0 / (2 * a), 2.6 - 4.0 / (2 * a), 0.3)
    assert joint_limit_slack(q, qd, lower, upper, a) == pytest.approx(expected, abs=1e-12)
    assert expected == pytest.approx(0.3)
    # beyond its stopping distance: negative
    assert joint_limit_slack([1.9], [2.0], [-2.0], [2.0], a) == pytest.approx(0.1 - 0.4)


def test_the_joint_limit_slack_slows_and_stops_the_task():
    c = CFG
    mid = 0.5 * (c.joint_limit_slow + c.joint_limit_stop)
    for slack, f in ((c.joint_limit_slow + 0.01, 1.0), (mid, 0.5), (c.joint_limit_stop, 0.0),
                     (-0.1, 0.0)):
        target, reason = scaling_target(StabilitySignals(joint_limit=slack), c)
        assert target == pytest.approx(f, abs=1e-12), slack
        assert reason == ('joint_limit' if f < 1 else '')
    assert scaling_target(StabilitySignals(joint_limit=math.nan), c) == (0.0, 'not_finite')
    with pytest.raises(ValueError, match='joint_limit_stop'):
        SpeedScalingConfig(joint_limit_stop=0.3, joint_limit_slow=0.2).validate()
