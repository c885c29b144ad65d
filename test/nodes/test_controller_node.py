"""The controller node with the plant node as separate processes over DDS, in lockstep."""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Transform
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.ros.common import stamp_to_ns
from zmp_mm_control.paths import config_path


def ns(msg):
    return stamp_to_ns(msg.header.stamp)


def status_values(msg):
    return {kv.key: kv.value for kv in msg.status[0].values}


def start_loop(graph, extra_controller=None, with_generator=False):
    graph.start('plant', params={'scenario': 'paper'})
    params = {'use_reference': with_generator, **(extra_controller or {})}
    graph.start('controller', params_files=[config_path('controller.yaml')], params=params)
    if with_generator:
        graph.start('trajectory_generator',
                    params_files=[config_path('trajectory_generator.yaml')],
                    params={'use_sim_time': True})


def test_plant_and_controller_alone_make_a_working_loop(graph, probe):
    start_loop(graph)
    probe.subscribe('/clock', Clock)
    probe.subscribe('/joint_commands', JointState)
    probe.subscribe('/ground_truth/ee_pose', PoseStamped)
    probe.subscribe('/controller/status', DiagnosticArray)
    assert probe.spin_until(lambda: len(probe.messages['/clock']) > 1500, 60), \
        graph.nodes['controller'].log_text()
    assert not graph.dead()
    cmds = probe.messages['/joint_commands']
    assert cmds and all(len(c.effort) == 9 for c in cmds)
    # every command answers a state: its stamp is one the clock published (from the first
    # /clock the probe heard: it may match the controller's publisher before the plant's)
    clock = {stamp_to_ns(c.clock) for c in probe.messages['/clock']}
    answered = {ns(c) for c in cmds[:-1] if ns(c) >= min(clock)}
    assert answered and answered <= clock
    poses = probe.messages['/ground_truth/ee_pose']
    p = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in poses])
    assert np.linalg.norm(p[-1] - p[0]) < 1e-3           # holds the tool within 1 mm
    status = status_values(probe.messages['/controller/status'][-1])
    assert status['mode'] == 'hold'
    assert float(status['step_time_us']) > 0


def test_line_goal_tracked_through_the_node_graph(graph, probe):
    """Plant, trajectory generator and controller as processes: a 1 m line, errors measured
    against the plant's ground truth at equal stamps."""
    start_loop(graph, with_generator=True)
    probe.subscribe('/reference', MultiDOFJointTrajectory, depth=5000)
    probe.subscribe('/ground_truth/ee_pose', PoseStamped, depth=5000)
    probe.subscribe('/clock', Clock)
    goal_pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
    # wait for the hold reference: the generator knows the current pose; let the DOB settle
    assert probe.spin_until(lambda: len(probe.messages['/reference']) > 500
                            and probe.messages['/clock'], 60), \
        graph.nodes['trajectory_generator'].log_text()
    r0 = probe.messages['/reference'][-1].points[0].transforms[0]
    goal = MultiDOFJointTrajectory()
    goal.header.frame_id = 'odom'
    goal.joint_names = ['ee_link']
    point = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x = r0.translation.x + 1.0
    tf.translation.y = r0.translation.y
    tf.translation.z = r0.translation.z
    tf.rotation = r0.rotation
    point.transforms = [tf]
    goal.points = [point]
    goal_pub.publish(goal)
    start_ns = stamp_to_ns(probe.messages['/clock'][-1].clock)
    # about 5 s of motion at the generator's default limits, then 1 s of rest
    assert probe.spin_until(
        lambda: stamp_to_ns(probe.messages['/clock'][-1].clock) > start_ns + 7e9, 150)
    refs = {ns(m): m.points[0] for m in probe.messages['/reference']}
    truth = {ns(m): m.pose.position for m in probe.messages['/ground_truth/ee_pose']}
    stamps = sorted(s for s in refs if s in truth and s > start_ns)
    assert len(stamps) > 5000
    ref_p = np.array([[refs[s].transforms[0].translation.x, refs[s].transforms[0].translation.y,
                       refs[s].transforms[0].translation.z] for s in stamps])
    ref_v = np.array([[refs[s].velocities[0].linear.x, refs[s].velocities[0].linear.y,
                       refs[s].velocities[0].linear.z] for s in stamps])
    ref_a = np.array([[refs[s].accelerations[0].linear.x, refs[s].accelerations[0].linear.y,
                       refs[s].accelerations[0].linear.z] for s in stamps])
    gt = np.array([[truth[s].x, truth[s].y, truth[s].z] for s in stamps])
    t = np.array(stamps) * 1e-9
    assert ref_p[-1, 0] - ref_p[0, 0] > 0.99                     # the goal was executed
    err = np.linalg.norm(gt - ref_p, axis=1)
    contiguous = np.diff(stamps) == 1_000_000
    v_gt = np.gradient(gt, t, axis=0)
    verr = np.linalg.norm(v_gt - ref_v, axis=1)
    accel = np.linalg.norm(ref_a, axis=1) > 0.05
    const = (np.linalg.norm(ref_v, axis=1) > 1e-3) & ~accel
    interior = np.concatenate([[False], contiguous[1:] & contiguous[:-1], [False]])
    print(f'max err accel {err[accel].max() * 1e3:.4f} mm, const {err[const].max() * 1e3:.4f} '
          f'mm, max verr {verr[interior].max():.5f} m/s')
    assert err[accel].max() < 1e-3
    assert err[const].max() < 0.2e-3
    assert verr[interior].max() < 0.01
    assert not graph.dead()


