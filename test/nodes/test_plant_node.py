"""The plant node as a real process over DDS (isolated domain, localhost discovery); the test
process plays the controller (/joint_commands) and reads every state topic and the status.

Plus two in-process checks: the command validator on plain data, and two PlantNode instances
in one process (composable, no globals) giving identical states for identical commands.
"""
import math

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import InertiaStamped, PointStamped, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from zmp_mm_control.core.model import JOINT_NAMES, parse_urdf
from zmp_mm_control.paths import urdf_path
from zmp_mm_control.ros.common import ns_to_stamp, stamp_to_ns

DT_NS = 1_000_000            # [ns] the default 1 ms step
UP_TIMEOUT = 30.0            # [s wall] generous: shared machines; never a pass/fail on speed


def effort_limits() -> dict:
    urdf = parse_urdf(urdf_path().read_text())
    return {name: urdf.joint(name).effort for name in JOINT_NAMES}


def status_dict(msg: DiagnosticArray) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


class Controller:
    """The test's side of the plant: subscriptions, a /joint_commands publisher, helpers."""

    def __init__(self, probe, topics=('all',)):
        self.probe = probe
        probe.subscribe('/clock', Clock, depth=5000)
        probe.subscribe('/joint_states', JointState, depth=5000)
        probe.subscribe('/plant/status', DiagnosticArray)
        if 'all' in topics:
            probe.subscribe('/odom', Odometry, depth=5000)
            probe.subscribe('/ground_truth/ee_pose', PoseStamped, depth=5000)
            probe.subscribe('/ground_truth/cop', PointStamped, depth=5000)
            probe.subscribe('/robot_description', String, latched=True)
        self.pub = probe.publisher('/joint_commands', JointState, depth=100)
        self.topics = topics

    @property
    def m(self):
        return self.probe.messages

    def connect(self) -> None:
        # every state topic subscribed has delivered (they are discovered one by one)
        states = ['/joint_states'] + (['/odom'] if 'all' in self.topics else [])
        ok = self.probe.spin_until(lambda: all(self.m[t] for t in states)
                                   and self.m['/plant/status']
                                   and self.pub.get_subscription_count() > 0, UP_TIMEOUT)
        assert ok, f'plant did not come up (no {states}, /plant/status or subscriber)'
        self.probe.spin_for(1.0)     # the node's readers match our writers too (volatile)

    def latest_stamp(self) -> int:
        return stamp_to_ns(self.m['/joint_states'][-1].header.stamp)

    def status(self) -> dict:
        return status_dict(self.m['/plant/status'][-1])

    def wait_status(self, predicate, timeout=10.0) -> dict:
        ok = self.probe.spin_until(lambda: self.m['/plant/status']
                                   and predicate(self.status()), timeout)
        assert ok, f'status never satisfied the condition; last: {self.status()}'
        return self.status()

    def send(self, stamp_ns, effort=None, names=JOINT_NAMES, position=()):
        msg = JointState()
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.name = list(names)
        msg.effort = [0.0] * len(names) if effort is None else [float(e) for e in effort]
        msg.position = [float(x) for x in position]
        self.pub.publish(msg)

    def wait_stamp(self, stamp_ns, timeout=10.0) -> JointState:
        ok = self.probe.spin_until(
            lambda: any(stamp_to_ns(m.header.stamp) == stamp_ns
                        for m in self.m['/joint_states'][-5:]), timeout)
        assert ok, f'no /joint_states stamped {stamp_ns} ns; latest {self.latest_stamp()}'
        return next(m for m in reversed(self.m['/joint_states'])
                    if stamp_to_ns(m.header.stamp) == stamp_ns)

    def step(self, effort=None) -> JointState:
        """Answer the current state with `effort`; returns the next state (t_k + dt)."""
        t = self.latest_stamp()
        self.send(t, effort)
        return self.wait_stamp(t + DT_NS)


