"""Composed mode (zmp_mm_control/nodes/composed.py): every node in one process, one executor.

Same graph (graph.node_specs), same parameters, same topics as separate processes; in lockstep
the /joint_states stream is identical, message for message, per stamp.
"""
import signal

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from zmp_mm_control.graph import GraphOptions, composed_args, node_specs, start_graph
from zmp_mm_control.nodes.composed import ProtocolError, split_argv
from zmp_mm_control.ros.common import stamp_to_ns

DURATION = 1.5          # [s sim time] of each lockstep run: long enough to outlast discovery
END_NS = int(round(DURATION * 1e9))


def run_and_collect(graph, probe, composed: bool) -> dict:
    """Start the graph (paper scenario, lockstep, plant stops at DURATION), collect
    /joint_states until its last stamp, stop; {stamp ns: (names, position, velocity, effort)}."""
    topic = '/joint_states'
    probe.spin_for(1.0)           # what a previous run still had in flight
    probe.messages[topic] = []
    # the plant holds its first state until the probe subscribes: both runs seen from t = 0
    start_graph(graph, GraphOptions(scenario='paper', duration=DURATION, composed=composed,
                                    extra={'plant': {'start_after_subscribers':
                                                     probe.node.get_name()}}))
    done = probe.spin_until(lambda: any(stamp_to_ns(m.header.stamp) >= END_NS
                                        for m in probe.messages[topic][-3:]), 240)
    logs = {n.name: n.log_text()[-3000:] for n in graph.nodes.values()}
    codes = graph.stop(timeout=10.0)
    assert done, f'the plant did not reach {DURATION} s: {logs}'
    assert all(c == 0 for c in codes.values()), (codes, logs)
    graph.nodes.clear()
    out = {}
    for m in probe.messages[topic]:
        value = (tuple(m.name), np.array(m.position), np.array(m.velocity),
                 np.array(m.effort))
        ns = stamp_to_ns(m.header.stamp)
        if ns in out:   # a lockstep re-publication says the same again
            assert all(np.array_equal(a, b) for a, b in zip(out[ns][1:], value[1:], strict=False))
        out[ns] = value
    return out


def test_composed_and_separate_processes_give_identical_joint_states(graph, probe):
    probe.subscribe('/joint_states', JointState, depth=5000)
    separate = run_and_collect(graph, probe, composed=False)
    composed = run_and_collect(graph, probe, composed=True)
    # The start gate makes the probe see both runs from the first state: every stamp.
    common = sorted(set(separate) & set(composed))
    steps = END_NS // 1_000_000 + 1
    assert len(separate) == len(composed) == len(common) == steps, \
        (len(separate), len(composed), len(common))
    assert common[0] == 0
    assert common[-1] == END_NS
    for ns in common:
        a, b = separate[ns], composed[ns]
        assert a[0] == b[0]
        for what, x, y in zip(('position', 'velocity', 'effort'), a[1:], b[1:], strict=False):
            assert np.array_equal(x, y), f'{what} differs at {ns} ns: {x} vs {y}'
    # and the robot did move under control (the effort is not a constant hold)
    efforts = np.array([composed[ns][3] for ns in common])
    assert np.ptp(efforts[:, :7], axis=0).max() > 0


def test_composed_stops_cleanly_on_sigint(graph, probe, tmp_path):
    probe.subscribe('/clock', Clock)
    bag = tmp_path / 'bag'
    start_graph(graph, GraphOptions(scenario='paper', record=str(bag), composed=True))
    node = graph.nodes['composed']
    assert probe.spin_until(lambda: len(probe.messages['/clock']) > 50, 120), node.log_text()
    node.send(signal.SIGINT)
    node.popen.wait(timeout=30)
    log = node.log_text()
    assert node.popen.returncode == 0, log
    assert 'Traceback' not in log, log
    assert (bag / 'metadata.yaml').exists(), log      # the recorder closed its bag


def test_composed_args_are_the_separate_processes_ros_args():
    specs = node_specs(GraphOptions(scenario='paper', duration=1.0))
    options, global_args, nodes = split_argv(composed_args(specs) + ['--ros-args'])
    assert options == [] and global_args == []
    assert [n for n, _ in nodes] == [s.executable for s in specs]
    plant = dict(nodes)['plant']
    assert plant[0] == '--ros-args' and '--params-file' in plant
    assert 'duration:=1.0' in plant and plant[-1] != '--ros-args'
    with pytest.raises(ProtocolError):
        split_argv(['--node', 'nope'])
    with pytest.raises(ProtocolError):
        split_argv(['--ros-args'])
