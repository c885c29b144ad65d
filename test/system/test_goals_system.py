"""Goals end to end through the whole graph (plant, observer, generator, controller as separate
processes, lockstep): a bad goal sent mid-run is rejected with a reason and the executing goal
goes on undisturbed; a goal sent mid-run preempts it, the tool turns onto the new goal without a
jump and ends where the new goal says, measured on the plant's ground truth."""
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'faults'))
from fault_helpers import (  # noqa: E402
    assert_not_tipped,
    ee_track,
    goal_msg,
    hold_reference,
    send_goal,
    sim_now,
    start_run,
    status_values,
    subscribe_all,
    wait_sim,
    wait_status,
)
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402


def _verdicts(probe, since: int) -> list[dict]:
    return [status_values(m) for m in probe.messages['/trajectory_status'][since:]]


ENDED = ('succeeded', 'aborted', 'preempted', 'canceled')


def _first_goes_on(probe, since: int, first: str) -> bool:
    """No verdict that ended goal `first` since status `since`, and the latest /reference
    moving (the 1.2 m goal cruises at 0.25 m/s)."""
    ended = [v for v in _verdicts(probe, since) if v.get('goal_id') == first
             and v.get('state') in ENDED]
    vel = probe.messages['/reference'][-1].points[0].velocities[0].linear
    speed = float(np.linalg.norm([vel.x, vel.y, vel.z]))
    print(f'first goal: verdicts that ended it {ended}; reference speed {speed:.3f} m/s')
    return not ended and speed > 0.05


def test_bad_goal_then_preemption_mid_run(graph, probe):
    start_run(graph, realtime=False)
    subscribe_all(probe)
    start = hold_reference(probe)
    p0 = np.array([start.translation.x, start.translation.y, start.translation.z])
    first = send_goal(probe, start, (1.2, 0.0, 0.0))
    t_first = sim_now(probe)
    wait_sim(probe, graph, t_first + 1_000_000_000, timeout=300)

    # a bad goal: a NaN position; rejected with a reason naming it, the first goal goes on
    pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
    seen = len(probe.messages['/trajectory_status'])
    bad = goal_msg(start, (0.1, 0.0, 0.0))
    bad.points[0].transforms[0].translation.y = math.nan
    assert probe.wait_matched(pub, readers=1)
    pub.publish(bad)
    assert probe.spin_until(lambda: any(v.get('state') == 'rejected'
                                        for v in _verdicts(probe, seen)), 60)
    rejected = next(v for v in _verdicts(probe, seen) if v.get('state') == 'rejected')
    print(f"\nbad goal: {rejected.get('code')}: {rejected.get('reason')}")
    assert rejected.get('reason'), rejected
    assert 'finite' in rejected.get('reason', '').lower() or 'nan' in \
        rejected.get('reason', '').lower(), rejected
    # the first goal goes on: no verdict of it since, and the reference still moving on it
    assert rejected.get('goal_id') != first, rejected
    assert _first_goes_on(probe, seen, first)

    # a preempting goal: 0.15 m to the side of where the tool is now
    wait_sim(probe, graph, sim_now(probe) + 300_000_000, timeout=300)
    assert _first_goes_on(probe, seen, first), 'the first goal ended before the preemption'
    here = probe.messages['/reference'][-1].points[0].transforms[0]
    t_pre = sim_now(probe)
    second = send_goal(probe, start, (here.translation.x - p0[0], 0.15, 0.0))
    assert second != first
    target = p0 + np.array([here.translation.x - p0[0], 0.15, 0.0])
    wait_status(probe, '/trajectory_status',
                lambda s: s.get('goal_id') == second and s.get('state') == 'succeeded', 600)
    wait_sim(probe, graph, sim_now(probe) + 1_000_000_000, timeout=300)

    t, p = ee_track(probe, since_ns=t_first)
    end_error = np.linalg.norm(p[-1] - target)
    v = np.diff(p, axis=0) / np.diff(t)[:, None]
    around = (t[1:] > t_pre * 1e-9 - 0.2) & (t[1:] < t_pre * 1e-9 + 1.0)
    dvs = np.abs(np.diff(v[around], axis=0)).max(axis=1) / 1e-3   # [m/s^2] over 1 ms
    dv = dvs.max()
    t_peak = t[1:][around][1:][np.argmax(dvs)] - t_pre * 1e-9      # [s] after the goal
    tilt = assert_not_tipped(probe)
    print(f'preemption: final tool error {end_error * 1e3:.2f} mm; largest tool acceleration '
          f'within 1 s of the preemption {dv:.2f} m/s^2 ({t_peak:+.3f} s from it); max tilt '
          f'{tilt:.4f} rad')
    assert end_error < 1e-3
    assert dv < 3.0          # the generator blends: no velocity step (a step would be ~100)
    first_states = [v.get('state') for v in _verdicts(probe, 0) if v.get('goal_id') == first]
    assert 'preempted' in first_states or 'canceled' in first_states, first_states
