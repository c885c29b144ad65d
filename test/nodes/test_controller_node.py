"""The controller node with the plant node as separate processes over DDS, in lockstep."""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Transform
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.paths import config_path
from zmp_mm_control.ros.common import stamp_to_ns

# the settle gate off, for tests of the plan hand-over's own timing (the gate has its own test)
NO_SETTLE = {'speed_scaling.settle_timeout': 0.0}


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
    # the probe's readers match each writer on its own (DDS discovery): in CI it once heard
    # 1500 clocks before its /joint_commands reader had matched the controller; wait for both
    assert probe.spin_until(lambda: len(probe.messages['/clock']) > 1500
                            and len(probe.messages['/joint_commands']) > 500, 60), \
        graph.nodes['controller'].log_text()
    assert not graph.dead()
    cmds = probe.messages['/joint_commands']
    assert cmds and all(len(c.effort) == 9 for c in cmds)
    # every command answers a state: its stamp is one the clock published. Compared over the
    # longest stretch of /clock the probe took without a gap (its reader drops the oldest
    # when it falls 1000 behind on a loaded machine), from the first /clock it heard (it may
    # match the controller's publisher before the plant's) to the last (commands taken after
    # it answer clocks still queued)
    stamps = sorted({stamp_to_ns(c.clock) for c in probe.messages['/clock']})
    step = int(np.median(np.diff(stamps)))
    gaps = [0] + [i + 1 for i, d in enumerate(np.diff(stamps)) if d != step] + [len(stamps)]
    lo, hi = max(zip(gaps[:-1], gaps[1:], strict=True), key=lambda r: r[1] - r[0])
    clock = set(stamps[lo:hi])
    answered = {ns(c) for c in cmds[:-1] if stamps[lo] <= ns(c) <= stamps[hi - 1]}
    assert len(clock) > 100 and answered and answered <= clock, (len(clock), len(answered))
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
    probe.subscribe('/trajectory_status', DiagnosticArray, latched=True)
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
    assert probe.wait_matched(goal_pub, readers=1)
    seen = len(probe.messages['/trajectory_status'])
    goal_pub.publish(goal)
    assert probe.spin_until(lambda: any(
        status_values(m).get('state') in ('accepted', 'executing')
        for m in probe.messages['/trajectory_status'][seen:]), 60), \
        [status_values(m) for m in probe.messages['/trajectory_status']]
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
    callbacks itself with the plant's own messages (state, odom), a fixed ZMP / COM and the
    plans it hands over (``_on_plan``), and records every command, /reference and
    /controller/status each controller publishes and how often its core steps."""

    def __init__(self, context, modes, extra=None):
        from rclpy.parameter import Parameter

        from zmp_mm_control.nodes.controller import ControllerNode
        from zmp_mm_control.nodes.plant import PlantNode
        self.plant = PlantNode(context=context, parameter_overrides=[
            Parameter('scenario', value='paper')])
        self.controllers, self.sent, self.steps = [], [], []
        self.references, self.statuses, self.logs = [], [], []
        self.zmp_x = 0.2           # [m] the fixed ZMP fed (base_link x), 0.2 = ZMP_des
        for i, mode in enumerate(modes):
            c = ControllerNode(context=context, cli_args=[
                '--ros-args', '--params-file', str(config_path('controller.yaml')),
                '-r', f'__node:=controller_{i}'], parameter_overrides=[
                Parameter('mode', value=mode), Parameter('use_reference', value=True),
                Parameter('use_zmp', value=True),
                *(Parameter(k, value=v) for k, v in (extra or {}).items())])
            sent, steps, refs, statuses, logs = [], [0], [], [], []
            publish = c.pub_cmd.publish
            c.pub_cmd.publish = lambda m, sent=sent, publish=publish: (
                sent.append((ns(m), list(m.effort))), publish(m))
            # /reference is published only to readers: count one, keep a copy of each
            c.pub_reference.get_subscription_count = lambda: 1
            c.pub_reference.publish = lambda m, refs=refs: refs.append(_reference_row(m))
            status_publish = c.pub_status.publish
            c.pub_status.publish = lambda m, st=statuses, pub=status_publish: (
                st.append((ns(m), status_values(m))), pub(m))
            c.get_logger = lambda logger=c.get_logger(), logs=logs: _Logged(logger, logs)  # noqa: B008
            step = c.core.step

            def counted(*a, steps=steps, step=step, **k):
                steps[0] += 1
                return step(*a, **k)
            c.core.step = counted
            self.controllers.append(c)
            self.sent.append(sent)
            self.steps.append(steps)
            self.references.append(refs)
            self.statuses.append(statuses)
            self.logs.append(logs)

    def tool(self):
        """The plant's ground-truth tool pose: (position, quaternion [x y z w])."""
        ee = self.plant._ee_msg.pose
        p, o = ee.position, ee.orientation
        return np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])

    def inputs(self):
        from geometry_msgs.msg import PointStamped
        zmp, com = PointStamped(), PointStamped()
        zmp.header.stamp = com.header.stamp = self.plant._js_msg.header.stamp
        zmp.point.x, com.point.x, com.point.z = self.zmp_x, 0.2, 0.43
        return [('_on_state', self.plant._js_msg), ('_on_odom', self.plant._odom_msg),
                ('_on_zmp', zmp), ('_on_com', com)]

    def feed(self, c, items):
        for name, msg in items:
            getattr(c, name)(msg)

    def step(self, i=0):
        """One lockstep tick for controller i: its inputs, its answer, the plant steps."""
        c = self.controllers[i]
        self.feed(c, self.inputs())
        assert self.sent[i][-1][0] == self.plant.sim_time_ns
        self.plant._on_command(_cmd(self.sent[i][-1]))

    def close(self):
        for node in (*self.controllers, self.plant):
            getattr(node, 'close', lambda: None)()
            node.destroy_node()


