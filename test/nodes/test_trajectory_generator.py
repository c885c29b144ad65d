"""trajectory_generator as a real process; the test process plays the plant (fake /clock,
/joint_states, /odom) and the user (/goal_trajectory), and reads /reference and the status."""
import math
import os
import subprocess
import sys

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.core.model import JOINT_NAMES, RobotModel
from zmp_mm_control.paths import scenario_path

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HOME = yaml.safe_load(scenario_path('paper').read_text())['plant']['initial_arm_positions']
DOWN = (0.0, 1.0, 0.0, 0.0)
LIMITS = dict(linear_velocity=0.25, linear_acceleration=1.0, linear_jerk=50.0,
              angular_velocity=0.5, angular_acceleration=2.0, angular_jerk=50.0)
PARAMS = {'use_sim_time': True, **{f'limits.{k}': v for k, v in LIMITS.items()}}


def home_pose():
    model = RobotModel.from_urdf()
    return np.array(model.ee_placement(model.configuration([0, 0, 0], HOME)).translation)


def stamp(ns):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def ns_of(s):
    return s.sec * 10**9 + s.nanosec


class FakePlant:
    """Publishes /clock, /joint_states, /odom per tick and waits for the /reference answer."""

    def __init__(self, probe, arm=HOME):
        self.probe = probe
        self.arm = list(arm)
        self.clock = probe.publisher('/clock', Clock, depth=100)
        self.joints = probe.publisher('/joint_states', JointState, depth=100)
        self.odom = probe.publisher('/odom', Odometry, depth=100)
        self.goal = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
        probe.subscribe('/reference', MultiDOFJointTrajectory)
        probe.subscribe('/trajectory_status', DiagnosticArray, latched=True)
        probe.subscribe('/planned_path', Path, latched=True)
        self.t = 0

    def connect(self):
        node = self.probe.node
        ok = self.probe.spin_until(
            lambda: (self.clock.get_subscription_count() > 0
                     and self.goal.get_subscription_count() > 0
                     and node.count_publishers('/reference') > 0), 20.0)
        assert ok, 'trajectory_generator did not come up'

    def publish_clock(self, t):
        self.clock.publish(Clock(clock=stamp(t)))

    def publish_state(self, t):
        js = JointState()
        js.header.stamp = stamp(t)
        js.name = list(JOINT_NAMES)
        js.position = [float(x) for x in self.arm] + [0.0, 0.0]
        js.velocity = [0.0] * len(JOINT_NAMES)
        js.effort = [0.0] * len(JOINT_NAMES)
        self.joints.publish(js)
        od = Odometry()
        od.header.stamp = stamp(t)
        od.header.frame_id = 'odom'
        od.child_frame_id = 'base_link'
        od.pose.pose.orientation.w = 1.0
        self.odom.publish(od)

    def references(self):
        return self.probe.messages['/reference']

    def tick(self, dt_ns=10_000_000, timeout=5.0):
        """One lockstep tick: /clock, state; returns the /reference stamped with it."""
        self.t += dt_ns
        t = self.t
        self.publish_clock(t)
        self.publish_state(t)
        ok = self.probe.spin_until(
            lambda: bool(self.references()) and ns_of(self.references()[-1].header.stamp) >= t,
            timeout)
        assert ok, f'no /reference for t = {t} ns'
        ref = self.references()[-1]
        assert ns_of(ref.header.stamp) == t
        return ref

    def statuses(self):
        out = []
        for arr in self.probe.messages['/trajectory_status']:
            out.append({kv.key: kv.value for kv in arr.status[0].values})
        return out

    def wait_status(self, pred, timeout=5.0):
        found = []

        def check():
            found[:] = [s for s in self.statuses() if pred(s)]
            return bool(found)
        assert self.probe.spin_until(check, timeout), f'no such status; got {self.statuses()}'
        return found[-1]


def goal_msg(points, names=('ee_link',), frame='odom', stamp_ns=0, times=None, stop=True,
             velocities=None):
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame
    msg.header.stamp = stamp(stamp_ns)
    msg.joint_names = list(names)
    for i, p in enumerate(points):
        pos, quat = (p[:3], p[3:]) if len(p) == 7 else (p, DOWN)
        pt = MultiDOFJointTrajectoryPoint()
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = (float(c) for c in pos)
        tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = (float(c) for c in quat)
        pt.transforms = [tf]
        if stop:
            pt.velocities, pt.accelerations = [Twist()], [Twist()]
        if velocities is not None:
            tw = Twist()
            tw.linear.x = velocities
            pt.velocities = [tw]
        if times is not None:
            ns = int(round(times[i] * 1e9))
            pt.time_from_start.sec, pt.time_from_start.nanosec = ns // 10**9, ns % 10**9
        msg.points.append(pt)
    return msg


def ref_state(ref):
    pt = ref.points[0]
    tf, v, a = pt.transforms[0], pt.velocities[0], pt.accelerations[0]
    return (np.array([tf.translation.x, tf.translation.y, tf.translation.z]),
            np.array([v.linear.x, v.linear.y, v.linear.z]),
            np.array([a.linear.x, a.linear.y, a.linear.z]))