def test_lockstep_waits_then_steps_once_per_command(graph, probe):
    graph.start('plant', params={'model_errors': 'none'})
    c = Controller(probe)
    c.connect()
    names = list(c.m['/joint_states'][0].name)
    assert names == list(JOINT_NAMES)
    assert probe.spin_until(lambda: c.m['/robot_description'], 10.0)
    assert '<robot' in c.m['/robot_description'][0].data
    assert 'payload_link' not in c.m['/robot_description'][0].data   # nominal, not the true one

    # No commands: 1.5 s of wall time, and the sim time stays at t0 = 0 while it is said again.
    probe.spin_for(1.5)
    assert {stamp_to_ns(m.clock) for m in c.m['/clock']} == {0}
    assert {stamp_to_ns(m.header.stamp) for m in c.m['/joint_states']} == {0}
    assert len(c.m['/joint_states']) >= 2, 'waiting state not re-published for late joiners'
    st = c.status()
    assert st['mode'] == 'lockstep' and st['steps'] == '0' and st['braking'] == 'false'

    # Each answered state advances the sim time by exactly dt.
    n_before = len(c.m['/clock'])
    for k in range(1, 31):
        js = c.step()
        assert stamp_to_ns(js.header.stamp) == k * DT_NS
    clock = [stamp_to_ns(m.clock) for m in c.m['/clock'][n_before:]]
    assert sorted(set(clock)) == [k * DT_NS for k in range(1, 31)]
    st = c.wait_status(lambda s: s['steps'] == '30')
    assert st['sim_time'] == '0.030000000' and st['commands_accepted'] == '30'
    assert st['tipped'] == 'false' and st['stale_commands'] == '0'

    # Every state topic describes the same instants: same stamps as /joint_states.
    probe.spin_until(lambda: all(stamp_to_ns(c.m[t][-1].header.stamp) == 30 * DT_NS
                                 for t in ('/odom', '/ground_truth/ee_pose',
                                           '/ground_truth/cop')), 5.0)
    od = c.m['/odom'][-1]
    assert od.header.frame_id == 'odom' and od.child_frame_id == 'base_link'
    for topic in ('/odom', '/ground_truth/ee_pose', '/ground_truth/cop'):
        assert stamp_to_ns(c.m[topic][-1].header.stamp) == 30 * DT_NS, topic
    q = od.pose.pose.orientation
    assert abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) < 1e-9
    ee = c.m['/ground_truth/ee_pose'][-1].pose.position
    assert 0.3 < ee.z < 2.0              # the tool point is above the ground, [m]
    cop = c.m['/ground_truth/cop'][-1].point
    assert math.isfinite(cop.x) and abs(cop.z) < 1e-3   # resting on the ground: a CoP exists
    assert graph.dead() == []


def test_lockstep_start_gate_holds_the_first_state_until_the_named_node_subscribes(graph,
                                                                                   probe):
    """start_after_subscribers: no state (so no command, no step) before the named node has
    subscribed to /joint_states; then the run starts at t = 0 like any other."""
    awaited = 'late_viewer, ' + probe.node.get_name()
    graph.start('plant', params={'start_after_subscribers': awaited})
    c = Controller(probe, topics=('joint_states',))
    assert probe.spin_until(lambda: probe.messages['/plant/status'], UP_TIMEOUT)
    probe.spin_for(1.0)
    assert c.status()['steps'] == '0'
    assert c.m['/plant/status'][-1].status[0].message == 'waiting for subscribers: late_viewer'
    assert c.m['/joint_states'] == [] and c.m['/clock'] == []
    c.send(0)                           # a command before any state: refused as stale
    assert c.wait_status(lambda s: s['stale_commands'] == '1')['steps'] == '0'

    viewer = rclpy.create_node('late_viewer', context=probe.context)
    try:
        viewer.create_subscription(JointState, '/joint_states', lambda m: None, 10)
        assert probe.spin_until(lambda: c.m['/joint_states'], UP_TIMEOUT), 'gate never opened'
        assert stamp_to_ns(c.m['/joint_states'][0].header.stamp) == 0
        for k in range(1, 4):
            assert stamp_to_ns(c.step().header.stamp) == k * DT_NS
    finally:
        viewer.destroy_node()


