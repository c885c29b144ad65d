"""Trajectory generator SIGKILLed mid-goal (realtime): the controller holds the accepted plan
and finishes it; the tool reaches the final waypoint (measured on the plant's ground truth)
and the plant never brakes. A run in which the plant's watchdog braked (the controller stalled
on the shared machine) is run again once, and fails the test if it happens again."""
import re

import numpy as np
from fault_helpers import (
    RT_FACTOR,
    assert_not_tipped,
    ee_track,
    hold_reference,
    kill,
    ns,
    send_goal,
    sim_now,
    start_run,
    status_values,
    subscribe_all,
    unexpected_dead,
    wait_sim,
    wait_status,
    watchdog_brakes,
)
from trajectory_msgs.msg import MultiDOFJointTrajectory

OFFSET = (0.3, 0.0, 0.0)     # [m] the goal: the tool 0.3 m ahead
# The plant at a fiftieth of real time: the plant's watchdog (20 ms of sim time) is then 1 s
# of wall time, which a controller process on the loaded 2 cores rarely stalls for
SLOW = RT_FACTOR * 0.4
# [m] the tool at rest on its final waypoint: the tracking accuracy of test_controller_node's
# line at constant velocity is 0.2 mm and 1 mm while accelerating; at rest 1 mm
AT_REST = 1e-3


def plan_of(probe, start_ns: int, timeout: float = 30.0):
    """(start [ns], duration [s], final position) of the /planned_trajectory started after
    `start_ns`."""
    def found():
        return [m for m in probe.messages['/planned_trajectory'] if ns(m) >= start_ns]
    assert probe.spin_until(lambda: bool(found()), timeout), 'no /planned_trajectory'
    msg = found()[-1]
    last = msg.points[-1]
    p = last.transforms[0].translation
    return (ns(msg), last.time_from_start.sec + last.time_from_start.nanosec * 1e-9,
            np.array([p.x, p.y, p.z]))


def one_run(graph, probe):
    """Start, kill the generator cruising, wait for the end: (braked lines, figures)."""
    start_run(graph, realtime=True, extra={'plant': {'realtime_factor': SLOW}})
    tool = hold_reference(probe)
    wait_status(probe, '/plant/status', lambda s: s['braking'] == 'false', 60)
    send_goal(probe, tool, OFFSET)
    t_goal = sim_now(probe)
    start, duration, final = plan_of(probe, t_goal - 100_000_000)
    end = start + int(round(duration * 1e9))
    wait_sim(probe, graph, t_goal + 400_000_000, timeout=120)    # cruising
    assert kill(graph.nodes['trajectory_generator']) == -9
    t_kill = sim_now(probe)
    assert t_kill < end - 200_000_000, 'the generator was killed after the plan ended'
    wait_sim(probe, graph, end + 800_000_000, timeout=240)      # the end, then 0.8 s at rest
    return brakes_after(graph, t_goal), dict(start=start, end=end, duration=duration, final=final,
                                        t_kill=t_kill)


def brakes_after(graph, t_ns: int) -> list[str]:
    """The plant's watchdog brakes at sim time after t_ns (those of the start-up, before the
    controller's first commands, are not the run's)."""
    out = []
    for line in watchdog_brakes(graph):
        m = re.search(r'braking at t = ([0-9.]+) s', line)
        if m is None or float(m.group(1)) * 1e9 > t_ns:
            out.append(line)
    return out


def restart_graph(graph, probe):
    graph.stop(timeout=3.0)
    graph.nodes.clear()
    for msgs in probe.messages.values():
        msgs.clear()


def test_generator_sigkill_the_controller_finishes_the_plan(graph, probe):
    subscribe_all(probe)
    probe.subscribe('/planned_trajectory', MultiDOFJointTrajectory, latched=True)
    brakes, run = one_run(graph, probe)
    if brakes:
        print(f'the plant\'s watchdog braked (the controller stalled > 20 ms of sim time, '
              f'{0.02 / SLOW:.1f} s of wall time here): run again: {brakes}')
        restart_graph(graph, probe)
        brakes, run = one_run(graph, probe)
    assert not brakes, f'the plant braked in two runs: {brakes}'
    # the plant never braked: no watchdog, no brake flag from the first moving state on
    plant = [status_values(m) for m in probe.messages['/plant/status']]
    first_free = next(i for i, s in enumerate(plant) if s['braking'] == 'false')
    braked = [s for s in plant[first_free:] if s['braking'] == 'true']
    assert not braked, braked[0]
    # the controller executed the plan to its end after the generator was gone
    statuses = [(ns(m), status_values(m)) for m in probe.messages['/controller/status']]
    ours = [(t, v) for t, v in statuses if v.get('plan_start') == str(run['start'])]
    after_kill = [v['plan_state'] for t, v in ours if t > run['t_kill']]
    assert 'executing' in after_kill and after_kill[-1] == 'done', after_kill[-10:]
    done_at = min(t for t, v in ours if v['plan_state'] == 'done')
    last = statuses[-1][1]
    assert last['mode'] in ('hold', 'tracking') and last['stale_inputs'] == 'none', last
    # the tool on the final waypoint, at rest (ground truth, the last 0.5 s)
    t, p = ee_track(probe, since_ns=run['end'] + 300_000_000)
    err = np.linalg.norm(p - run['final'], axis=1)
    k = np.searchsorted(t, t[-1] - 0.1)
    v_end = float(np.linalg.norm(p[-1] - p[k]) / (t[-1] - t[k]))
    print(f"plan {run['duration']:.3f} s from {run['start'] * 1e-9:.3f} s, generator killed at "
          f"{run['t_kill'] * 1e-9:.3f} s, plan done at {done_at * 1e-9:.3f} s (time lost "
          f"{float(ours[-1][1]['time_lost']):.3f} s); tool from the final waypoint "
          f"{err.max() * 1e3:.3f} mm max over {t[-1] - t[0]:.2f} s, {v_end * 1e3:.3f} mm/s "
          f'at the end')
    assert len(t) > 300
    assert err.max() < AT_REST and v_end < 2e-3
    assert_not_tipped(probe)
    assert not unexpected_dead(graph)
