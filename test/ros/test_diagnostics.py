"""/diagnostics: every node's status mirrored as the aggregator convention wants it.

In-process: names ``<node>: <what>``, hardware_id, level kept, throttled to one array per
period except on a level change, repeated when the node says nothing. Through the composed
graph (recorder, plant, observer, generator, controller): each node's status arrives on
/diagnostics with a meaningful level.
"""
import math
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Transform
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.graph import GraphOptions, start_graph
from zmp_mm_control.ros.diagnostics import DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC, Diagnostics

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def _array(level, name='thing', hardware_id=''):
    st = DiagnosticStatus(level=level, name=name, message='m', hardware_id=hardware_id,
                          values=[KeyValue(key='k', value='v')])
    return DiagnosticArray(status=[st])


def test_diagnostics_names_levels_throttle_and_repeat(ros_domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = rclpy.create_node('diag_node', context=context, start_parameter_services=False)
        got = []
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, got.append,
                                 DIAGNOSTICS_QOS)
        diag = Diagnostics(node, 'physics', 'pybullet', period=0.5)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)

        def spin(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)

        deadline = time.monotonic() + 10
        while node.count_subscribers(DIAGNOSTICS_TOPIC) < 1 and time.monotonic() < deadline:
            spin(0.05)
        own = _array(OK)
        diag.publish(own)
        diag.publish(_array(OK))       # same level within the period: held back
        diag.publish(_array(ERROR))    # a level change: at once
        deadline = time.monotonic() + 10
        while len(got) < 2 and time.monotonic() < deadline:
            spin(0.02)
        # the second OK was held back: the ERROR is the second array to arrive
        assert [a.status[0].level for a in got[:2]] == [OK, ERROR]
        st = got[0].status[0]
        assert st.name == 'diag_node: physics'
        assert st.hardware_id == 'pybullet' and st.message == 'm'
        assert [(kv.key, kv.value) for kv in st.values] == [('k', 'v')]
        assert own.status[0].name == 'thing'          # the node's own array is untouched
        n = len(got)
        spin(1.6)                                     # nothing new: repeated every period
        assert len(got) - n >= 2
        assert all(a.status[0].level == ERROR for a in got[n:])
        kept = _array(WARN, name='diag_node: input', hardware_id='observer')
        diag.publish(kept)             # WARN after ERROR: a level change, at once
        deadline = time.monotonic() + 10
        while got[-1].status[0].level != WARN and time.monotonic() < deadline:
            spin(0.02)
        assert got[-1].status[0].level == WARN
        assert got[-1].status[0].name == 'diag_node: input'
        assert got[-1].status[0].hardware_id == 'observer'
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_every_node_of_the_graph_reports_on_diagnostics(graph, probe, tmp_path):
    probe.subscribe(DIAGNOSTICS_TOPIC, DiagnosticArray, depth=1000)
    start_graph(graph, GraphOptions(scenario='paper', record=str(tmp_path / 'bag'),
                                    composed=True, duration=1.0))
    want = {'recorder: recording', 'plant: physics', 'zmp_observer: input',
            'trajectory_generator: goal', 'controller: control loop'}
    # the generator reports on goals: a goal with a NaN position is rejected (ERROR)
    goals = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
    bad = MultiDOFJointTrajectory(joint_names=['ee_link'])
    bad.header.frame_id = 'odom'
    bad.points = [MultiDOFJointTrajectoryPoint(transforms=[Transform()])]
    bad.points[0].transforms[0].translation.x = math.nan
    bad.points[0].transforms[0].rotation.w = 1.0

    def seen():
        return {st.name: st for a in probe.messages[DIAGNOSTICS_TOPIC] for st in a.status}

    def done():
        if 'trajectory_generator: goal' not in seen() and goals.get_subscription_count():
            goals.publish(bad)
        return want <= set(seen()) and seen()['plant: physics'].message.startswith('finished')
    ok = probe.spin_until(done, 240)
    logs = {n.name: n.log_text()[-2000:] for n in graph.nodes.values()}
    assert ok, (sorted(seen()), logs)
    statuses = seen()
    assert all(statuses[name].hardware_id for name in want)
    # the run ends as the plant's duration is reached: OK, not braked or tipped
    assert statuses['plant: physics'].level == OK, statuses['plant: physics'].message
    assert statuses['recorder: recording'].level == OK
    goal = statuses['trajectory_generator: goal']
    assert goal.level == ERROR and goal.message.startswith('rejected'), goal.message
    levels = {st.level for a in probe.messages[DIAGNOSTICS_TOPIC] for st in a.status
              if st.name == 'controller: control loop'}
    assert levels <= {OK, WARN, ERROR} and OK in levels