class _Logged:
    """A node's logger that also keeps (level, text) of each line."""

    def __init__(self, logger, lines):
        self._logger, self._lines = logger, lines

    def __getattr__(self, name):
        real = getattr(self._logger, name)
        if name not in ('debug', 'info', 'warn', 'warning', 'error', 'fatal'):
            return real

        def log(text, *a, **k):     # kept, not forwarded (rclpy's logger keys on the caller)
            self._lines.append((name, text))
        return log


def _reference_row(msg):
    """(stamp [ns], plan time [s], position, velocity, acceleration) of a /reference."""
    pt = msg.points[0]
    tf, v, a = pt.transforms[0], pt.velocities[0], pt.accelerations[0]
    return (ns(msg), pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9,
            np.array([tf.translation.x, tf.translation.y, tf.translation.z]),
            np.array([v.linear.x, v.linear.y, v.linear.z]),
            np.array([a.linear.x, a.linear.y, a.linear.z]))


def plan_msg(traj, start_ns, spacing=0.02):
    """/planned_trajectory as the generator publishes it: the plan's samples every `spacing`,
    stamped with its start."""
    from zmp_mm_control.core.sampled_trajectory import sample_plan
    from zmp_mm_control.testing.plans import plan_message
    return plan_message(start_ns, sample_plan(traj, spacing))


