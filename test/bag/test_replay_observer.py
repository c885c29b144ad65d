"""Replaying a recorded run into the ZMP observer reproduces the recorded /zmp (issue 6).

One short real run (lockstep graph of graph.py with the recorder, a 5 cm goal, 1 s of sim time)
is recorded once for the module. Its /joint_states and /odom are then played in lockstep
(player ``lockstep: true``: one state, wait for its /zmp, the next) into a fresh zmp_observer
process: with the run's parameters every recorded /zmp, /zmp/classic and /com comes back, per
stamp, as the same floats; with another DOB cut-off /zmp differs (the re-run computes) while
the DOB-free outputs stay identical.
"""
from __future__ import annotations

import os
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Transform
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.bag.reader import BagReader
from zmp_mm_control.graph import GraphOptions, gate_without, node_specs
from zmp_mm_control.launch import DomainLease, ProcessGraph
from zmp_mm_control.ros.common import stamp_to_ns

DURATION = 1.0                            # [s sim time] of the recorded run
END_NS = int(round(DURATION * 1e9))
GOAL_OFFSET = (0.05, 0.0, 0.0)            # [m, odom] the tool 5 cm ahead
OUTPUTS = ('/zmp', '/zmp/classic', '/com')
STATE_TOPICS = ['/joint_states', '/odom']


def _values(msg) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


def _goal(start: Transform) -> MultiDOFJointTrajectory:
    goal = MultiDOFJointTrajectory()
    goal.header.frame_id = 'odom'
    goal.joint_names = ['ee_link']
    point = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x = start.translation.x + GOAL_OFFSET[0]
    tf.translation.y = start.translation.y + GOAL_OFFSET[1]
    tf.translation.z = start.translation.z + GOAL_OFFSET[2]
    tf.rotation = start.rotation
    point.transforms = [tf]
    goal.points = [point]
    return goal


def _logs(graph) -> str:
    return '\n'.join(f'--- {n.name}:\n{n.log_text()[-2000:]}' for n in graph.nodes.values())


@pytest.fixture(scope='module')
def recorded_run(tmp_path_factory):
    """Record one short lockstep run; (bag path, the observer's NodeSpec)."""
    from zmp_mm_control.testing import RosProbe

    tmp = tmp_path_factory.mktemp('recorded_run')
    bag = tmp / 'bag'
    specs = {s.executable: s for s in gate_without(node_specs(
        GraphOptions(scenario='paper', record=str(bag), duration=DURATION)), ('controller',))}
    lease = DomainLease()
    graph = ProcessGraph(lease.domain_id, tmp / 'logs')
    probe = RosProbe(lease.domain_id, name=f'record_probe_{os.getpid()}')
    try:
        probe.subscribe('/planned_path', Path, depth=10, latched=True)
        probe.subscribe('/trajectory_status', DiagnosticArray, depth=100, latched=True)
        probe.subscribe('/recorder/status', DiagnosticArray, depth=100)
        probe.subscribe('/clock', Clock, depth=10000)

        def start(name):
            s = specs[name]
            graph.start(s.executable, params=s.params, params_files=s.params_files)
        # The recorder first (stopped last); the controller only once the recorder has the
        # plant's first state and the observer's answer to it: the plant holds that state
        # (re-published every 0.5 s) until the controller commands, so the bag holds the run
        # from its first state and the observer's history is the bag's.
        for name in ('recorder', 'plant', 'zmp_observer', 'trajectory_generator'):
            start(name)
        # the generator's hold path (latched): it has the plant's first state and knows the
        # tool's pose; the goal is sent from there (the controller's /reference comes later)
        assert probe.spin_until(lambda: probe.messages['/planned_path'] or graph.dead(), 90), \
            _logs(graph)
        assert not graph.dead(), _logs(graph)
        pose = probe.messages['/planned_path'][-1].poses[0].pose
        hold = Transform()
        hold.translation.x, hold.translation.y, hold.translation.z = (
            pose.position.x, pose.position.y, pose.position.z)
        hold.rotation = pose.orientation
        goal_pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
        assert probe.wait_matched(goal_pub, readers=2, timeout=30)   # generator and recorder
        goal_pub.publish(_goal(hold))

        def accepted():
            states = [_values(m).get('state') for m in probe.messages['/trajectory_status']]
            assert 'rejected' not in states, probe.messages['/trajectory_status'][-1]
            return 'accepted' in states or 'executing' in states
        assert probe.spin_until(accepted, 30), _logs(graph)

        def recorder_ready():
            msgs = probe.messages['/recorder/status']
            if not msgs:
                return False
            v = _values(msgs[-1])
            return all(int(v.get(f'count {t}', 0)) > 0 for t in STATE_TOPICS + list(OUTPUTS))
        assert probe.spin_until(recorder_ready, 60), _logs(graph)
        start('controller')

        def sim_end():
            clock = probe.messages['/clock']
            return bool(clock) and stamp_to_ns(clock[-1].clock) >= END_NS
        assert probe.spin_until(lambda: sim_end() or graph.dead(), 120), _logs(graph)
        assert not graph.dead(), _logs(graph)
        probe.spin_for(0.5)  # the last state's answers reach the recorder
    finally:
        codes = graph.stop(timeout=10.0)   # reverse start order: the recorder last
        probe.close()
        lease.release()
    assert codes.get('recorder') == 0, codes
    assert (bag / 'metadata.yaml').exists(), codes
    return bag, specs['zmp_observer']


