"""ZMP observer SIGKILLed while the base moves (realtime): the controller stops using the stale
/zmp, aborts the plan, ramps the base down at no more than base_stop_deceleration, holds the
tool and reports zmp in stale_inputs; the generator reports the goal aborted."""
import numpy as np
from fault_helpers import (
    DT_NS,
    ee_track,
    kill,
    ns,
    sim_now,
    start_moving,
    status_values,
    unexpected_dead,
    wait_sim,
)
from geometry_msgs.msg import AccelStamped

WATCHDOG_NS = 20_000_000    # [ns sim time] the controller's default watchdog_timeout
BASE_STOP_DECELERATION = 0.5   # [m/s^2] the controller's default base_stop_deceleration


def test_zmp_observer_sigkill_aborts_the_plan_ramps_the_base_down_and_holds(graph, probe):
    probe.subscribe('/controller/base_acceleration', AccelStamped, depth=100000)
    _, goal_id, t_goal = start_moving(graph, probe, (0.3, 0.0, 0.0))
    # With ZMP shaping the base first backs off (about -0.2 m/s at 0.3 s) to hold the ZMP while
    # the tool accelerates, then drives forward (about +0.45 m/s at 0.8 s): kill it there
    wait_sim(probe, graph, t_goal + 800_000_000, timeout=240)
    assert kill(graph.nodes['zmp_observer']) == -9
    t_kill = sim_now(probe)
    wait_sim(probe, graph, t_kill + 1_600_000_000, timeout=240)   # a 0.5 m/s^2 stop: ~1 s
    t_zmp = max(ns(m) for m in probe.messages['/zmp'])
    accel = {ns(m): m.accel.linear.x for m in probe.messages['/controller/base_acceleration']}
    base = sorted((ns(m), m.twist.linear.x, m.twist.angular.z, accel.get(ns(m), np.nan))
                   for m in probe.messages['/controller/base_command'])
    before = [v for s, v, _, _ in base if t_zmp - 50_000_000 < s <= t_zmp]
    stop = [(s, v, a) for s, v, _, a in base if s > t_zmp]
    # the stop ramp commands exactly -base_stop_deceleration (the shaping's own accelerations
    # before it are negative at times too)
    ramp = [s for s, v, a in stop if abs(a) == BASE_STOP_DECELERATION or v == 0.0]
    latency = ramp[0] - t_zmp
    vs = np.array([(s * 1e-9, v) for s, v, _ in stop if s >= ramp[0]])
    decel = float(np.max(-np.diff(vs[:, 1]) / np.diff(vs[:, 0])))
    odom = sorted((ns(m), m.twist.twist.linear.x) for m in probe.messages['/odom'])
    v_end = max(abs(v) for s, v in odom if s > odom[-1][0] - 50_000_000)
    t, p = ee_track(probe, since_ns=odom[-1][0] - 100_000_000)
    tool_drift = float(np.linalg.norm(p[-1] - p[0]))
    st = [status_values(m) for m in probe.messages['/controller/status'] if ns(m) > t_zmp]
    print(f'last /zmp {t_zmp * 1e-9:.3f} s; base command {np.mean(before):.3f} m/s before; '
          f'base stop from {latency * 1e-6:.0f} ms (sim) after the last /zmp, commanded '
          f'deceleration <= {decel:.3f} m/s^2, final command {vs[-1, 1]:.4f} m/s; base speed at '
          f'the end {v_end * 1e3:.2f} mm/s; tool drift over the last 100 ms '
          f'{tool_drift * 1e3:.3f} mm; status {st[-1]["mode"]}, stale {st[-1]["stale_inputs"]}')
    assert np.mean(before) > 0.05                      # the base was being driven
    assert WATCHDOG_NS <= latency <= WATCHDOG_NS + 3 * DT_NS
    assert decel <= BASE_STOP_DECELERATION * 1.01 and vs[-1, 1] == 0.0
    assert v_end < 0.2 * np.mean(before) and tool_drift < 1e-3   # base stopping, tool held
    assert st[-1]['mode'] == 'hold' and 'zmp' in st[-1]['stale_inputs'].split(',')
    assert 'zmp' in st[-1]['reason']
    # the plan aborted (not resumed: the tool stays held) and the goal with it
    assert st[-1]['plan_state'] == 'aborted' and 'stale inputs' in st[-1]['plan_reason'] \
        and 'zmp' in st[-1]['plan_reason'], st[-1]
    assert all(s['plan_state'] != 'executing' for s in st if 'zmp' in s['stale_inputs'])
    goal = [status_values(m) for m in probe.messages['/trajectory_status']]
    goal = [g for g in goal if g['goal_id'] == goal_id]
    assert goal[-1]['state'] == 'aborted' and 'zmp' in goal[-1]['reason'], goal[-1]
    plant = [status_values(m) for m in probe.messages['/plant/status']]
    print(f"plant tipped flag: {plant[-1]['tipped']} (wheel normal forces "
          f"{plant[-1]['normal_force.left_wheel_link']}, "
          f"{plant[-1]['normal_force.right_wheel_link']} N;"
          ' an open finding, docs/faults.md)')
    assert max(float(s['tilt']) for s in plant) < 0.1
    assert not unexpected_dead(graph)
