"""The player publishes a bag's messages in order, with /clock from the log times."""
from __future__ import annotations

import time

from bag_helpers import exact_cdr, stamp_ns, wait_exit
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from zmp_mm_control.bag.types import default_qos_dict
from zmp_mm_control.bag.writer import BagWriter
from zmp_mm_control.nodes.player import schedule

T0 = 10 * 10**9  # [ns] the bag starts at 10 s of sim time
DT = 10 * 10**6  # [ns] 100 Hz


def _bag(path):
    with BagWriter(path) as bag:
        bag.add_topic('/robot_description', 'std_msgs/msg/String',
                      [default_qos_dict(transient_local=True, depth=1)])
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [default_qos_dict()])
        bag.add_topic('/odom', 'nav_msgs/msg/Odometry', [default_qos_dict()])
        bag.write('/robot_description', T0, exact_cdr(String(data='<robot/>'),
                                                      'std_msgs/msg/String'))
        for k in range(100):  # 1 s
            t = T0 + k * DT
            js = JointState(name=['j'], position=[float(k)])
            js.header.stamp.sec, js.header.stamp.nanosec = t // 10**9, t % 10**9
            bag.write('/joint_states', t, exact_cdr(js, 'sensor_msgs/msg/JointState'))
            bag.write('/odom', t, exact_cdr(Odometry(), 'nav_msgs/msg/Odometry'))
    return path


def test_schedule_scales_log_time_by_rate():
    assert schedule(T0 + 10**9, T0, 1.0) == 1.0
    assert schedule(T0 + 10**9, T0, 4.0) == 0.25
    assert schedule(T0 + 3 * 10**8, T0 + 10**8, 0.5) == 0.4


def test_player_timing_clock_selection_and_offset(graph, probe, tmp_path):
    bag = _bag(tmp_path / 'bag')
    probe.subscribe('/joint_states', JointState)
    probe.subscribe('/odom', Odometry)
    probe.subscribe('/clock', Clock)
    rate, offset = 0.5, 0.5  # half speed, skip the first 0.5 s
    started = time.monotonic()
    player = graph.start('player', params={
        'bag': str(bag), 'rate': rate, 'start_offset': offset, 'topics': ['/joint_states'],
        'wait_for_subscribers': 2, 'linger': 0.3})
    assert probe.spin_until(lambda: player.popen.poll() is not None, 60), player.log_text()
    probe.spin_for(0.3)
    lifetime = time.monotonic() - started
    assert player.popen.returncode == 0, player.log_text()

    played = [stamp_ns(m.header.stamp) for m in probe.messages['/joint_states']]
    expected = [T0 + k * DT for k in range(50, 100)]
    assert played == expected  # offset respected, order kept, nothing lost
    assert probe.messages['/odom'] == []  # not selected
    clock = [stamp_ns(m.clock) for m in probe.messages['/clock']]
    assert clock == expected  # /clock = log times (sim time is not scaled by the rate)
    # the last message was due (49 * DT) / rate after the first: the run cannot be shorter
    assert lifetime >= 49 * DT / 1e9 / rate


def test_player_republishes_latched_with_recorded_qos(graph, probe, tmp_path):
    bag = _bag(tmp_path / 'bag')
    player = graph.start('player', params={
        'bag': str(bag), 'rate': 4.0, 'topics': ['/robot_description'], 'linger': 30.0,
        'publish_clock': False})
    time.sleep(1.0)  # subscribe late: only a transient_local offer delivers it now
    probe.subscribe('/robot_description', String, latched=True)
    assert probe.spin_until(lambda: probe.messages['/robot_description'], 20), \
        player.log_text()
    assert probe.messages['/robot_description'][0].data == '<robot/>'
    player.stop()


def test_player_bad_parameters(graph, tmp_path):
    bag = _bag(tmp_path / 'bag')
    cases = {'rate': {'bag': str(bag), 'rate': 0.0},
             'topics': {'bag': str(bag), 'topics': ['/nope']},
             'bag': {'bag': str(tmp_path / 'missing')}}
    nodes = {n: graph.start('player', params=p, name=f'player_{n}') for n, p in cases.items()}
    for name, node in nodes.items():
        assert wait_exit(node, 30) == 2, node.log_text()
        assert f"parameter '{name}'" in node.log_text()
        assert 'Traceback' not in node.log_text()
