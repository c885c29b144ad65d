"""Controller SIGKILLed while the robot moves (realtime): the plant brakes within the watchdog,
the robot does not tip, /plant/status says why; the restarted controller takes over from hold
without a torque jump beyond its rate limit."""
import numpy as np
from fault_helpers import (
    DT_NS,
    arrays,
    assert_not_tipped,
    first_braked_state,
    kill,
    ns,
    restart,
    sim_now,
    start_moving,
    status_values,
    unexpected_dead,
    wait_sim,
    wait_status,
    watchdog_command_stamp,
)

from zmp_mm_control.core.controller import ControllerConfig

WATCHDOG_NS = 20_000_000      # [ns sim time] the plant's default watchdog_timeout
KILL_AFTER_NS = 120_000_000   # [ns sim time] after the goal is accepted


def test_controller_sigkill_brakes_within_the_watchdog_and_restart_is_smooth(graph, probe):
    specs, goal_id, t_goal = start_moving(graph, probe, (0.15, 0.0, 0.0))
    # moving: accelerating, the tool at about 0.1 m/s (see docs/faults.md for cruise speed)
    wait_sim(probe, graph, t_goal + KILL_AFTER_NS, timeout=90)
    ctrl = graph.nodes['controller']
    assert kill(ctrl) == -9
    t_kill = sim_now(probe)
    st = wait_status(probe, '/plant/status',
                     lambda s: s['braking'] == 'true' and 'watchdog' in s['braking_reason'], 30)
    wait_sim(probe, graph, sim_now(probe) + 300_000_000)
    print(f'goal {goal_id}: killed at sim {t_kill * 1e-9:.3f} s; plant: {st["braking_reason"]}')

    # The plant's last command (its own view, from the reason) and the first braked step: the
    # state's effort stops being that command's (saturated) torques.
    t_cmd = watchdog_command_stamp(st['braking_reason'])
    c_stamps, c_eff = arrays(probe.messages['/joint_commands'], 'effort')
    s_stamps, s_eff = arrays(probe.messages['/joint_states'], 'effort')
    s_vel = arrays(probe.messages['/joint_states'], 'velocity')[1]
    last_cmd = t_cmd
    first_braked = first_braked_state(s_stamps, s_eff, t_cmd)
    latency = (first_braked - DT_NS) - last_cmd   # the braked step starts one dt before
    k0 = np.searchsorted(s_stamps, last_cmd)
    k1 = np.searchsorted(s_stamps, first_braked + 100_000_000)
    wheel = np.abs(s_vel[:, 7:9]).max(axis=1)          # [rad/s] braked joint velocities
    arm = np.abs(s_vel[:, :7]).max(axis=1)
    o_stamps = np.array([ns(m) for m in probe.messages['/odom']])
    o_v = np.array([m.twist.twist.linear.x for m in probe.messages['/odom']])
    v0 = o_v[np.searchsorted(o_stamps, last_cmd)]
    v1 = o_v[min(np.searchsorted(o_stamps, first_braked + 100_000_000), len(o_v) - 1)]
    max_tilt = assert_not_tipped(probe)
    print(f'brake latency {latency * 1e-6:.1f} ms sim time (watchdog {WATCHDOG_NS * 1e-6:.0f} '
          f'ms + 1 step); at the last command: base {v0:.3f} m/s, wheels {wheel[k0]:.2f} '
          f'rad/s, arm {arm[k0]:.4f} rad/s; 100 ms after the brake: base {v1:.3f} m/s, wheels '
          f'{wheel[k1]:.4f} rad/s, arm {arm[k1]:.4f} rad/s; max tilt {max_tilt:.5f} rad')
    assert WATCHDOG_NS <= latency <= WATCHDOG_NS + 2 * DT_NS
    # it was moving: the wheels (with ZMP shaping the base first backs off while the tool
    # accelerates, so its speed at the kill may be near zero while it reverses)
    assert wheel[k0] > 0.1
    assert wheel[k1] < 0.1 * wheel[k0]                # the brake locks the wheels
    assert arm[k1] < 0.05                             # and holds the arm
    assert st['tipped'] == 'false'

    # Restart: the plan died with the controller that held it (the goal stays 'executing':
    # nobody reports its progress); a new trajectory generator (no plan latched) holds the
    # current pose and the controller (same parameters) takes over from the brake.
    goal = [status_values(m) for m in probe.messages['/trajectory_status']]
    assert [g['state'] for g in goal if g['goal_id'] == goal_id][-1] == 'executing', goal[-1]
    kill(graph.nodes['trajectory_generator'], sig=2)
    restart(graph, specs, 'trajectory_generator', name='trajectory_generator_2')
    t_restart = sim_now(probe)
    restart(graph, specs, 'controller', name='controller_2')
    wait_status(probe, '/plant/status', lambda s: s['braking'] == 'false', 60)
    wait_sim(probe, graph, sim_now(probe) + 500_000_000)
    c_stamps, c_eff = arrays(probe.messages['/joint_commands'], 'effort')
    s_stamps, s_eff = arrays(probe.messages['/joint_states'], 'effort')
    new = c_stamps > t_restart
    step = ControllerConfig().torque_rate_limit * DT_NS * 1e-9      # [N m] per tick
    gaps = np.diff(c_stamps[new])
    d_cmd = np.abs(np.diff(c_eff[new], axis=0)) / (gaps[:, None] / DT_NS)
    # the plant's applied effort across the hand-over: brake torque -> first commands
    sel = s_stamps > t_restart
    d_applied = np.abs(np.diff(s_eff[sel], axis=0)).max(axis=1)
    first_new = c_stamps[new][0]
    k = np.searchsorted(s_stamps[sel], first_new)
    window = d_applied[max(k - 5, 0):k + 50]
    print(f'restart: {new.sum()} commands; max |delta effort| between consecutive commands '
          f'{d_cmd.max():.3f} N m per tick (limit {step:.1f}); plant applied effort across the '
          f'hand-over max step {window.max():.3f} N m')
    assert d_cmd.max() <= step + 1e-9
    assert window.max() <= step + 1e-6
    assert_not_tipped(probe)
    assert not unexpected_dead(graph)