def _recorded(bag) -> tuple[set, dict]:
    """(state stamps with both /joint_states and /odom, {topic: {stamp: xyz}}) of the bag;
    a repeated stamp (the lockstep plant's re-publication, answered again) says the same."""
    seen = {t: set() for t in STATE_TOPICS}
    out = {t: {} for t in OUTPUTS}
    for topic, _log_ns, msg in BagReader(bag).messages(STATE_TOPICS + list(OUTPUTS)):
        ns = stamp_to_ns(msg.header.stamp)
        if topic in seen:
            seen[topic].add(ns)
            continue
        p = (msg.point.x, msg.point.y, msg.point.z)
        assert out[topic].setdefault(ns, p) == p, (topic, ns)
    return seen['/joint_states'] & seen['/odom'], out


def _replay(graph, probe, bag, observer_spec, overrides: dict | None = None) -> dict:
    """Play the bag's states in lockstep into a fresh zmp_observer; {topic: {stamp: xyz}}."""
    subs = [probe.subscribe(topic, PointStamped, depth=100000) for topic in OUTPUTS]
    observer = graph.start('zmp_observer', params={**observer_spec.params, **(overrides or {})},
                           params_files=observer_spec.params_files)
    # the observer is up and the probe hears it (volatile topics: what goes before is lost)
    assert probe.spin_until(lambda: ('ready:' in observer.log_text()
                                     and all(s.get_publisher_count() > 0 for s in subs))
                            or not observer.alive(), 90), observer.log_text()
    assert observer.alive(), observer.log_text()
    player = graph.start('player', params={
        'bag': str(bag), 'topics': STATE_TOPICS, 'lockstep': True, 'lockstep_topic': '/zmp',
        'lockstep_timeout': 10.0, 'linger': 0.5})
    assert probe.spin_until(lambda: not player.alive(), 120), _logs(graph)
    assert player.popen.returncode == 0, player.log_text()
    probe.spin_for(0.5)
    assert observer.alive(), observer.log_text()
    log = player.log_text()
    assert ' 0 unanswered, 0 incomplete' in log, log
    out = {t: {} for t in OUTPUTS}
    for topic in OUTPUTS:
        for msg in probe.messages[topic]:
            ns = stamp_to_ns(msg.header.stamp)
            p = (msg.point.x, msg.point.y, msg.point.z)
            assert out[topic].setdefault(ns, p) == p, (topic, ns)  # an answer again: the same
    return out


def _max_diff(a: dict, b: dict, stamps) -> float:
    x, y = (np.array([d[s] for s in stamps]) for d in (a, b))
    return float(np.max(np.abs(x - y)))


