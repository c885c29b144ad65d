"""Delayed and lost /joint_commands through a relay (zmp_mm_control.testing.relay): the realtime
watchdog fires; lockstep stays correct and deterministic (identical /joint_states)."""
import numpy as np
from fault_helpers import (
    DT_NS,
    arrays,
    ns,
    start_run,
    subscribe_all,
    unexpected_dead,
    wait_sim,
    wait_status,
    watchdog_command_stamp,
)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

RELAY = 'zmp_mm_control.testing.relay'
RAW = {'controller': {'joint_commands': 'joint_commands_raw'}}


def test_realtime_delay_beyond_the_watchdog_brakes(graph, probe):
    start_run(graph, realtime=True, remaps=RAW)
    relay = graph.start(RELAY, params={'use_sim_time': True, 'delay': 0.05})
    subscribe_all(probe)
    st = wait_status(probe, '/plant/status', lambda s: int(s['commands_accepted']) > 200
                     and s['braking'] == 'true' and 'watchdog' in s['braking_reason'], 120)
    t_cmd = watchdog_command_stamp(st['braking_reason'])
    age = int(round(float(st['sim_time']) * 1e9)) - t_cmd
    print(f"plant with commands delayed 50 ms (sim): braking, {st['braking_reason']!r}; "
          f"command age {age * 1e-6:.0f} ms at the status; accepted {st['commands_accepted']}")
    assert age > 20_000_000
    assert st['tipped'] == 'false'
    assert not unexpected_dead(graph), relay.log_text()


def run_lockstep(graph, probe, steps: int, relay: dict | None):
    probe.spin_for(1.0)            # what the previous run still had in flight, then forget it
    for topic in ('/joint_states', '/clock'):
        probe.messages[topic].clear()
    remaps = RAW if relay is not None else None
    if relay is not None:
        graph.start(RELAY, params={'use_sim_time': True, **relay})
    # the controller last, once the probe hears the plant (it re-publishes its first state
    # every 0.5 s until a command comes): the probe then sees every state from t = 0, in both
    # runs, whatever discovery costs on a loaded machine
    specs = start_run(graph, realtime=False, remaps=remaps, skip=('controller',))
    assert probe.spin_until(lambda: len(probe.messages['/joint_states']) > 0, 60), \
        'no /joint_states before the controller started'
    ctl = next(s for s in specs if s.executable == 'controller')
    graph.start(ctl.executable, params=ctl.params, params_files=ctl.params_files,
                remaps=(remaps or {}).get('controller'))
    wait_sim(probe, graph, steps * DT_NS, timeout=120)
    # /clock of t_k comes before /joint_states of t_k: wait for that one too
    assert probe.spin_until(lambda: any(ns(m) >= steps * DT_NS
                                        for m in probe.messages['/joint_states'][-5:]), 30)
    stamps, q = arrays(probe.messages['/joint_states'], 'position')
    _, v = arrays(probe.messages['/joint_states'], 'velocity')
    _, e = arrays(probe.messages['/joint_states'], 'effort')
    keep = stamps <= steps * DT_NS
    out = dict(zip(stamps[keep].tolist(), np.hstack([q, v, e])[keep], strict=False))
    graph.stop(timeout=3.0)
    graph.nodes.clear()
    return out


def test_lockstep_with_lost_and_delayed_commands_is_identical(graph, probe):
    steps = 300
    probe.subscribe('/joint_states', JointState, depth=100000)
    probe.subscribe('/clock', Clock, depth=100000)
    probe.spin_for(0.5)
    a = run_lockstep(graph, probe, steps, relay=None)
    b = run_lockstep(graph, probe, steps, relay={'drop': 0.03, 'wall_delay': 0.002, 'seed': 3})
    common = sorted(set(a) & set(b))
    assert common, (len(a), len(b))
    diff = max(float(np.abs(a[s] - b[s]).max()) for s in common)
    print(f'{len(a)} / {len(b)} states seen, {len(common)} common stamps up to '
          f'{common[-1] * 1e-9:.3f} s; max |difference| {diff} (a dropped command costs a '
          f'0.5 s wall re-publish, not a different run)')
    assert len(common) > steps // 2 and common[-1] == steps * DT_NS
    assert diff == 0.0
