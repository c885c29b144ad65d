"""core.plan_executor: a plan waits for its start stamp, executes, is done at its end; an
abort holds at rest where the tool was; a second plan preempts at its own stamp; a plan from
rest waits until the robot has settled (or at most settle_timeout)."""
import numpy as np
import pytest

from zmp_mm_control.core.plan_executor import (
    ABORTED,
    DONE,
    EXECUTING,
    IDLE,
    SETTLING,
    WAITING,
    PlanExecutor,
    settle_error,
)
from zmp_mm_control.core.sampled_trajectory import SampledTrajectory, sample_plan
from zmp_mm_control.core.speed_scaling import SpeedScalingConfig, StabilitySignals
from zmp_mm_control.core.trajectory import Limits, ReferenceSample, Waypoint, plan

DT = 0.001
DT_NS = 1_000_000
DOWN = np.array([0.0, 1.0, 0.0, 0.0])
LIMITS = Limits(0.25, 1.0, 50.0, 0.5, 2.0, 50.0)
FREE = StabilitySignals()
# the tests of timing and preemption: no wait for the robot to settle (tested at the end)
NO_SETTLE = SpeedScalingConfig(settle_timeout=0.0)


def line(start=(0.6, 0.0, 0.95), offset=(0.2, 0.0, 0.0)):
    s = ReferenceSample.at_rest(np.array(start, float), DOWN)
    return SampledTrajectory(sample_plan(plan(s, [Waypoint(s.position + offset, DOWN)],
                                              LIMITS)))


def test_idle_gives_no_reference():
    ex = PlanExecutor(NO_SETTLE)
    assert ex.reference(0, FREE, DT) is None
    p = ex.progress()
    assert (p.state, p.start_ns, p.plan_time, p.duration, p.speed_scaling, p.scaling_reason,
            p.time_lost, p.reason) == (IDLE, None, 0.0, 0.0, 1.0, '', 0.0, '')


