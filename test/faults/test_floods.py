"""Floods while a goal executes (lockstep graph, separate processes): 2000 malformed commands on
/joint_commands, and a burst of valid and invalid goals on /goal_trajectory.

Commands: the plant counts every malformed command it takes and drops it (``commands_rejected``
in /plant/status), nothing of them reaches the physics (every step is an accepted command:
``commands_accepted == steps``), the goal succeeds where it would have, the plant never brakes.
Goals: every goal of the burst gets a verdict on /trajectory_status (accepted, or rejected with a
code and a reason), the generator stays up, the robot does not tip, and the goal executed to the
end is the last one accepted (every other accepted goal is preempted).
"""
import math
import time

import numpy as np
from fault_helpers import (
    assert_not_tipped,
    goal_msg,
    hold_reference,
    plant_statuses,
    send_goal,
    sim_now,
    start_run,
    status_values,
    subscribe_all,
    tool_after_the_end,
    unexpected_dead,
    wait_sim,
    wait_status,
)
from geometry_msgs.msg import Quaternion
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from zmp_mm_control.core.goal_validation import goal_digest
from zmp_mm_control.core.model import JOINT_NAMES
from zmp_mm_control.nodes.trajectory_generator import goal_from_msg
from zmp_mm_control.ros.common import STATE_QOS, ns_to_stamp

N_COMMANDS = 2000
PACED_BURST = 50             # commands a paced burst sends before it waits for their count
N_GOALS = 60                 # the goal burst: 30 valid, 30 invalid


def _statuses(probe):
    return [status_values(m) for m in probe.messages['/trajectory_status']]


def _final(probe, goal_id):
    for s in _statuses(probe):
        if s['goal_id'] == goal_id and s['state'] in ('succeeded', 'aborted', 'preempted'):
            return s
    return None


def _bad_commands(stamp_ns: int) -> list[JointState]:
    """NaN efforts, an unknown joint, a missing joint, wrong lengths: each malformed."""
    out = []
    for i in range(N_COMMANDS):
        js = JointState()
        js.header.stamp = ns_to_stamp(stamp_ns)
        js.name = list(JOINT_NAMES)
        effort = [0.0] * len(JOINT_NAMES)
        kind = i % 4
        if kind == 0:
            effort[i % len(JOINT_NAMES)] = math.nan
        elif kind == 1:
            js.name = list(JOINT_NAMES[:-1]) + [f'bogus_joint_{i}']
        elif kind == 2:
            js.name = list(JOINT_NAMES[:-1])
            effort = effort[:-1]
        else:
            effort = effort[:3]
        js.effort = effort
        out.append(js)
    return out


def _plant_counts(probe) -> tuple[int, int]:
    st = wait_status(probe, '/plant/status', lambda s: 'commands_rejected' in s)
    return int(st['commands_rejected']), int(st['steps'])


def _wait_counted(probe, at_least: int, timeout: float = 120.0, quiet: float = 10.0) -> int:
    """Wait until the plant's rejected count reaches `at_least` or has not risen for `quiet`
    [s wall] (several of Fast DDS's heartbeats, on which reliable samples a full reader
    refused are sent again); the count."""
    history = []

    def done():
        n = _plant_counts(probe)[0]
        history.append((time.monotonic(), n))
        if n >= at_least:
            return True
        old = [c for t, c in history if t < history[-1][0] - quiet]
        return bool(old) and old[-1] == n
    probe.spin_until(done, timeout)
    return _plant_counts(probe)[0]


def _goal_and_error(probe, graph, start, offset, during) -> tuple[str, dict, float]:
    """Send a goal `offset` from `start`, call `during()` 0.1 s (sim) into it, wait for its
    end: (goal id, final status, ground-truth tool error [m] vs the goal 0.3 s after)."""
    goal_id = send_goal(probe, start, offset)
    wait_sim(probe, graph, sim_now(probe) + 100_000_000, timeout=120)
    during()
    assert probe.spin_until(lambda: _final(probe, goal_id) is not None, 180), \
        _statuses(probe)[-3:]
    final = _final(probe, goal_id)
    p = tool_after_the_end(probe, final)
    target = np.array([start.translation.x, start.translation.y, start.translation.z]) + offset
    return goal_id, final, float(np.linalg.norm(p - target))