def line_from(position, quaternion, offset):
    from zmp_mm_control.core.trajectory import Limits, ReferenceSample, Waypoint, plan
    start = ReferenceSample.at_rest(position, quaternion)
    return plan(start, [Waypoint(position + np.asarray(offset, float), quaternion)],
                Limits(0.25, 1.0, 50.0, 0.5, 2.0, 50.0))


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
    the state of a lost command, the observer answering it again), controller 1
    once: one core step per stamp, a repeated state answered with the cached command (once,
    not per input), and the same commands from both."""
    f = _Feed(feed_context, ['lockstep', 'lockstep'])
    twice, direct = f.controllers
    position, quaternion = f.tool()
    plan = plan_msg(line_from(position, quaternion, (0.05, 0.0, 0.0)), f.plant.sim_time_ns)
    for c in f.controllers:
        c._on_plan(plan)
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
    f = _Feed(feed_context, ['realtime'], {'realtime_period': 0.001})   # at the plant's dt
    (c,) = f.controllers
    for _ in range(30):
        f.feed(c, f.inputs())
        f.plant._on_command(_cmd(f.sent[0][-1]))   # (a lockstep plant: it steps)
    stamps = [s for s, _ in f.sent[0]]
    assert stamps == sorted(set(stamps)) and len(stamps) == 30
    assert f.steps == [[30]]    # each answer a core step (the plan is no input of a tick)
    f.close()


def test_realtime_pairs_each_state_with_its_own_odometry(feed_context):
    """realtime: a state whose odometry is late is answered when that odometry comes, not with
    the previous one (the tool seen from where the base was: a jolt after a stall). Both
    controllers get ZMP and COM first; controller 1 then the odometry and the state (the state
    completes the tick), controller 0 the state and then its odometry: the same commands,
    each answered once."""
    f = _Feed(feed_context, ['realtime', 'realtime'], {'realtime_period': 0.001})
    late, direct = f.controllers
    for _ in range(30):
        items = dict(f.inputs())
        others = [(k, items[k]) for k in ('_on_zmp', '_on_com')]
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




def test_the_plan_is_followed_and_published_as_reference(feed_context):
    """A 5 cm plan handed over on /planned_trajectory, starting 150 ms ahead (speed scaling
    off: f = 1): waiting until its stamp, then /reference each tick equal to the plan at the
    plan time reached (time_from_start), done at its end; /controller/status reports it."""
    f = _Feed(feed_context, ['lockstep'], extra={'speed_scaling.enabled': False, **NO_SETTLE})
    (c,) = f.controllers
    for _ in range(5):
        f.step()
    position, quaternion = f.tool()
    traj = line_from(position, quaternion, (0.05, 0.0, 0.0))
    start = f.plant.sim_time_ns + 150_000_000      # a status (every 0.1 s) while it waits
    c._on_plan(plan_msg(traj, start))
    assert any('plan of' in text for _, text in f.logs[0])
    ticks = int(round((traj.duration + 0.3) * 1000))
    for _ in range(ticks):
        f.step()
    refs = f.references[0]
    during = [r for r in refs if r[0] >= start]
    before = [r for r in refs if r[0] < start]
    # before the stamp: the held pose at rest, plan time 0
    assert before and all(not r[3].any() and not r[4].any() and r[1] == 0.0 for r in before)
    # from the stamp: one reference a tick, plan time advancing 1 ms a tick (f = 1)
    stamps = np.array([r[0] for r in during])
    assert stamps[0] == start and np.all(np.diff(stamps) == 1_000_000)
    plan_t = np.array([r[1] for r in during])
    k = np.arange(len(during))
    moving = plan_t < traj.duration
    assert np.allclose(plan_t[moving], k[moving] * 1e-3, atol=1e-9)
    exact = traj.sample_many(np.minimum(k * 1e-3, traj.duration))
    ep = np.abs(np.array([r[2] for r in during]) - exact['position']).max()
    ev = np.abs(np.array([r[3] for r in during]) - exact['linear_velocity']).max()
    ea = np.abs(np.array([r[4] for r in during]) - exact['linear_acceleration']).max()
    print(f'/reference vs the plan at f = 1 over {len(during)} ticks: position {ep:.3g} m, '
          f'velocity {ev:.3g} m/s, acceleration {ea:.3g} m/s^2')
    # the interpolation's accuracy: 1 um, 0.1 mm/s; in acceleration a jerk switch inside an
    # interval (here +50 to -50 m/s^3, no cruise) is missed by up to 100 * 0.02 / 26 m/s^2
    assert ep < 1e-6 and ev < 1e-4 and ea < 0.08
    end = during[-1]
    assert np.allclose(end[2], traj.sample(traj.duration).position, atol=1e-9)
    assert end[1] == pytest.approx(traj.duration, abs=1e-9)
    # the status: waiting, executing with its stamp, done; f = 1 throughout, nothing lost
    sts = f.statuses[0]
    by_state = {}
    for stamp, v in sts:
        by_state.setdefault(v['plan_state'], []).append((stamp, v))
    assert set(by_state) >= {'waiting', 'executing', 'done'}, set(by_state)
    assert all(st < start for st, _ in by_state['waiting'])
    for state in ('executing', 'done'):
        for stamp, v in by_state[state]:
            assert v['plan_start'] == str(start)
            assert float(v['plan_duration']) == pytest.approx(traj.duration, abs=1e-4)
            assert v['speed_scaling'] == '1.0000' and v['scaling_reason'] == 'none'
            assert v['time_lost'] == '0.0000' and v['tipped'] == 'false'
            assert float(v['plan_time']) == pytest.approx(
                min((stamp - start) * 1e-9, traj.duration), abs=1.5e-3)
    assert by_state['done'][-1][1]['plan_reason'] == ''
    f.close()


def test_a_plan_from_rest_waits_for_the_robot_to_settle(feed_context):
    """A ZMP fed 80 mm off ZMP_des: the plan waits past its stamp with the reason SETTLING
    and its stamp pending on /controller/status, the tool held, and starts at its beginning
    once settle_timeout (0.4 s here) has passed, saying it started unsettled."""
    from zmp_mm_control.core.plan_executor import SETTLING
    f = _Feed(feed_context, ['lockstep'], extra={'speed_scaling.enabled': False,
                                                 'speed_scaling.settle_timeout': 0.4})
    f.zmp_x = 0.28
    (c,) = f.controllers
    for _ in range(5):
        f.step()
    position, quaternion = f.tool()
    traj = line_from(position, quaternion, (0.05, 0.0, 0.0))
    start = f.plant.sim_time_ns + 50_000_000
    c._on_plan(plan_msg(traj, start))
    for _ in range(int(round((0.05 + 0.4 + 0.2) * 1000))):
        f.step()
    refs = f.references[0]
    moving = [r for r in refs if r[3].any()]
    # held at rest (plan time 0) until the timeout, then the plan from its beginning
    assert moving, 'the plan never started'
    first = moving[0][0]
    assert start + 400_000_000 <= first <= start + 402_000_000, (first - start) / 1e9
    assert all(r[1] == 0.0 and not r[3].any() for r in refs if r[0] < first - 1_000_000)
    waiting = [v for st, v in f.statuses[0] if start < st < first - 1_000_000]
    assert waiting and all(v['plan_reason'] == SETTLING and v['plan_pending'] == str(start)
                           for v in waiting), waiting[:1]
    after = [v for st, v in f.statuses[0] if st > first]
    # (the fixed ZMP never follows the base, which drives off to move it: not settled)
    assert after and after[-1]['plan_settle'].startswith(
        'started unsettled after 0.4 s (ZMP '), after[-1]['plan_settle']
    f.close()


def test_the_payload_estimate_is_published_with_the_status(feed_context):
    """/controller/payload (InertiaStamped, ee_link) at each /controller/status: the fit's
    mass and COM, the same numbers as the status's payload_fit_* keys."""
    f = _Feed(feed_context, ['lockstep'])
    (c,) = f.controllers
    payloads = []
    c.pub_payload.publish = lambda m: payloads.append(
        (ns(m), m.header.frame_id, m.inertia.m, (m.inertia.com.x, m.inertia.com.y,
                                                 m.inertia.com.z)))
    for _ in range(350):
        f.step()
    sts = f.statuses[0]
    assert len(payloads) == len(sts) >= 3
    for (stamp, frame, m, com), (st_stamp, v) in zip(payloads, sts, strict=True):
        assert stamp == st_stamp and frame == 'ee_link'
        assert f'{m:.3f}' == v['payload_fit_mass']
        assert ' '.join(f'{x:.4f}' for x in com) == v['payload_fit_com']
    f.close()