def test_waiting_then_executing_at_the_stamp_then_done():
    traj = line()
    ex = PlanExecutor(NO_SETTLE)
    start = 5 * 10**9
    ex.receive(traj, start)
    t = 5 * 10**9 - 10 * DT_NS
    while t < start:
        assert ex.reference(t, FREE, DT) is None and not ex.started
        assert ex.progress().state == WAITING
        t += DT_NS
    first = ex.reference(t, FREE, DT)       # the first tick at or after the stamp
    assert ex.started and ex.progress().state == EXECUTING
    assert ex.progress().start_ns == start
    assert np.allclose(first.position, traj.sample(0.0).position, atol=1e-12)
    samples, k = [first], 0
    while ex.progress().state == EXECUTING and k < 10000:
        t += DT_NS
        samples.append(ex.reference(t, FREE, DT))
        assert not ex.started
        # sample_time: the plan time the returned reference was sampled at (/reference's
        # time_from_start), one tick behind the plan time reached
        p = ex.progress()
        assert np.allclose(samples[-1].position, traj.sample(p.sample_time).position,
                           atol=1e-12)
        assert p.plan_time == pytest.approx(min(p.sample_time + DT, traj.duration), abs=1e-12)
        k += 1
    p = ex.progress()
    assert p.state == DONE
    # at f = 1 plan time advances dt a tick: done after duration / dt ticks (to a tick)
    assert len(samples) == pytest.approx(traj.duration / DT, abs=1.5)
    assert p.plan_time == pytest.approx(traj.duration, abs=1e-12)
    assert p.duration == pytest.approx(traj.duration, abs=1e-12)
    assert p.speed_scaling == 1.0 and p.scaling_reason == '' and p.time_lost == 0.0
    # each tick's reference is the plan at the plan time reached
    for i in (0, 100, 400, len(samples) // 2):
        assert np.allclose(samples[i].position, traj.sample(i * DT).position, atol=1e-9), i
    # done: the final pose at rest, tick after tick
    for _ in range(3):
        t += DT_NS
        end = ex.reference(t, FREE, DT)
        assert np.allclose(end.position, traj.final_sample.position, atol=1e-12)
        assert not end.linear_velocity.any() and not end.linear_acceleration.any()
    assert ex.progress().state == DONE


def test_abort_holds_at_rest_where_the_tool_was():
    traj = line()
    ex = PlanExecutor(NO_SETTLE)
    ex.receive(traj, 0)
    for k in range(400):
        ref = ex.reference(k * DT_NS, FREE, DT)
    assert np.linalg.norm(ref.linear_velocity) > 0.1      # moving
    reached = ex.progress().plan_time
    ex.abort('the plant reports tipped: test')
    p = ex.progress()
    assert p.state == ABORTED and p.reason == 'the plant reports tipped: test'
    for k in range(400, 405):
        held = ex.reference(k * DT_NS, FREE, DT)
        assert np.allclose(held.position, traj.sample(reached).position, atol=1e-12)
        assert held.is_at_rest()
    assert ex.progress().plan_time == reached           # it no longer advances
    # a plan received after the abort waits for its stamp and runs
    ex.receive(line(start=held.position), 1000 * DT_NS)
    assert ex.progress().state == WAITING
    # until it starts, the aborted plan is not resumed: the tool stays where it was held
    for k in range(405, 1000):
        held = ex.reference(k * DT_NS, FREE, DT)
        assert held.is_at_rest(), k
        assert np.allclose(held.position, traj.sample(reached).position, atol=1e-12)
    ex.reference(1000 * DT_NS, FREE, DT)
    assert ex.started and ex.progress().state == EXECUTING and ex.progress().reason == ''


def test_abort_discards_a_waiting_plan():
    ex = PlanExecutor(NO_SETTLE)
    ex.receive(line(), 10**9)
    ex.abort('stale inputs: zmp')
    assert ex.progress().state == ABORTED
    assert ex.reference(2 * 10**9, FREE, DT) is None     # nothing ever executed: no hold
    assert ex.progress().state == ABORTED


def test_a_second_plan_preempts_at_its_stamp():
    first, second = line(), line(offset=(0.0, 0.2, 0.1))
    ex = PlanExecutor(NO_SETTLE)
    ex.receive(first, 0)
    for k in range(300):
        ex.reference(k * DT_NS, FREE, DT)
    ex.receive(second, 500 * DT_NS)
    for k in range(300, 500):
        ref = ex.reference(k * DT_NS, FREE, DT)
        p = ex.progress()
        assert p.state == EXECUTING and p.start_ns == 0    # the first goes on until then
    assert np.allclose(ref.position, first.sample(499 * DT).position, atol=1e-9)
    ref = ex.reference(500 * DT_NS, FREE, DT)
    assert ex.started
    p = ex.progress()
    assert p.state == EXECUTING and p.start_ns == 500 * DT_NS and p.plan_time == \
        pytest.approx(DT, abs=1e-12)
    assert p.duration == pytest.approx(second.duration)
    assert p.sample_time == 0.0         # the reference returned: plan time 0 of the second
    assert np.allclose(ref.position, second.sample(0.0).position, atol=1e-12)


def test_progress_reports_the_scaling_and_a_stall_aborts():
    cfg = SpeedScalingConfig(stall_timeout=0.5, settle_timeout=0.0)
    ex = PlanExecutor(cfg)
    ex.receive(line(), 0)
    span = cfg.margin_slow - cfg.margin_stop
    half = StabilitySignals(zmp_margin=cfg.margin_stop + 0.5 * span)
    for k in range(1000):
        ex.reference(k * DT_NS, half, DT)
    p = ex.progress()
    assert p.state == EXECUTING
    assert p.speed_scaling == pytest.approx(0.5, abs=1e-3) and p.scaling_reason == 'zmp_margin'
    # time lost = sim time - plan time; f fell to 0.5 at <= fall_rate (0.25 s, at most
    # 0.0625 s lost) and then lost 0.5 s a second: between 0.375 and 0.4375 s (+ the approach)
    assert p.time_lost == pytest.approx(1.0 - p.plan_time, abs=1e-9)
    assert 0.375 < p.time_lost < 0.4375 + 0.01
    blocked = StabilitySignals(zmp_margin=0.0)
    k = 1000
    while ex.progress().state == EXECUTING and k < 5000:
        ex.reference(k * DT_NS, blocked, DT)
        k += 1
    p = ex.progress()
    assert p.state == ABORTED and p.reason.startswith('stalled'), p
    assert 'zmp_margin' in p.reason
    # f fell below stall_level within 0.5 s (fall_rate 2/s), then stall_timeout passed
    assert 0.5 <= (k - 1000) * DT <= 0.5 + 0.5 + 0.1


def test_a_late_preempting_plan_joins_at_the_plan_time_of_now():
    """The generator plans while sim time goes on: a preempting plan stamped 11 ms ago starts
    where it is at plan time 11 ms (it continues the plan it replaces from its stamp), not at
    its start (2.75 mm behind at 0.25 m/s: a step of the reference). A late plan from rest
    starts at its beginning: the held pose, at rest (a late start, no step)."""
    first = line(offset=(0.4, 0.0, 0.0))
    ex = PlanExecutor(NO_SETTLE)
    ex.receive(first, 0)
    for k in range(800):
        ex.reference(k * DT_NS, FREE, DT)
    stamp = 789 * DT_NS
    start = first.sample(stamp * 1e-9)              # where plan 1 is at the new stamp
    second = SampledTrajectory(sample_plan(plan(start, [Waypoint(start.position + (0, 0.15, 0),
                                                                  DOWN)], LIMITS)))
    ex.receive(second, stamp)
    ref = ex.reference(800 * DT_NS, FREE, DT)
    assert ex.started and ex.progress().sample_time == pytest.approx(0.011, abs=1e-12)
    assert np.allclose(ref.position, second.sample(0.011).position, atol=1e-12)
    # and that is within the blend's acceleration of where plan 1 would have been
    jump = np.linalg.norm(ref.position - first.sample(0.8).position)
    assert jump < 0.5 * LIMITS.linear_acceleration * 0.011 ** 2 + 1e-9, jump
    ex.reference(20000 * DT_NS, FREE, DT)
    while ex.progress().state == EXECUTING:
        ex.reference(20000 * DT_NS, FREE, DT)
    held = second.final_sample
    third = line(start=held.position)
    ex.receive(third, 30000 * DT_NS)
    ref = ex.reference(30011 * DT_NS, FREE, DT)
    assert ex.started and ex.progress().sample_time == 0.0
    assert np.allclose(ref.position, held.position, atol=1e-12) and ref.is_at_rest()


MOVING = StabilitySignals(base_speed=0.05)


def run_until_started(ex, signals_at, t0_ns, limit=20_000):
    """Ticks from t0 until the plan starts; returns (ticks, the first reference)."""
    for k in range(limit):
        ref = ex.reference(t0_ns + k * DT_NS, signals_at(k), DT)
        if ex.started:
            return k, ref
        assert ex.progress().state == WAITING
    raise AssertionError('the plan never started')


def test_a_plan_from_rest_waits_until_the_robot_has_settled():
    cfg = SpeedScalingConfig()
    ex = PlanExecutor(cfg)
    traj = line()
    ex.receive(traj, 0)
    # moving for 1 s, then calm: it starts settle_time after the calm began, not before
    ticks, first = run_until_started(ex, lambda k: MOVING if k < 1000 else FREE, 0)
    # (the tick that completes settle_time of calm is the first of the plan)
    assert ticks == 1000 + round(cfg.settle_time / DT) - 1
    assert np.allclose(first.position, traj.sample(0.0).position, atol=1e-12)
    assert ex.progress().settle == f'settled after {(ticks + 1) * DT:.3f} s'
    assert ex.progress().reason == ''


@pytest.mark.parametrize('signals', [
    StabilitySignals(zmp_settle_error=0.0031), StabilitySignals(base_speed=0.011),
    StabilitySignals(base_yaw_rate=0.021), StabilitySignals(zmp_settle_error=float('inf'))],
    ids=['zmp', 'speed', 'yaw_rate', 'no_zmp'])
def test_each_unsettled_signal_holds_the_start_until_the_timeout(signals):
    cfg = SpeedScalingConfig()
    ex = PlanExecutor(cfg)
    ex.receive(line(), 0)
    seen = []

    def at(k):
        seen.append(ex.progress().reason)
        return signals
    ticks, _ = run_until_started(ex, at, 0)
    # each tick's reason while it waited is the settling one (the first tick's is before it)
    assert set(seen[1:]) == {SETTLING}
    assert ticks == round(cfg.settle_timeout / DT) - 1
    assert ex.progress().settle.startswith('started unsettled after 5 s')


def test_just_within_every_bound_is_settled():
    cfg = SpeedScalingConfig()
    calm = StabilitySignals(zmp_settle_error=cfg.settle_zmp, base_speed=cfg.settle_speed,
                            base_yaw_rate=cfg.settle_yaw_rate)
    ex = PlanExecutor(cfg)
    for k in range(400):            # calm long before the plan comes: it starts at its stamp
        ex.reference(k * DT_NS, calm, DT)
    ex.receive(line(), 400 * DT_NS)
    ticks, _ = run_until_started(ex, lambda k: calm, 400 * DT_NS)
    assert ticks == 0


def test_a_preempting_plan_does_not_wait():
    ex = PlanExecutor(SpeedScalingConfig())
    ex.receive(line(), 0)
    run_until_started(ex, lambda k: FREE, 0)
    ex.receive(line(offset=(0.0, 0.2, 0.0)), 50 * DT_NS)
    for k in range(1, 60):
        ex.reference(k * DT_NS, MOVING, DT)
        if ex.started:
            break
    assert ex.started and k == 50 and ex.progress().start_ns == 50 * DT_NS


def test_settle_error_is_the_planar_distance_and_unknown_is_unsettled():
    assert settle_error((0.203, 0.004, 0.0), (0.2, 0.0)) == pytest.approx(0.005, abs=1e-12)
    assert settle_error(None, (0.2, 0.0)) == float('inf')
    assert settle_error((float('nan'), 0.0), (0.2, 0.0)) == float('inf')
    assert settle_error(None, None) == 0.0      # no shaping: the base alone decides


def test_settle_parameters_are_checked():
    with pytest.raises(ValueError, match='settle_timeout must be a finite number >= 0'):
        SpeedScalingConfig(settle_timeout=-1.0).validate()
    with pytest.raises(ValueError, match='settle_zmp must be a finite number > 0'):
        SpeedScalingConfig(settle_zmp=0.0).validate()