def test_command_flood_is_counted_and_dropped_and_the_goals_succeed(graph, probe):
    """Two goals (0.3 m out and back); during the first 2000 malformed commands in one tight
    burst, during the second 2000 more in bursts of 50 each waited for."""
    start_run(graph, realtime=False)
    subscribe_all(probe)
    start = hold_reference(probe)
    pub = probe.publisher('/joint_commands', JointState, depth=N_COMMANDS)
    assert probe.wait_matched(pub, readers=1, timeout=20)
    figures = {}

    def tight():
        n0 = _plant_counts(probe)[0]
        t = sim_now(probe)
        for msg in _bad_commands(t):
            pub.publish(msg)
        figures['tight'] = (_wait_counted(probe, n0 + N_COMMANDS) - n0, t)

    def paced():
        n0 = _plant_counts(probe)[0]
        t = sim_now(probe)
        msgs = _bad_commands(t)
        for k in range(0, N_COMMANDS, PACED_BURST):
            for msg in msgs[k:k + PACED_BURST]:
                pub.publish(msg)
            assert probe.spin_until(
                lambda k=k: _plant_counts(probe)[0] - n0 >= k + PACED_BURST, 30), \
                (k, _plant_counts(probe)[0] - n0)
        figures['paced'] = (_wait_counted(probe, n0 + N_COMMANDS + 1) - n0, t)

    out = _goal_and_error(probe, graph, start, (0.3, 0.0, 0.0), tight)
    back_start = hold_reference(probe)
    back = _goal_and_error(probe, graph, back_start, (-0.3, 0.0, 0.0), paced)
    st = wait_status(probe, '/plant/status', lambda s: int(s['steps']) * 1_000_000
                     >= sim_now(probe) - 50_000_000)
    statuses = plant_statuses(probe)
    braked = [s for s in statuses if s['braking'] == 'true']
    accepted_eq_steps = all(s['commands_accepted'] == s['steps'] for s in statuses)
    max_tilt = assert_not_tipped(probe)
    (n_tight, t_tight), (n_paced, t_paced) = figures['tight'], figures['paced']
    print(f'command flood: {N_COMMANDS} malformed commands in one burst at sim '
          f'{t_tight * 1e-9:.3f} s: the plant counted {n_tight} (its /joint_commands queue is '
          f'{STATE_QOS.depth} deep); '
          f'{N_COMMANDS} in bursts of {PACED_BURST} at sim {t_paced * 1e-9:.3f} s: counted '
          f'{n_paced}; total rejected {st["commands_rejected"]} (last reason '
          f'{st["last_reject_reason"]!r}), accepted {st["commands_accepted"]} = steps '
          f'{st["steps"]}: {accepted_eq_steps}, stale {st["stale_commands"]}; goal {out[0]} '
          f'{out[1]["state"]}, tool error {out[2] * 1e3:.2f} mm; goal {back[0]} '
          f'{back[1]["state"]}, tool error {back[2] * 1e3:.2f} mm; braked {len(braked)} '
          f'statuses; max tilt {max_tilt:.5f} rad')
    assert n_paced == N_COMMANDS                         # every one it took: counted, dropped
    # A burst larger than the plant's KEEP_LAST queue: DDS keeps (at least) the newest `depth`
    # of it for the callback and may overwrite older unread ones, so all 2000 are not promised
    # (1661 once under CI load); every one that reached the plant is counted, none stepped it.
    assert STATE_QOS.depth <= n_tight <= N_COMMANDS
    assert int(st['commands_rejected']) == n_tight + n_paced
    assert accepted_eq_steps                             # only valid commands stepped it
    assert out[1]['state'] == 'succeeded' and back[1]['state'] == 'succeeded'
    assert out[2] < 5e-3 and back[2] < 5e-3
    assert not braked, braked[0]
    assert not unexpected_dead(graph)