def test_a_malformed_plan_is_dropped_counted_and_logged(feed_context):
    """Plans the controller cannot follow are dropped with an error line naming what is
    wrong and counted in dropped_inputs; the plan executing goes on."""
    f = _Feed(feed_context, ['lockstep'], extra=NO_SETTLE)
    (c,) = f.controllers
    f.step()
    position, quaternion = f.tool()
    traj = line_from(position, quaternion, (0.05, 0.0, 0.0))
    start = f.plant.sim_time_ns
    good = plan_msg(traj, start)
    c._on_plan(good)
    for _ in range(30):
        f.step()
    empty = plan_msg(traj, start + 10**8)
    empty.points = []
    lacking = plan_msg(traj, start + 10**8)
    lacking.points[3].velocities = []
    backwards = plan_msg(traj, start + 10**8)
    backwards.points[5].time_from_start = backwards.points[4].time_from_start
    not_finite = plan_msg(traj, start + 10**8)
    not_finite.points[2].transforms[0].translation.y = float('nan')
    not_unit = plan_msg(traj, start + 10**8)
    not_unit.points[1].transforms[0].rotation.w = 3.0
    cases = [(empty, 'no points'), (lacking, 'point 3 lacks a transform, velocity or '
                                             'acceleration'),
             (backwards, 'times do not increase'), (not_finite, 'positions are not all finite'),
             (not_unit, 'quaternions are not unit')]
    for n, (msg, words) in enumerate(cases, start=1):
        c._on_plan(msg)
        errors = [text for level, text in f.logs[0] if level == 'error']
        assert errors and errors[-1].startswith('/planned_trajectory dropped:'), errors
        assert words in errors[-1], errors[-1]
        for _ in range(100):
            f.step()
        v = f.statuses[0][-1][1]
        assert v['dropped_inputs'] == str(n), v
        assert v['plan_start'] == str(start), v           # still the good plan
        assert v['plan_state'] in ('executing', 'done'), v
    f.close()