def test_lockstep_replay_reproduces_the_recorded_zmp(graph, probe, recorded_run):
    bag, observer_spec = recorded_run
    states, recorded = _recorded(bag)
    zmp_stamps = sorted(recorded['/zmp'])
    # the run: 1 s at 1 kHz, recorded from its first state (the observer's first answer)
    assert len(states) >= END_NS // 1_000_000, len(states)
    assert zmp_stamps[0] == min(states) and zmp_stamps[-1] >= END_NS - 1_000_000
    assert set(zmp_stamps) <= states, 'a recorded /zmp without its state in the bag'
    replayed = _replay(graph, probe, bag, observer_spec)
    for topic in OUTPUTS:
        rec, rep = recorded[topic], replayed[topic]
        missing = sorted(set(rec) - set(rep))
        assert not missing, \
            f'{topic}: {len(missing)} recorded stamps not re-computed: {missing[:5]}'
        assert set(rep) == set(rec), f'{topic}: re-computed stamps the run did not answer'
        stamps = sorted(rec)
        diff = _max_diff(rec, rep, stamps)
        print(f'{topic}: {len(stamps)} stamps compared, max |difference| {diff:.3g} m')
        assert diff == 0.0, f'{topic}: max difference {diff} m'
    # and the run was not trivial: the ZMP moved while the arm reached for the goal
    zmp = np.array([recorded['/zmp'][s] for s in zmp_stamps])
    assert np.ptp(zmp[:, 0]) > 1e-3, np.ptp(zmp[:, 0])


def test_replay_with_another_dob_cutoff_computes_another_zmp(graph, probe, recorded_run):
    bag, observer_spec = recorded_run
    _, recorded = _recorded(bag)
    cutoff = 0.3 * float(observer_spec.params.get('dob_cutoff', 100.0))
    replayed = _replay(graph, probe, bag, observer_spec, {'dob_cutoff': cutoff})
    stamps = sorted(recorded['/zmp'])
    assert set(replayed['/zmp']) == set(stamps)
    diff = _max_diff(recorded['/zmp'], replayed['/zmp'], stamps)
    print(f'/zmp with dob_cutoff {cutoff}: {len(stamps)} stamps, max |difference| {diff:.3g} m')
    assert diff > 1e-4, diff
    # what the DOB does not enter is the same floats: the inputs were the recorded ones
    for topic in ('/zmp/classic', '/com'):
        assert _max_diff(recorded[topic], replayed[topic], sorted(recorded[topic])) == 0.0


# -- the player's lockstep mode in-process, on a hand-made bag -------------------------------
def _stamped(cls, t_ns: int):
    msg = cls()
    msg.header.stamp.sec, msg.header.stamp.nanosec = t_ns // 10**9, t_ns % 10**9
    return msg


def _lockstep_bag(path):
    """States 1..4 ms; file order with a repeated state (a lockstep plant's re-publication),
    two states interleaved (a realtime recording) and a last state without /odom."""
    from bag_helpers import exact_cdr
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from zmp_mm_control.bag.types import default_qos_dict
    from zmp_mm_control.bag.writer import BagWriter

    ms = 1_000_000
    js = lambda t: exact_cdr(_stamped(JointState, t), 'sensor_msgs/msg/JointState')  # noqa
    od = lambda t: exact_cdr(_stamped(Odometry, t), 'nav_msgs/msg/Odometry')  # noqa
    with BagWriter(path) as bag:
        bag.add_topic('/robot_description', 'std_msgs/msg/String',
                      [default_qos_dict(transient_local=True, depth=1)])
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [default_qos_dict()])
        bag.add_topic('/odom', 'nav_msgs/msg/Odometry', [default_qos_dict()])
        bag.write('/robot_description', ms, exact_cdr(String(data='<robot/>'),
                                                      'std_msgs/msg/String'))
        records = ((1, '/joint_states', js(1 * ms)), (1, '/odom', od(1 * ms)),
                   (2, '/joint_states', js(1 * ms)), (2, '/odom', od(1 * ms)),
                   (3, '/joint_states', js(3 * ms)), (3, '/joint_states', js(2 * ms)),
                   (3, '/odom', od(2 * ms)), (4, '/odom', od(3 * ms)),
                   (5, '/joint_states', js(4 * ms)))
        for log, topic, data in records:
            bag.write(topic, log * ms, data)
    return path


