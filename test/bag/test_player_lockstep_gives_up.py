"""A lockstep replay with nothing answering ends, with a clear error and exit 1 (not 5 s per
state and exit 0: hours for a 16 s bag)."""
from __future__ import annotations

from bag_helpers import exact_cdr, wait_exit
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from zmp_mm_control.bag.types import default_qos_dict
from zmp_mm_control.bag.writer import BagWriter

STATES = 200        # at the old 5 s per state: over 16 minutes
DT = 1_000_000      # [ns]


def _bag(path):
    with BagWriter(path) as bag:
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [default_qos_dict()])
        bag.add_topic('/odom', 'nav_msgs/msg/Odometry', [default_qos_dict()])
        for k in range(1, STATES + 1):
            t = k * DT
            js = JointState(name=['j'], position=[float(k)])
            od = Odometry()
            for msg in (js, od):
                msg.header.stamp.sec, msg.header.stamp.nanosec = t // 10**9, t % 10**9
            bag.write('/joint_states', t, exact_cdr(js, 'sensor_msgs/msg/JointState'))
            bag.write('/odom', t, exact_cdr(od, 'nav_msgs/msg/Odometry'))
    return path


def _player(graph, bag, name, **params):
    return graph.start('player', name=name, params={
        'bag': str(bag), 'topics': ['/joint_states', '/odom'], 'lockstep': True,
        'lockstep_timeout': 0.5, 'lockstep_match_timeout': 2.0, 'linger': 0.0, **params})


def test_no_answer_publisher_ends_the_replay_with_exit_1(graph, tmp_path):
    player = _player(graph, _bag(tmp_path / 'bag'), 'player_alone')
    code = wait_exit(player, 90)       # a hang guard, far above the bounded wait (2 s)
    log = player.log_text()
    assert code == 1, f'exit {code}\n{log[-3000:]}'
    assert 'lockstep: giving up: no node publishes /zmp' in log, log[-3000:]
    assert 'Traceback' not in log, log


def test_a_silent_answer_publisher_ends_the_replay_with_exit_1(graph, probe, tmp_path):
    probe.publisher('/zmp', PointStamped)      # matched, but never answers
    player = _player(graph, _bag(tmp_path / 'bag'), 'player_unanswered',
                     lockstep_max_unanswered=3, lockstep_match_timeout=20.0)
    code = wait_exit(player, 120)     # bounded: <= 20 s match + 3 x 0.5 s; a hang guard only
    log = player.log_text()
    assert code == 1, f'exit {code}\n{log[-3000:]}'
    assert '3 states in a row without an answer on /zmp' in log, log[-3000:]
    assert 'lockstep: 3 states, 0 answered, 3 unanswered' in log, log[-3000:]