def test_bad_commands_are_dropped_counted_and_named(graph, probe):
    graph.start('plant')
    c = Controller(probe, topics=())
    c.connect()
    c.step()
    t = c.latest_stamp()
    assert t == DT_NS

    nan = [0.0] * 9
    nan[2] = float('nan')
    c.send(t, nan)
    st = c.wait_status(lambda s: s['commands_rejected'] == '1')
    assert 'arm_joint_3' in st['last_reject_reason'] and 'nan' in st['last_reject_reason']

    c.send(t, [0.0] * 8 + [float('inf')])
    st = c.wait_status(lambda s: s['commands_rejected'] == '2')
    assert 'right_wheel_joint' in st['last_reject_reason']

    c.send(t, names=list(JOINT_NAMES[:8]) + ['bogus_joint'])
    st = c.wait_status(lambda s: s['commands_rejected'] == '3')
    assert 'bogus_joint' in st['last_reject_reason']
    assert 'right_wheel_joint' in st['last_reject_reason']   # ... and which one is missing

    c.send(t, names=JOINT_NAMES[:8])
    st = c.wait_status(lambda s: s['commands_rejected'] == '4')
    assert 'missing' in st['last_reject_reason'] and 'right_wheel_joint' in st['last_reject_reason']

    c.send(t, names=list(JOINT_NAMES[:8]) + ['arm_joint_1'])
    st = c.wait_status(lambda s: s['commands_rejected'] == '5')
    assert 'duplicate' in st['last_reject_reason'] and 'arm_joint_1' in st['last_reject_reason']

    c.send(t, effort=[0.0] * 8)                                # 9 names, 8 efforts
    st = c.wait_status(lambda s: s['commands_rejected'] == '6')
    assert 'effort has 8' in st['last_reject_reason']

    c.send(t, position=[0.0] * 3)                              # 9 names, 3 positions
    st = c.wait_status(lambda s: s['commands_rejected'] == '7')
    assert 'position has 3' in st['last_reject_reason']

    # A stale stamp is not a malformed command: counted separately.
    c.send(t - DT_NS)
    st = c.wait_status(lambda s: s['stale_commands'] == '1')
    assert st['commands_rejected'] == '7' and str(t - DT_NS) in st['last_stale_reason']

    # Nothing of that moved the physics; the node is up; the next valid command is applied,
    # saturated at the URDF limits, and what was applied is what effort reports.
    probe.spin_for(0.3)
    assert max(stamp_to_ns(m.header.stamp) for m in c.m['/joint_states']) == t
    assert graph.dead() == []
    limits = effort_limits()
    effort = [0.0] * 9
    effort[0] = 1e4                                            # arm_joint_1, way beyond
    effort[1] = -1e4
    effort[3] = 0.5 * limits['arm_joint_4']                    # within: passed unchanged
    js = c.step(effort)
    assert js.effort[0] == pytest.approx(limits['arm_joint_1'])
    assert js.effort[1] == pytest.approx(-limits['arm_joint_2'])
    assert js.effort[3] == pytest.approx(0.5 * limits['arm_joint_4'])
    st = c.wait_status(lambda s: s['steps'] == '2')
    assert st['commands_accepted'] == '2' and st['commands_rejected'] == '7'

    # Joint names in another order are fine: matched by name, not by position.
    rev = list(reversed(JOINT_NAMES))
    t = c.latest_stamp()
    c.send(t, effort=[0.0] * 8 + [1e4], names=rev)             # 1e4 on arm_joint_1
    js = c.wait_stamp(t + DT_NS)
    assert js.effort[0] == pytest.approx(limits['arm_joint_1'])
    assert graph.dead() == []