def _flood_goals(start, rng) -> list[tuple[MultiDOFJointTrajectory, bool]]:
    """(message, valid) pairs, valid and invalid interleaved; every message different."""
    goals = []
    for i in range(N_GOALS // 2):
        dy = rng.uniform(-0.05, 0.05)
        valid = goal_msg(start, (0.05 + 0.002 * i, dy, 0.0))
        goals.append((valid, True))
        bad = goal_msg(start, (0.05 + 0.002 * i, dy, 0.0))
        kind = i % 6
        tf = bad.points[0].transforms[0]
        if kind == 0:
            tf.translation.x = math.nan
        elif kind == 1:
            bad.header.frame_id = f'map_{i}'
        elif kind == 2:
            bad.joint_names = [f'tool_{i}']
        elif kind == 3:
            tf.translation.z += 2.0 + 0.01 * i                # above the arm's reach
        elif kind == 4:
            r = tf.rotation                                   # (shared with `start`)
            tf.rotation = Quaternion(x=r.x, y=r.y, z=r.z, w=r.w + 0.5 + i * 0.01)  # not unit
        else:
            bad.points = []
            bad.header.frame_id = f'odom_{i}' if i % 2 else 'odom'
            bad.joint_names = ['ee_link'] * (1 + i % 3)
        goals.append((bad, False))
    return goals


def test_goal_flood_every_goal_gets_a_verdict_and_the_last_accepted_runs(graph, probe):
    start_run(graph, realtime=False)
    subscribe_all(probe, status_depth=10000)
    start = hold_reference(probe)
    # long enough (about 2.4 s) that the flood reaches it while it executes: a 0.15 m goal
    # (0.85 s) once ended before the flood's first valid goal came
    first = send_goal(probe, start, (0.5, 0.0, 0.0))
    wait_sim(probe, graph, sim_now(probe) + 200_000_000, timeout=120)

    rng = np.random.default_rng(8)
    goals = _flood_goals(start, rng)
    digests = [goal_digest(goal_from_msg(m)) for m, _ in goals]
    assert len(set(digests)) == len(digests)
    pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory, depth=len(goals))
    assert probe.wait_matched(pub, readers=1, timeout=20)
    seen = len(probe.messages['/trajectory_status'])
    t_flood = sim_now(probe)
    for msg, _ in goals:
        pub.publish(msg)

    def verdicts():
        out = {}
        for s in _statuses(probe)[seen:]:
            if s['state'] in ('accepted', 'rejected') and s['goal_digest'] in digests:
                out.setdefault(s['goal_digest'], s)
        return out
    assert probe.spin_until(lambda: len(verdicts()) == len(goals), 60), (
        f'{len(verdicts())} verdicts of {len(goals)}; goal ids seen '
        f"{sorted({int(s['goal_id'] or 0) for s in _statuses(probe)})}")
    got = verdicts()
    t_verdicts = sim_now(probe)
    accepted = [got[d] for d in digests if got[d]['state'] == 'accepted']
    rejected = [got[d] for d in digests if got[d]['state'] == 'rejected']
    last = max(accepted, key=lambda s: int(s['goal_id']))
    assert probe.spin_until(lambda: _final(probe, last['goal_id']) is not None, 120)
    p_end = tool_after_the_end(probe, _final(probe, last['goal_id']))

    finals = {s['goal_id']: s['state'] for s in _statuses(probe)
              if s['state'] in ('succeeded', 'aborted', 'preempted')}
    executed = [gid for gid, state in finals.items() if state == 'succeeded']
    codes = sorted({s['code'] for s in rejected})
    msg, _ = goals[digests.index(last['goal_digest'])]
    tf = msg.points[0].transforms[0]
    target = np.array([tf.translation.x, tf.translation.y, tf.translation.z])
    error = float(np.linalg.norm(p_end - target))
    max_tilt = assert_not_tipped(probe)
    print(f'goal flood: {len(goals)} goals published at sim {t_flood * 1e-9:.3f} s while goal '
          f'{first} executed; {len(got)} verdicts by sim {t_verdicts * 1e-9:.3f} s: '
          f'{len(accepted)} accepted, {len(rejected)} rejected (codes {codes}); goal {first}: '
          f'{finals.get(first)}; executed to the end: {executed} (last accepted '
          f"{last['goal_id']}); preempted {sum(1 for s in finals.values() if s == 'preempted')}; "
          f'final tool error vs the last accepted goal {error * 1e3:.2f} mm; max tilt '
          f'{max_tilt:.5f} rad')
    for (_msg, valid), d in zip(goals, digests, strict=True):
        assert got[d]['state'] == ('accepted' if valid else 'rejected'), (valid, got[d])
        if not valid:
            assert got[d]['reason'] and got[d]['code'] not in ('OK', ''), got[d]
    assert executed == [last['goal_id']]
    assert finals.get(first) == 'preempted'
    for s in accepted:
        assert finals.get(s['goal_id']) in ('preempted', 'succeeded'), s
    assert error < 5e-3
    assert graph.nodes['trajectory_generator'].alive()
    assert not unexpected_dead(graph)
    assert not [s for s in plant_statuses(probe) if s['braking'] == 'true']