def test_bad_parameter_exits_naming_it(graph):
    node = graph.start('controller', params={'kp_position': -5.0})
    assert node.popen.wait(timeout=30) != 0
    assert 'kp_position' in node.log_text()


# --- in-process: one answer per state stamp ------------------------------------------------
class _Feed:
    """A PlantNode and ControllerNode(s) in this process, no executor: the test calls their
    callbacks itself with the plant's own messages (state, odom), a hold reference at the
    plant's tool pose and a fixed ZMP / COM, and records every command each controller
    publishes and how often its core steps."""

    def __init__(self, context, modes):
        from rclpy.parameter import Parameter

        from zmp_mm_control.nodes.controller import ControllerNode
        from zmp_mm_control.nodes.plant import PlantNode
        self.plant = PlantNode(context=context, parameter_overrides=[
            Parameter('scenario', value='paper')])
        self.controllers, self.sent, self.steps = [], [], []
        for i, mode in enumerate(modes):
            c = ControllerNode(context=context, cli_args=[
                '--ros-args', '--params-file', str(config_path('controller.yaml')),
                '-r', f'__node:=controller_{i}'], parameter_overrides=[
                Parameter('mode', value=mode), Parameter('use_reference', value=True),
                Parameter('use_zmp', value=True)])
            sent, steps = [], [0]
            publish = c.pub_cmd.publish
            c.pub_cmd.publish = lambda m, sent=sent, publish=publish: (
                sent.append((ns(m), list(m.effort))), publish(m))
            step = c.core.step

            def counted(*a, steps=steps, step=step, **k):
                steps[0] += 1
                return step(*a, **k)
            c.core.step = counted
            self.controllers.append(c)
            self.sent.append(sent)
            self.steps.append(steps)

    def inputs(self):
        from geometry_msgs.msg import PointStamped
        from zmp_mm_control.core.trajectory import hold
        from zmp_mm_control.nodes.trajectory_generator import reference_msg
        t = self.plant.sim_time_ns
        ee = self.plant._ee_msg.pose
        p, o = ee.position, ee.orientation
        ref = reference_msg(hold(np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w]))
                            .sample(0.0), t, 0)
        zmp, com = PointStamped(), PointStamped()
        zmp.header.stamp = com.header.stamp = self.plant._js_msg.header.stamp
        zmp.point.x, com.point.x, com.point.z = 0.2, 0.2, 0.43
        return [('_on_state', self.plant._js_msg), ('_on_odom', self.plant._odom_msg),
                ('_on_reference', ref), ('_on_zmp', zmp), ('_on_com', com)]

    def feed(self, c, items):
        for name, msg in items:
            getattr(c, name)(msg)

    def close(self):
        for node in (*self.controllers, self.plant):
            getattr(node, 'close', lambda: None)()
            node.destroy_node()