def assert_smooth(refs, limits=LIMITS, dt=0.01):
    """Consecutive references: no jump beyond what the limits allow in one tick."""
    states = [ref_state(r) for r in refs]
    worst = dict(p=0.0, v=0.0, a=0.0)
    for (p0, v0, a0), (p1, v1, a1) in zip(states, states[1:]):
        worst['p'] = max(worst['p'], np.linalg.norm(p1 - p0) / (limits['linear_velocity'] * dt))
        worst['v'] = max(worst['v'],
                         np.linalg.norm(v1 - v0) / (limits['linear_acceleration'] * dt))
        worst['a'] = max(worst['a'], np.linalg.norm(a1 - a0) / (limits['linear_jerk'] * dt))
    assert worst['p'] <= 1 + 1e-6 and worst['v'] <= 1 + 1e-6 and worst['a'] <= 1 + 1e-6, worst
    return worst


def test_hold_then_every_rejection_leaves_the_executing_goal_alone(graph, probe):
    node = graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    # a tick before any state: nothing is published
    t0 = 100 * 10**9 + 5_000_000             # sim time starts at 100.005 s
    plant.publish_clock(t0)
    probe.spin_for(0.5)
    assert plant.references() == []
    # the state arrives: the unanswered tick is answered with a hold at the current pose
    plant.publish_state(t0)
    assert probe.spin_until(lambda: len(plant.references()) == 1, 5.0)
    assert ns_of(plant.references()[0].header.stamp) == t0
    home = home_pose()
    p, v, a = ref_state(plant.references()[0])
    assert np.allclose(p, home, atol=1e-9) and not v.any() and not a.any()
    plant.t = t0
    for _ in range(3):
        plant.tick()
    target = home + [0.15, 0.05, 0.0]
    plant.goal.publish(goal_msg([target]))
    st = plant.wait_status(lambda s: s['state'] == 'accepted')
    assert st['goal_id'] == '1' and st['code'] == 'OK'
    for _ in range(20):
        plant.tick()
    before = len(plant.references())
    far_lateral = home + [0.0, 1.2, 0.0]
    cases = [
        (goal_msg([]), 'NO_POINTS', 'no points'),
        (goal_msg([target], names=('tool0',)), 'INVALID_JOINT_NAMES', "'tool0'"),
        (goal_msg([target], names=()), 'INVALID_JOINT_NAMES', '[]'),
        (goal_msg([target], frame='map'), 'INVALID_FRAME', "'map'"),
        (goal_msg([target, target + [0.1, 0, 0]], times=[2.0, 1.0]), 'NON_INCREASING_TIMES',
         'point 1'),
        (goal_msg([[math.nan, 0.0, 1.0]]), 'NON_FINITE', 'position'),
        (goal_msg([list(target) + [0.0, math.inf, 0.0, 0.0]]), 'NON_FINITE', 'orientation'),
        (goal_msg([list(target) + [0.0, 0.0, 0.0, 0.0]]), 'INVALID_QUATERNION', 'zero'),
        (goal_msg([list(target) + [0.0, 0.0, 0.0, 1.1]]), 'INVALID_QUATERNION', 'norm 1.1'),
        (goal_msg([target], velocities=0.1), 'UNSUPPORTED_WAYPOINT_MOTION', 'point 0'),
        (goal_msg([home + [0, 0, 0.7]]), 'OUT_OF_REACH_HEIGHT', 'z = 1.650 m'),
        (goal_msg([[home[0], home[1], 0.0]]), 'OUT_OF_REACH_HEIGHT', 'z = 0.000 m'),
        (goal_msg([far_lateral]), 'OUT_OF_REACH_HORIZONTAL', 'lateral offset +1.200 m'),
        (goal_msg([home + [1.0, 0, 0]], times=[0.5]), 'INFEASIBLE_TIMING', '0.5 s given'),
        (goal_msg([target], times=[1.0], stamp_ns=plant.t - 50 * 10**9), 'STAMP_IN_PAST',
         'lies in the past'),
    ]
    for i, (msg, code, words) in enumerate(cases):
        goal_id = str(i + 2)
        plant.goal.publish(msg)
        st = plant.wait_status(lambda s, g=goal_id: s['goal_id'] == g)
        assert st['state'] == 'rejected', st
        assert st['code'] == code, st
        assert words in st['reason'], st
        plant.tick()     # time goes on between rejections, the goal keeps executing
    log = node.log_text()
    for _, code, _ in cases:
        assert f'rejected: {code}:' in log, code
    # the executing goal was never disturbed: still goal 1, smooth, and it finishes on target
    assert not [s for s in plant.statuses() if s['goal_id'] == '1' and s['state'] in
                ('preempted', 'aborted')]
    for _ in range(200):
        plant.tick()
        if any(s['state'] == 'succeeded' for s in plant.statuses()):
            break
    plant.wait_status(lambda s: s['goal_id'] == '1' and s['state'] == 'succeeded')
    refs = plant.references()
    assert len(refs) > before
    assert_smooth(refs)
    p, v, a = ref_state(refs[-1])
    assert np.allclose(p, target, atol=1e-9) and np.allclose(v, 0) and np.allclose(a, 0)
    last = probe.messages['/trajectory_status'][-1]
    assert {kv.key: kv.value for kv in last.status[0].values}['state'] == 'succeeded'
    path = probe.messages['/planned_path'][-1]
    end = path.poses[-1].pose.position
    assert np.allclose([end.x, end.y, end.z], target, atol=1e-9)