def test_realtime_brakes_without_commands_and_recovers(graph, probe):
    # A long watchdog (sim time) so that a busy test process never trips it by being slow.
    graph.start('plant', params={'mode': 'realtime', 'watchdog_timeout': 0.3})
    c = Controller(probe, topics=())
    c.connect()
    st = c.wait_status(lambda s: float(s['sim_time']) > 0.2)
    assert st['mode'] == 'realtime' and st['braking'] == 'true'
    assert 'no command' in st['braking_reason']
    clock = [stamp_to_ns(m.clock) for m in c.m['/clock']]
    assert clock[-1] > clock[0] and all(b > a for a, b in zip(clock, clock[1:], strict=False))
    assert float(st['real_time_factor']) > 0

    # Fresh commands (stamped with the newest state): the brake is released.
    def answer_until(predicate, timeout):
        answered = set()
        def done():
            t = c.latest_stamp()
            if t not in answered:
                answered.add(t)
                c.send(t)
            return c.m['/plant/status'] and predicate(c.status())
        assert probe.spin_until(done, timeout), f'last status {c.status()}'
        return c.status()
    st = answer_until(lambda s: s['braking'] == 'false', 15.0)
    assert int(st['commands_accepted']) > 0 and st['commands_rejected'] == '0'
    # The robot runs on those commands (zero torque): joint efforts are the commanded zeros
    # (the probe may still be reading states published before the release: answer until then).
    answer_until(lambda s: list(c.m['/joint_states'][-1].effort) == [0.0] * 9, 5.0)

    # Commands stop: after the watchdog (sim time) the robot is braked again, and says why.
    st = c.wait_status(lambda s: s['braking'] == 'true', 15.0)
    assert 'watchdog' in st['braking_reason']
    assert graph.dead() == []


def test_scenario_sets_the_initial_pose_and_duration_ends_the_run(graph, probe, tmp_path):
    arm = [0.1, 0.3, -0.2, 1.0, 0.0, 0.8, 0.0]
    scenario = tmp_path / 'plant_test.yaml'
    scenario.write_text(
        'name: plant_test\n'
        'plant:\n'
        f'  initial_arm_positions: {arm}\n'
        '  initial_base_pose: [0.5, -0.2, 0.4]\n'
        '  model_errors: {payload_mass: 0.5}\n'
        'goal: {waypoints: [{position: [1, 0, 1]}]}\n'   # other sections: not the plant's
        'pushes: []\n')
    graph.start('plant', params={'scenario': str(scenario), 'duration': 0.005})
    c = Controller(probe)
    c.connect()
    js = c.m['/joint_states'][0]
    np.testing.assert_allclose(js.position[:7], arm, atol=2e-3)   # [rad] after braked settling
    od = c.m['/odom'][0].pose.pose
    assert od.position.x == pytest.approx(0.5, abs=5e-3)
    assert od.position.y == pytest.approx(-0.2, abs=5e-3)
    q = od.orientation
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
    assert yaw == pytest.approx(0.4, abs=5e-3)
    assert c.status()['model_errors'] == 'scenario'

    for _ in range(5):
        c.step()
    st = c.wait_status(lambda s: s['finished'] == 'true')
    assert st['steps'] == '5' and st['braking'] == 'true'
    assert 'duration' in st['braking_reason']
    c.send(c.latest_stamp())                  # after the end: no further step
    probe.spin_for(0.5)
    assert max(stamp_to_ns(m.header.stamp) for m in c.m['/joint_states']) == 5 * DT_NS
    assert graph.dead() == []


@pytest.mark.parametrize('params, named', [
    ({'dt': -1.0}, "'dt'"),
    ({'dt': 1}, "'dt'"),                       # an integer for a double: refused, named
    ({'mode': 'foo'}, "'mode'"),
    ({'watchdog_timeout': 0.0}, "'watchdog_timeout'"),
    ({'static_friction': 0.1, 'dynamic_friction': 0.3}, 'dynamic_friction'),
    ({'scenario': 'no_such_scenario'}, "'scenario'"),
])
def test_bad_parameter_exits_non_zero_naming_it(graph, params, named):
    node = graph.start('plant', params=params)
    code = node.popen.wait(timeout=60)
    assert code != 0
    assert named in node.log_text(), node.log_text()