@pytest.fixture
def feed_context(ros_domain):
    """An rclpy context on the test's domain for in-process _Feed nodes, shut down after."""
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def test_a_repeated_state_gets_the_same_answer_and_steps_nothing(feed_context):
    """lockstep: controller 0 gets every input of some ticks twice (the plant re-publishing
    the state of a lost command, the observer and generator answering it again), controller 1
    once: one core step per stamp, a repeated state answered with the cached command (once,
    not per input), and the same commands from both."""
    f = _Feed(feed_context, ['lockstep', 'lockstep'])
    twice, direct = f.controllers
    for k in range(40):
        items = f.inputs()
        f.feed(direct, items)
        f.feed(twice, items)
        if k % 3 == 1:
            f.feed(twice, items)            # the whole tick again, same stamp
            f.feed(twice, items[2:] + items[:2])   # and again, another order
        assert f.sent[1][-1][0] == f.plant.sim_time_ns
        f.plant._on_command(_cmd(f.sent[1][-1]))
    assert f.steps == [[40], [40]]
    repeats = sum(1 for k in range(40) if k % 3 == 1)
    assert len(f.sent[1]) == 40 and len(f.sent[0]) == 40 + 2 * repeats
    first = {}
    for stamp, effort in f.sent[0]:
        assert first.setdefault(stamp, effort) == effort      # same answer again
    assert first == dict(f.sent[1])
    f.close()


def test_realtime_answers_each_state_once(feed_context):
    """realtime: one command per new state stamp, whatever else arrives for it."""
    f = _Feed(feed_context, ['realtime'])
    (c,) = f.controllers
    for _ in range(30):
        f.feed(c, f.inputs())
        f.plant._on_command(_cmd(f.sent[0][-1]))   # (a lockstep plant: it steps)
    stamps = [s for s, _ in f.sent[0]]
    assert stamps == sorted(set(stamps)) and len(stamps) == 30
    assert f.steps == [[29]]    # the first answer is a brake: no /reference had come yet
    f.close()


def test_realtime_pairs_each_state_with_its_own_odometry(feed_context):
    """realtime: a state whose odometry is late is answered when that odometry comes, not with
    the previous one (the tool seen from where the base was: a jolt after a stall). Both
    controllers get reference, ZMP and COM first; controller 1 then the odometry and the state
    (the state completes the tick), controller 0 the state and then its odometry: the same
    commands, each answered once."""
    f = _Feed(feed_context, ['realtime', 'realtime'])
    late, direct = f.controllers
    for _ in range(30):
        items = dict(f.inputs())
        others = [(k, items[k]) for k in ('_on_reference', '_on_zmp', '_on_com')]
        f.feed(direct, others + [('_on_odom', items['_on_odom']),
                                 ('_on_state', items['_on_state'])])
        n = len(f.sent[0])
        f.feed(late, others + [('_on_state', items['_on_state'])])
        assert len(f.sent[0]) == n, 'answered before its odometry came'
        f.feed(late, [('_on_odom', items['_on_odom'])])
        assert len(f.sent[0]) == n + 1
        f.plant._on_command(_cmd(f.sent[1][-1]))
    assert f.sent[0] == f.sent[1]
    f.close()


def _cmd(sent):
    from zmp_mm_control.core.model import JOINT_NAMES
    from zmp_mm_control.ros.common import ns_to_stamp
    msg = JointState(name=list(JOINT_NAMES), effort=sent[1])
    msg.header.stamp = ns_to_stamp(sent[0])
    return msg