def test_preempting_goal_is_followed_without_a_jump(graph, probe):
    graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    plant.tick()
    home = home_pose()
    plant.goal.publish(goal_msg([home + [0.4, 0.0, 0.0]]))
    plant.wait_status(lambda s: s['state'] == 'accepted' and s['goal_id'] == '1')
    for _ in range(80):                      # 0.8 s: cruising at 0.25 m/s
        plant.tick()
    _, v, _ = ref_state(plant.references()[-1])
    assert np.linalg.norm(v) > 0.2
    second = home + [0.2, 0.2, 0.1]          # turn left and up while moving forward
    plant.goal.publish(goal_msg([second]))
    plant.wait_status(lambda s: s['state'] == 'accepted' and s['goal_id'] == '2')
    for _ in range(400):
        plant.tick()
        if any(s['state'] == 'succeeded' for s in plant.statuses()):
            break
    states = [(s['goal_id'], s['state']) for s in plant.statuses()]
    assert ('1', 'preempted') in states and ('2', 'executing') in states
    assert ('2', 'succeeded') in states and ('1', 'succeeded') not in states
    worst = assert_smooth(plant.references())
    print(f'preemption: worst tick-to-tick change / limit * dt: {worst}')
    p, v, a = ref_state(plant.references()[-1])
    assert np.allclose(p, second, atol=1e-9)


def test_parameters_validated_at_start_and_on_change(graph, probe):
    bad = graph.start('trajectory_generator', name='bad', params={
        'use_sim_time': True, 'limits.linear_velocity': -1.0})
    assert bad.popen.wait(timeout=30) != 0
    assert "'limits.linear_velocity'" in bad.log_text()
    graph.start('trajectory_generator', params=PARAMS)
    client = probe.node.create_client(SetParameters, '/trajectory_generator/set_parameters')
    assert probe.spin_until(client.service_is_ready, 20.0)
    for name, value, ok in (('limits.linear_jerk', 0.0, False),
                            ('quaternion_tolerance', 0.5, False),
                            ('limits.linear_velocity', 0.1, True)):
        req = SetParameters.Request()
        req.parameters = [Parameter(name, Parameter.Type.DOUBLE, value).to_parameter_msg()]
        fut = client.call_async(req)
        assert probe.spin_until(fut.done, 10.0)
        res = fut.result().results[0]
        assert res.successful == ok, (name, res.reason)
        if not ok:
            assert f"'{name}'" in res.reason


def run_send_goal(probe, plant, *args, ticks_dt=50_000_000):
    """Run the send_goal CLI while the fake plant keeps ticking; returns (code, output)."""
    env = dict(os.environ)
    proc = subprocess.Popen([sys.executable, '-m', 'zmp_mm_control.cli.send_goal', *args,
                             '--timeout', '20'], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, env=env, text=True, cwd=ROOT)
    while proc.poll() is None:
        plant.tick(ticks_dt)
    return proc.returncode, proc.stdout.read()


def test_send_goal_paper_is_accepted_and_reaches_the_final_waypoint(graph, probe):
    graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    plant.tick()
    code, out = run_send_goal(probe, plant, '-w', '0.6,0,2.5')
    assert code == 1 and 'rejected' in out and 'OUT_OF_REACH_HEIGHT' in out, out
    code, out = run_send_goal(probe, plant, 'paper')
    assert code == 0, out
    assert 'accepted' in out and 'linear_velocity=0.1' in out, out
    scenario = yaml.safe_load(scenario_path('paper').read_text())
    final = np.array(scenario['goal']['waypoints'][-1]['position'])
    first = len(plant.references())
    for _ in range(2000):                     # 50 ms ticks: 100 s of sim time at most
        plant.tick(50_000_000)
        if any(s['state'] == 'succeeded' for s in plant.statuses()):
            break
    st = plant.wait_status(lambda s: s['state'] == 'succeeded')
    refs = plant.references()[first:]
    p, v, a = ref_state(refs[-1])
    assert np.allclose(p, final, atol=1e-9) and np.allclose(v, 0) and np.allclose(a, 0)
    speeds = [np.linalg.norm(ref_state(r)[1]) for r in refs]
    accels = [np.linalg.norm(ref_state(r)[2]) for r in refs]
    assert 0.09 < max(speeds) <= 0.1 + 1e-9      # the scenario's limits were applied
    assert max(accels) <= 1.0 + 1e-9
    assert 25.0 < float(st['duration']) < 35.0   # about 30 s, like the paper's run