@pytest.mark.parametrize('response', ['hold', 'limp'])
def test_a_tip_reported_by_the_plant_latches_the_safe_mode(feed_context, response):
    """/plant/status tipped: the plan aborted, the wheels braked, the arm held (gravity
    compensated and damped) or limp (damped only); plans after it are ignored."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    f = _Feed(feed_context, ['lockstep'], extra={'tip_response': response, **NO_SETTLE})
    (c,) = f.controllers
    f.step()
    position, quaternion = f.tool()
    traj = line_from(position, quaternion, (0.1, 0.0, 0.0))
    c._on_plan(plan_msg(traj, f.plant.sim_time_ns))
    for _ in range(200):
        f.step()
    assert f.statuses[0][-1][1]['plan_state'] == 'executing'
    tip = DiagnosticArray()
    st = DiagnosticStatus(name='plant', message='tipped')
    st.values = [KeyValue(key='tipped', value='true'),
                 KeyValue(key='tip_reason', value='roll 0.31 rad beyond 0.3 rad')]
    tip.status = [st]
    c._on_plant_status(tip)
    n_refs = len(f.references[0])
    t_tip = f.plant.sim_time_ns
    for _ in range(150):
        f.step()
    c._on_plan(plan_msg(traj, f.plant.sim_time_ns))          # ignored
    for _ in range(60):
        js = f.plant._js_msg                    # the state this tick's command answers
        # (the message is reused)
        answered = dict(zip(list(js.name), list(js.velocity), strict=False))
        f.step()
    sts = [v for stamp, v in f.statuses[0] if stamp >= t_tip]
    assert sts and all(v['mode'] == 'brake' and v['tipped'] == 'true' for v in sts), sts[-1]
    assert all(v['plan_state'] == 'aborted' for v in sts)
    assert 'the plant reports tipped: roll 0.31 rad' in sts[-1]['plan_reason']
    assert 'the plant reports tipped' in sts[-1]['reason']
    assert len(f.references[0]) == n_refs          # nothing tracked: no /reference
    errors = [text for level, text in f.logs[0] if level == 'error']
    assert any('/planned_trajectory ignored: the robot tipped' in e for e in errors)
    assert any(f'safe mode ({response})' in e for e in errors)
    # the efforts: wheels -brake_wheel_damping * wheel velocity, the arm by tip_response,
    # of the state answered (the last, past the torque rate limit's ramp from tracking)
    from zmp_mm_control.core.model import JOINT_NAMES
    cfg = c.core.config
    vel = np.array([answered[n] for n in JOINT_NAMES])
    effort = np.array(f.sent[0][-1][1])
    # both within the effort limits and the torque rate limit from the command before (a
    # limp arm flails, and a wheel it unloads can swing its damped velocity tick to tick)
    last_stamp = f.sent[0][-1][0]
    before = np.array(next(e for stamp, e in reversed(f.sent[0]) if stamp != last_stamp))
    step = cfg.torque_rate_limit * c.dt
    wheel_damped = -cfg.brake_wheel_damping * vel[7:]
    wheel_expected = np.clip(wheel_damped, before[7:] - step, before[7:] + step)
    print(f'{response}: wheel velocity {vel[7:]}, effort {effort[7:]} (damped '
          f'{wheel_damped}, rate-limited {wheel_expected}); arm effort {effort[:7].round(3)}')
    assert np.allclose(effort[7:], wheel_expected, rtol=1e-9, atol=1e-9)
    limit = np.asarray(c.core.effort_limit)[:7]
    arm_damped = np.clip(-cfg.brake_arm_damping * vel[:7], -limit, limit)
    if response == 'limp':      # no gravity compensation: damping only
        expected = np.clip(arm_damped, before[:7] - step, before[:7] + step)
        assert np.allclose(effort[:7], expected, rtol=1e-9, atol=1e-9)
    else:   # held: gravity compensation on top (the shoulder and elbow carry the arm)
        assert np.abs(effort[:7] - arm_damped).max() > 1.0
    f.close()


def _cmd(sent):
    from zmp_mm_control.core.model import JOINT_NAMES
    from zmp_mm_control.ros.common import ns_to_stamp
    msg = JointState(name=list(JOINT_NAMES), effort=sent[1])
    msg.header.stamp = ns_to_stamp(sent[0])
    return msg
