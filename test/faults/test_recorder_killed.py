"""The recorder killed inside the running graph (graph.py's graph with ``record``).

SIGKILL (realtime, a goal executing, at a seeded random time): the bag reads up to the
recorder's flush bound (every /joint_states up to ``flush_interval`` before the kill, stamps in
order, no gap), repair rebuilds it, and nothing else notices: the plant keeps stepping, the
controller keeps commanding, the plant never brakes, the goal succeeds on target.
SIGINT (lockstep): the bag is complete: every /joint_states the plant published from t = 0 up
to the stop, as many as the plant's step count says and the same messages a probe received.
"""
import os
import re
import signal
import struct

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from fault_helpers import (
    DT_NS,
    arrays,
    assert_not_tipped,
    goal_end_ns,
    hold_reference,
    kill,
    ns,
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

from zmp_mm_control.bag.reader import BagReader
from zmp_mm_control.bag.repair import repair_bag

SEED = int(os.environ.get('ZMP_FAULT_SEED', '8'))
FLUSH_NS = 500_000_000        # [ns] the recorder's default flush_interval (0.5 s of log time)
RECORDER = {'status_period': 0.05}
# Realtime here: the plant's and the controller's watchdogs at 0.1 s of sim time (2 s of wall
# time at RT_FACTOR 0.05) instead of 20 ms (0.4 s of wall). This test is not about the
# watchdogs' latency (test_controller_killed.py is): with 20 ms, a node of this loaded 2-core
# machine descheduled for 0.4 s brakes the plant now and then with or without a recorder kill
# (seen: load average 8); a recorder death that held up the graph would still brake it.
WATCHDOG = {'plant': {'watchdog_timeout': 0.1}, 'controller': {'watchdog_timeout': 0.1}}


def plant_log_brakes(graph) -> list[float]:
    """[s sim] every 'braking at t = ...' of the plant's log (its statuses come at 10 Hz of wall
    time and can miss a brake of a few steps; the log has every one)."""
    return [float(m.group(1)) for m in
            re.finditer(r'braking at t = ([0-9.]+) s', graph.nodes['plant'].log_text())]
_STAMP = struct.Struct('<iI')


def bag_stamps(reader, topic='/joint_states') -> tuple[list[int], list[int]]:
    """(header stamps [ns], log times [ns]) of `topic` in file order, read from the CDR."""
    stamps, logs = [], []
    for _, log_ns, data, _ in reader.raw_messages([topic]):
        sec, nsec = _STAMP.unpack_from(data, 4)
        stamps.append(sec * 1_000_000_000 + nsec)
        logs.append(log_ns)
    return stamps, logs


def recorder_time(probe) -> int:
    """[ns] the recorder's clock (sim time) in its last /recorder/status."""
    msgs = probe.messages.get('/recorder/status') or []
    return ns(msgs[-1]) if msgs else 0


def test_recorder_sigkill_mid_goal_bag_readable_to_the_flush_bound_rest_unaffected(
        graph, probe, tmp_path):
    bag = tmp_path / 'bag'
    probe.subscribe('/recorder/status', DiagnosticArray, depth=10000)
    start_run(graph, realtime=True, record=str(bag), extra={'recorder': RECORDER, **WATCHDOG})
    subscribe_all(probe)
    start = hold_reference(probe)
    wait_status(probe, '/plant/status', lambda s: s['braking'] == 'false', 60)
    t_released = sim_now(probe)
    offset = (0.3, 0.0, 0.0)           # ~1.45 s of sim time, cruising at 0.25 m/s
    goal_id = send_goal(probe, start, offset)
    t_goal = sim_now(probe)
    # later than one flush interval into the recording, while the goal still executes
    delay_ns = int(np.random.default_rng(SEED).uniform(0.6, 1.2) * 1e9)
    wait_sim(probe, graph, t_goal + delay_ns, timeout=120)
    assert probe.spin_until(lambda: recorder_time(probe) > t_goal, 30)
    t_status = recorder_time(probe)
    assert kill(graph.nodes['recorder']) == -signal.SIGKILL
    t_kill = sim_now(probe)
    final = wait_status(probe, '/trajectory_status',
                        lambda s: s['goal_id'] == goal_id and s['state'] != 'executing', 240)
    assert final['state'] == 'succeeded', final
    t_end = goal_end_ns(final)
    wait_sim(probe, graph, t_end + 300_000_000, timeout=60)
    p_end = tool_after_the_end(probe, final)

    # (a) the bag as the kill left it
    assert not (bag / 'metadata.yaml').exists()
    reader = BagReader(bag)
    stamps, logs = bag_stamps(reader)
    assert stamps, reader.warnings
    kept = stamps[-1]
    print(f'seed {SEED}: recorder SIGKILLed at sim {t_kill * 1e-9:.3f} s ({delay_ns * 1e-9:.3f} s '
          f'into goal {goal_id}; its last status said {t_status * 1e-9:.3f} s); the bag keeps '
          f'/joint_states {stamps[0] * 1e-9:.3f} .. {kept * 1e-9:.3f} s: {len(stamps)} messages, '
          f'{(t_kill - kept) * 1e-6:.1f} ms before the kill ({(t_status - kept) * 1e-6:.1f} ms '
          f'before its last status; flush bound {FLUSH_NS * 1e-6:.0f} ms); '
          f'{sum(reader.message_counts().values())} messages on {len(reader.topics())} topics; '
          f'warnings: {reader.warnings}')
    assert any('footer' in w or 'summary' in w or 'metadata' in w for w in reader.warnings)
    assert stamps == sorted(set(stamps))                      # ordered, no repeats (realtime)
    assert np.all(np.diff(stamps) == DT_NS)                   # no gap
    assert logs == sorted(logs)
    assert kept >= t_status - FLUSH_NS - 2 * DT_NS            # the recorder's own bound
    # and measured from the kill: the flush bound plus what the recorder's clock lags the
    # probe's (1-5 ms seen; 100 ms of sim = 2 s of wall allowed)
    assert kept >= t_kill - FLUSH_NS - 100_000_000
    report = repair_bag(bag)
    assert report.counts['/joint_states'] == len(stamps)
    repaired = BagReader(bag)
    assert repaired.has_summary and (bag / 'metadata.yaml').exists()
    assert bag_stamps(repaired)[0] == stamps

    # (b) the rest of the graph did not notice
    c_stamps, _ = arrays(probe.messages['/joint_commands'], 'effort')
    s_stamps, _ = arrays(probe.messages['/joint_states'], 'velocity')
    after = c_stamps[c_stamps > t_kill]
    gaps_ms = np.diff(after) * 1e-6
    statuses = [s for s in plant_statuses(probe) if float(s['sim_time']) * 1e9 > t_released]
    braked = [s for s in statuses if s['braking'] == 'true']
    t_last = s_stamps[-1]
    log_brakes = [t for t in plant_log_brakes(graph) if t * 1e9 <= t_last]
    stale = [s for s in (status_values(m) for m in probe.messages['/controller/status']
                         if ns(m) > t_kill) if s.get('stale_inputs', 'none') != 'none']
    target = np.array([start.translation.x, start.translation.y, start.translation.z]) + offset
    error = float(np.linalg.norm(p_end - target))
    max_tilt = max(float(s['tilt']) for s in plant_statuses(probe))
    tipped = [s for s in plant_statuses(probe) if s['tipped'] == 'true']
    print(f'after the kill: plant stepped to {s_stamps[-1] * 1e-9:.3f} s; {len(after)} commands, '
          f'largest gap between command stamps {gaps_ms.max():.1f} ms; braked '
          f'in {len(braked)} of {len(statuses)} statuses since the release, plant log brakes '
          f'{log_brakes}; controller statuses with stale inputs after the kill {len(stale)}; '
          f'goal {goal_id} '
          f'succeeded at {t_end * 1e-9:.3f} s, final tool error {error * 1e3:.2f} mm; max tilt '
          f"{max_tilt:.5f} rad; tipped at {tipped[0]['sim_time'] if tipped else 'never'}")
    assert_not_tipped(probe)
    assert s_stamps[-1] >= t_end + 300_000_000 - 2 * DT_NS
    assert len(after) > 0 and gaps_ms.max() < 20.0
    assert not braked and not log_brakes, (braked[:1], log_brakes)
    assert not stale, stale[0]
    assert error < 5e-3
    assert unexpected_dead(graph) == []


def test_recorder_sigint_mid_goal_gives_a_complete_bag(graph, probe, tmp_path):
    bag = tmp_path / 'bag'
    probe.subscribe('/recorder/status', DiagnosticArray, depth=10000)
    subscribe_all(probe)
    # The recorder subscribes to /joint_states once it has discovered the plant's publisher;
    # the controller comes last, so the lockstep plant holds t = 0 (re-published every 0.5 s)
    # until the recorder has it, and the bag holds the run from its first state.
    specs = start_run(graph, realtime=False, record=str(bag), extra={'recorder': RECORDER},
                      skip=('controller',))

    def recorded(topic='/joint_states'):
        msgs = probe.messages.get('/recorder/status') or []
        if not msgs:
            return 0
        values = {kv.key: kv.value for kv in msgs[-1].status[0].values}
        return int(values.get(f'count {topic}', 0))
    assert probe.spin_until(lambda: recorded() > 0, 60), graph.nodes['recorder'].log_text()
    spec = next(s for s in specs if s.executable == 'controller')
    graph.start(spec.executable, params=spec.params, params_files=spec.params_files)
    start = hold_reference(probe)
    goal_id = send_goal(probe, start, (0.2, 0.0, 0.0))
    wait_sim(probe, graph, sim_now(probe) + 300_000_000, timeout=120)
    t_signal = sim_now(probe)
    assert kill(graph.nodes['recorder'], sig=signal.SIGINT, timeout=30) == 0
    st = wait_status(probe, '/trajectory_status',
                     lambda s: s['goal_id'] == goal_id and s['state'] != 'executing', 240)

    reader = BagReader(bag)
    assert reader.warnings == [] and reader.has_summary and (bag / 'metadata.yaml').exists()
    stamps, logs = bag_stamps(reader)
    distinct = sorted(set(stamps))
    last = distinct[-1]
    # the plant's count: its status at the bag's last state says how many steps it had made
    plant_steps = {int(float(s['sim_time']) * 1e9): int(s['steps']) for s in plant_statuses(probe)}
    probe_stamps = [ns(m) for m in probe.messages['/joint_states']]
    first_probe = min(probe_stamps)
    window = sorted(s for s in probe_stamps if first_probe < s <= last)
    in_bag = sorted(s for s in stamps if first_probe < s <= last)
    print(f'recorder SIGINTed at sim {t_signal * 1e-9:.3f} s (goal {goal_id} executing; it then '
          f"{st['state']}): bag /joint_states {len(stamps)} messages, {len(distinct)} distinct "
          f'stamps 0 .. {last * 1e-9:.3f} s = {last // DT_NS + 1} states the plant published '
          f'up to there; last {(t_signal - last) * 1e-6:.1f} ms before the signal; the probe '
          f'received {len(window)} in ({first_probe * 1e-9:.3f}, {last * 1e-9:.3f}] s, the bag '
          f'holds {len(in_bag)} of them; bag total {sum(reader.message_counts().values())} '
          f'messages on {len(reader.topics())} topics')
    assert distinct[0] == 0 and distinct == list(range(0, last + DT_NS, DT_NS))
    assert len(distinct) == last // DT_NS + 1
    if last in plant_steps:
        assert plant_steps[last] + 1 == len(distinct)
    assert in_bag == window                       # the same messages, repeats included
    assert logs == sorted(logs)
    assert last >= t_signal - FLUSH_NS            # it recorded up to (about) the signal
    assert st['state'] == 'succeeded', st
    assert not [s for s in plant_statuses(probe) if s['braking'] == 'true']
    assert_not_tipped(probe)
    assert unexpected_dead(graph) == []