def test_bad_scenario_plant_section_is_refused(graph, tmp_path):
    scenario = tmp_path / 'bad.yaml'
    scenario.write_text('plant:\n  initial_arm_positions: [0, 0, 0]\n  typo_key: 1\n')
    node = graph.start('plant', params={'scenario': str(scenario)})
    assert node.popen.wait(timeout=60) != 0
    log = node.log_text()
    assert "'scenario'" in log and 'typo_key' in log


def test_a_push_moves_the_robot_shows_as_ground_truth_and_a_bad_one_is_dropped(graph, probe):
    """/plant/push at base_link: 100 N forward for push_duration 0.05 s from the next step, on
    the latched /ground_truth/external_wrench from the next state on, zero again after those 50
    steps; the robot (zero torques, free wheels) rolls forward. A payload shows on the latched
    /ground_truth/payload. Bad ones: an unknown frame, a non-finite or too large force, a
    negative mass: dropped, counted, named."""
    graph.start('plant', params={'model_errors': 'none', 'push_duration': 0.05})
    c = Controller(probe, topics=('joint_states',))
    probe.subscribe('/odom', Odometry, depth=5000)
    probe.subscribe('/ground_truth/external_wrench', WrenchStamped, depth=10, latched=True)
    probe.subscribe('/ground_truth/payload', InertiaStamped, latched=True)
    push = probe.publisher('/plant/push', WrenchStamped)
    payload = probe.publisher('/plant/payload', InertiaStamped)
    c.connect()
    assert probe.spin_until(lambda: c.m['/ground_truth/payload'], 10.0)
    assert c.m['/ground_truth/payload'][0].inertia.m == 0.0      # nothing held at t = 0
    assert probe.spin_until(lambda: push.get_subscription_count() > 0
                            and payload.get_subscription_count() > 0, 10.0)

    def wrench(frame, force, torque=(0.0, 0.0, 0.0)):
        msg = WrenchStamped()
        msg.header.frame_id = frame
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = force
        msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = torque
        return msg

    for k, (msg, named) in enumerate([
            (wrench('elbow_link', (10.0, 0.0, 0.0)), "'elbow_link'"),
            (wrench('base_link', (float('nan'), 0.0, 0.0)), 'non-finite'),
            (wrench('ee_link', (0.0, 2e4, 0.0)), 'above 500 N s'),      # 1000 N s in 0.05 s
            (wrench('ee_link', (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), 'torque')], start=1):
        push.publish(msg)
        st = c.wait_status(lambda s, k=k: s['disturbances_rejected'] == str(k))
        assert '/plant/push' in st['last_disturbance_reject_reason']
        assert named in st['last_disturbance_reject_reason'], st['last_disturbance_reject_reason']
    bad = InertiaStamped()
    bad.header.frame_id, bad.inertia.m = 'ee_link', -1.0
    payload.publish(bad)
    st = c.wait_status(lambda s: s['disturbances_rejected'] == '5')
    assert 'payload.mass' in st['last_disturbance_reject_reason']
    assert st['pushes'] == '0' and st['payloads'] == '0' and st['steps'] == '0'

    for _ in range(10):
        c.step()
    x0 = c.m['/odom'][-1].pose.pose.position.x
    start = c.latest_stamp()
    push.publish(wrench('base_link', (100.0, 0.0, 0.0)))
    held = InertiaStamped()
    held.header.frame_id, held.inertia.m, held.inertia.com.z = 'ee_link', 2.0, 0.05
    payload.publish(held)
    c.wait_status(lambda s: s['pushes'] == '1' and s['payloads'] == '1')
    for _ in range(200):
        c.step()
    probe.spin_until(lambda: len(c.m['/ground_truth/external_wrench']) >= 3, 5.0)
    wrenches = c.m['/ground_truth/external_wrench']
    changes = [((stamp_to_ns(m.header.stamp) - start) // DT_NS, m.header.frame_id,
                m.wrench.force.x) for m in wrenches]
    # on change: zero at t = 0, 100 N from the next step, zero again after the 50 steps
    assert stamp_to_ns(wrenches[0].header.stamp) == 0 and wrenches[0].wrench.force.x == 0.0
    assert changes[1:] == [(1, 'base_link', pytest.approx(100.0)), (51, 'base_link', 0.0)], \
        changes
    od = c.m['/odom'][-1]
    print(f'after the push: v {od.twist.twist.linear.x:.4f} m/s, rolled '
          f'{(od.pose.pose.position.x - x0) * 1e3:.1f} mm')
    # 5 N s on 44 kg with free wheels: about 0.1 m/s; 0.2 s later it has rolled ~2 cm
    assert od.twist.twist.linear.x > 0.05, od.twist.twist.linear
    assert od.pose.pose.position.x - x0 > 0.01
    assert probe.spin_until(lambda: c.m['/ground_truth/payload'][-1].inertia.m == 2.0, 5.0)
    gt = c.m['/ground_truth/payload'][-1]
    assert gt.header.frame_id == 'ee_link' and gt.inertia.com.z == pytest.approx(0.05)
    assert stamp_to_ns(gt.header.stamp) == start + DT_NS    # held from the next step on
    st = c.wait_status(lambda s: s['steps'] == '210')
    assert st['disturbances_rejected'] == '5' and st['payload_mass'] == '2'
    assert st['tipped'] == 'false'
    assert graph.dead() == []


# --- in-process ----------------------------------------------------------------------------
def test_command_check_on_plain_data():
    from zmp_mm_control.nodes.plant import CommandCheck
    check = CommandCheck()
    effort, reason = check.check(list(JOINT_NAMES), [float(i) for i in range(9)])
    assert reason is None and list(effort) == list(range(9))
    effort, reason = check.check(list(reversed(JOINT_NAMES)), [float(i) for i in range(9)])
    assert reason is None and list(effort) == list(reversed(range(9)))
    assert 'velocity has 2' in check.check(list(JOINT_NAMES), [0.0] * 9, 9, 2)[1]
    _, reason = check.check(['x'] * 9, [0.0] * 9)
    assert "duplicate joint names ['x']" in reason and 'unknown' in reason and 'missing' in reason


def test_two_plants_in_one_process_give_identical_states(ros_domain):
    """Composable (no module state) and deterministic: same commands, same /joint_states."""
    from zmp_mm_control.nodes.plant import PlantNode
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        a = PlantNode(context=context)
        b = PlantNode('plant_b', context=context)
        rng = np.random.default_rng(1)
        cmd = JointState(name=list(JOINT_NAMES))
        for _ in range(200):
            cmd.effort = [float(x) for x in rng.normal(0.0, 5.0, 9)]
            for node in (a, b):
                cmd.header.stamp = ns_to_stamp(node.sim_time_ns)
                node._on_command(cmd)
            assert a.sim_time_ns == b.sim_time_ns
            for field in ('position', 'velocity', 'effort'):
                assert list(getattr(a._js_msg, field)) == list(getattr(b._js_msg, field))
        assert a.steps == 200 and a.sim_time_ns == 200 * DT_NS
        assert a._js_msg.position != JointState().position   # it did move
        for node in (a, b):
            node.close()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_parameter_changes_are_validated(ros_domain):
    from rclpy.parameter import Parameter

    from zmp_mm_control.nodes.plant import PlantNode
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = PlantNode(context=context, parameter_overrides=[
            Parameter('mode', value='realtime')])
        bad = node.set_parameters([Parameter('watchdog_timeout', value=-1.0)])[0]
        assert not bad.successful and 'watchdog_timeout' in bad.reason
        frozen = node.set_parameters([Parameter('dt', value=0.002)])[0]
        assert not frozen.successful                       # read-only after start
        assert node.config.dt == 1e-3
        ok = node.set_parameters([Parameter('realtime_factor', value=2.0),
                                  Parameter('watchdog_timeout', value=0.05)])
        assert all(r.successful for r in ok)
        # one wake per published state: realtime_publish_period / realtime_factor
        assert node._step_timer.timer_period_ns == 2_000_000
        assert node.watchdog.timeout_ns == 50_000_000
        node.close()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