def _in_process_player(context, **params):
    from rclpy.parameter import Parameter

    from zmp_mm_control.nodes.player import Player
    return Player(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])


def test_lockstep_plays_state_by_state_in_stamp_order(ros_domain, tmp_path):
    import threading

    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from zmp_mm_control.ros.common import STATE_QOS

    bag = _lockstep_bag(tmp_path / 'bag')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        echo = rclpy.create_node('echo', context=ctx)
        got, clock, seen = [], [], {}
        answer = echo.create_publisher(PointStamped, '/zmp', STATE_QOS)

        def on_state(msg, topic):
            t = stamp_to_ns(msg.header.stamp)
            got.append((topic, t))
            seen.setdefault(t, set()).add(topic)
            if len(seen[t]) == 2 and t != 2_000_000:   # the state of 2 ms is never answered
                answer.publish(_stamped(PointStamped, t))
        echo.create_subscription(JointState, '/joint_states',
                                 lambda m: on_state(m, '/joint_states'), STATE_QOS)
        echo.create_subscription(Odometry, '/odom', lambda m: on_state(m, '/odom'), STATE_QOS)
        echo.create_subscription(Clock, '/clock', lambda m: clock.append(stamp_to_ns(m.clock)),
                                 STATE_QOS)
        player = _in_process_player(ctx, bag=str(bag), topics=STATE_TOPICS, lockstep=True,
                                    lockstep_timeout=1.2, linger=0.2)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(echo)
        executor.add_node(player)
        thread = threading.Thread(target=player.run, daemon=True)
        thread.start()
        deadline = time.monotonic() + 30
        while not player.done.is_set() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        assert player.done.is_set()
        ms = 1_000_000
        first = []
        for item in got:
            if item not in first:
                first.append(item)
        assert first == [('/joint_states', 1 * ms), ('/odom', 1 * ms),
                         ('/joint_states', 2 * ms), ('/odom', 2 * ms),
                         ('/joint_states', 3 * ms), ('/odom', 3 * ms),
                         ('/joint_states', 4 * ms)]
        # the unanswered state was re-published every 0.5 s until the 1.2 s timeout
        assert got.count(('/joint_states', 2 * ms)) >= 2, got
        assert player.lockstep_counts == {'states': 4, 'answered': 2, 'unanswered': 1,
                                          'incomplete': 1, 'repeats': 2}
        assert sorted(set(clock)) == [1 * ms, 2 * ms, 3 * ms, 4 * ms]   # /clock = state stamps
        executor.shutdown()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('params, named', [
    ({'lockstep': True, 'loop': True, 'topics': STATE_TOPICS}, 'loop'),
    ({'lockstep': True}, 'topics'),
    ({'lockstep': True, 'topics': ['/robot_description']}, 'topics'),
    ({'lockstep': True, 'topics': STATE_TOPICS, 'lockstep_timeout': 0.0}, 'lockstep_timeout'),
    ({'lockstep': True, 'topics': STATE_TOPICS, 'lockstep_topic': '/odom'}, 'lockstep_topic'),
    ({'lockstep': True, 'topics': STATE_TOPICS, 'lockstep_type': 'std_msgs/msg/String'},
     'lockstep_type'),
    ({'lockstep': True, 'topics': STATE_TOPICS, 'lockstep_type': 'nope/msg/Nope'},
     'lockstep_type'),
])
def test_lockstep_parameters_are_validated(ros_domain, tmp_path, params, named):
    import rclpy
    from rclpy.context import Context

    from zmp_mm_control.nodes.player import ParameterError

    bag = _lockstep_bag(tmp_path / 'bag')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        with pytest.raises(ParameterError, match=f"parameter '{named}'"):
            _in_process_player(ctx, bag=str(bag), **params)
    finally:
        rclpy.try_shutdown(context=ctx)
