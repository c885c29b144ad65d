"""trajectory_generator as a real process; the test process plays the plant (fake /clock,
/joint_states, /odom, /plant/status), the controller (/reference, /controller/status) and the
user (/goal_trajectory), and reads /planned_trajectory and the status."""
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.core.model import JOINT_NAMES, RobotModel
from zmp_mm_control.core.sampled_trajectory import sample_plan
from zmp_mm_control.core.trajectory import Limits, ReferenceSample, Waypoint, plan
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


def home_quat():
    import pinocchio as pin
    model = RobotModel.from_urdf()
    rotation = model.ee_placement(model.configuration([0, 0, 0], HOME)).rotation
    return np.array(pin.Quaternion(rotation).coeffs())


def stamp(ns):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def ns_of(s):
    return s.sec * 10**9 + s.nanosec


class FakePlant:
    """Publishes /clock, /joint_states, /odom and plays the controller (/reference,
    /controller/status) and the plant's /plant/status; reads the generator's outputs."""

    def __init__(self, probe, arm=HOME):
        self.probe = probe
        self.arm = list(arm)
        self.clock = probe.publisher('/clock', Clock, depth=100)
        self.joints = probe.publisher('/joint_states', JointState, depth=100)
        self.odom = probe.publisher('/odom', Odometry, depth=100)
        self.goal = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
        self.reference = probe.publisher('/reference', MultiDOFJointTrajectory, depth=100)
        self.controller = probe.publisher('/controller/status', DiagnosticArray)
        self.plant_status = probe.publisher('/plant/status', DiagnosticArray)
        probe.subscribe('/planned_trajectory', MultiDOFJointTrajectory, latched=True)
        probe.subscribe('/trajectory_status', DiagnosticArray, latched=True)
        probe.subscribe('/planned_path', Path, latched=True)
        self.t = 100 * 10**9 + 5_000_000             # sim time starts at 100.005 s
        self.hold = None     # a ReferenceSample: the controller's /reference of every tick

    def connect(self):
        ok = self.probe.spin_until(
            lambda: (self.clock.get_subscription_count() > 0
                     and self.goal.get_subscription_count() > 0
                     and self.controller.get_subscription_count() > 0
                     and self.plant_status.get_subscription_count() > 0
                     and self.joints.get_subscription_count() > 0), 20.0)
        assert ok, 'trajectory_generator did not come up'
        self.probe.spin_for(1.0)     # the node's readers match our writers too (volatile)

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

    def start(self):
        """The first tick with the state; returns once the generator knows the tool's pose
        (its hold /planned_path)."""
        self.publish_clock(self.t)
        self.publish_state(self.t)
        ok = self.probe.spin_until(lambda: bool(self.probe.messages['/planned_path']), 10.0)
        assert ok, 'no /planned_path after the first state'

    def tick(self, dt_ns=10_000_000):
        """Sim time goes on (/clock and state); the generator has nothing to answer."""
        self.t += dt_ns
        self.publish_clock(self.t)
        self.publish_state(self.t)
        if self.hold is not None:
            self.track(self.hold, 0.0)
        self.probe.spin_for(0.01)

    def report(self, plan_start, state, plan_time=0.0, time_lost=0.0, reason=''):
        """A /controller/status as the controller publishes it, stamped now."""
        arr = DiagnosticArray()
        arr.header.stamp = stamp(self.t)
        st = DiagnosticStatus(name='controller')
        values = dict(mode='tracking', plan_state=state, plan_start=str(plan_start),
                      plan_time=f'{plan_time:.4f}', plan_reason=reason,
                      time_lost=f'{time_lost:.4f}', tipped='false')
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr.status = [st]
        self.controller.publish(arr)

    def track(self, sample, plan_time):
        """The controller's /reference of now: `sample` (a ReferenceSample) at plan time."""
        msg = MultiDOFJointTrajectory()
        msg.header.stamp = stamp(self.t)
        msg.header.frame_id = 'odom'
        msg.joint_names = ['ee_link']
        pt = MultiDOFJointTrajectoryPoint()
        tf, v, a = Transform(), Twist(), Twist()
        (tf.translation.x, tf.translation.y, tf.translation.z) = sample.position.tolist()
        (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w) = \
            sample.quaternion.tolist()
        (v.linear.x, v.linear.y, v.linear.z) = sample.linear_velocity.tolist()
        (v.angular.x, v.angular.y, v.angular.z) = sample.angular_velocity.tolist()
        (a.linear.x, a.linear.y, a.linear.z) = sample.linear_acceleration.tolist()
        (a.angular.x, a.angular.y, a.angular.z) = sample.angular_acceleration.tolist()
        pt.transforms, pt.velocities, pt.accelerations = [tf], [v], [a]
        ns = int(round(plan_time * 1e9))
        pt.time_from_start.sec, pt.time_from_start.nanosec = ns // 10**9, ns % 10**9
        msg.points = [pt]
        self.reference.publish(msg)

    def tip(self, reason='roll 0.31 rad beyond 0.3 rad'):
        arr = DiagnosticArray()
        arr.header.stamp = stamp(self.t)
        st = DiagnosticStatus(name='plant', message=f'tipped: {reason}')
        st.values = [KeyValue(key='tipped', value='true'), KeyValue(key='tip_reason',
                                                                     value=reason)]
        arr.status = [st]
        self.plant_status.publish(arr)

    def plans(self):
        return self.probe.messages['/planned_trajectory']

    def wait_plan(self, start_ns, timeout=10.0):
        ok = self.probe.spin_until(
            lambda: any(ns_of(m.header.stamp) == start_ns for m in self.plans()), timeout)
        assert ok, f'no /planned_trajectory stamped {start_ns}'
        return [m for m in self.plans() if ns_of(m.header.stamp) == start_ns][-1]

    def statuses(self):
        out = []
        for arr in self.probe.messages['/trajectory_status']:
            out.append({kv.key: kv.value for kv in arr.status[0].values})
        return out

    def wait_status(self, pred, timeout=10.0):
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


def plan_arrays(msg):
    """/planned_trajectory as arrays: times [s], positions, quaternions, linear velocities,
    linear accelerations."""
    t, p, q, v, a = [], [], [], [], []
    for pt in msg.points:
        assert len(pt.transforms) == len(pt.velocities) == len(pt.accelerations) == 1
        tf, tw, ac = pt.transforms[0], pt.velocities[0], pt.accelerations[0]
        t.append(pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9)
        p.append([tf.translation.x, tf.translation.y, tf.translation.z])
        q.append([tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w])
        v.append([tw.linear.x, tw.linear.y, tw.linear.z])
        a.append([ac.linear.x, ac.linear.y, ac.linear.z])
    return tuple(np.array(x) for x in (t, p, q, v, a))


def core_plan(start, targets, limits=LIMITS, stop=True):
    """What the generator should have planned: core.trajectory.plan from `start` (a
    ReferenceSample) through `targets` (positions, tool down), and its samples."""
    traj = plan(start, [Waypoint(np.array(x, float), np.array(DOWN), stop) for x in targets],
                Limits(**limits))
    return traj, sample_plan(traj, 0.02)


def assert_plan_is(msg, start_ns, traj, samples):
    """The message is the core plan's samples, stamped with its start, every 20 ms."""
    assert ns_of(msg.header.stamp) == start_ns
    assert msg.header.frame_id == 'odom' and list(msg.joint_names) == ['ee_link']
    t, p, q, v, a = plan_arrays(msg)
    assert len(t) == len(samples.times)
    assert t[0] == 0.0 and np.allclose(np.diff(t)[:-1], 0.02, atol=1e-9)
    assert 0 < t[-1] - t[-2] <= 0.02 + 1e-9
    assert t[-1] == pytest.approx(traj.duration, abs=1e-9)
    assert np.allclose(t, samples.times, atol=1e-9)            # ns rounding
    assert np.abs(p - samples.positions).max() < 1e-12
    assert np.abs(q - samples.quaternions).max() < 1e-12
    assert np.abs(v - samples.linear_velocities).max() < 1e-12
    assert np.abs(a - samples.linear_accelerations).max() < 1e-12
    return t, p, v, a


def test_plan_published_rejections_leave_it_alone_statuses_follow_the_controller(graph,
                                                                                probe):
    node = graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    # a goal before any state is rejected: the tool's pose is unknown
    plant.publish_clock(plant.t)
    plant.goal.publish(goal_msg([home_pose() + [0.1, 0, 0]]))
    st = plant.wait_status(lambda s: s['goal_id'] == '1')
    assert st['state'] == 'rejected' and st['code'] == 'NO_STATE', st
    plant.start()
    home, quat = home_pose(), home_quat()
    hold_path = probe.messages['/planned_path'][-1]
    here = hold_path.poses[0].pose.position
    assert np.allclose([here.x, here.y, here.z], home, atol=1e-9)
    for _ in range(3):
        plant.tick()
    target = home + [0.15, 0.05, 0.0]
    plant.goal.publish(goal_msg([target]))
    st = plant.wait_status(lambda s: s['state'] == 'accepted')
    assert st['goal_id'] == '2' and st['code'] == 'OK'
    start_ns = int(round(float(st['start_time']) * 1e9))
    # an untimed goal starts at the generator's now: the newest /clock it has (the last ticks)
    assert plant.t - 40_000_000 <= start_ns <= plant.t
    msg = plant.wait_plan(start_ns)
    traj, samples = core_plan(ReferenceSample.at_rest(home, quat), [target])
    assert float(st['duration']) == pytest.approx(traj.duration, abs=1e-6)
    t, p, v, a = assert_plan_is(msg, start_ns, traj, samples)
    # first sample: the tool's pose at rest; last: the waypoint at rest
    assert np.allclose(p[0], home, atol=1e-12) and not v[0].any() and not a[0].any()
    assert np.allclose(p[-1], target, atol=1e-9) and np.allclose(v[-1], 0, atol=1e-12) \
        and np.allclose(a[-1], 0, atol=1e-12)
    plans_before = len(plant.plans())
    # the controller starts it: executing
    plant.tick()
    plant.report(start_ns, 'executing', plan_time=0.01)
    plant.wait_status(lambda s: s['goal_id'] == '2' and s['state'] == 'executing')
    too_far = home + [0.0, 10.5, 0.0]     # 1.2 m to the side is taken: the base turns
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
        (goal_msg([too_far]), 'OUT_OF_REACH_HORIZONTAL', 'within 10 m of it'),
        (goal_msg([home + [1.0, 0, 0]], times=[0.5]), 'INFEASIBLE_TIMING', '0.5 s given'),
        (goal_msg([target], times=[1.0], stamp_ns=plant.t - 50 * 10**9), 'STAMP_IN_PAST',
         'lies in the past'),
    ]
    for i, (goal, code, words) in enumerate(cases):
        goal_id = str(i + 3)
        plant.goal.publish(goal)
        st = plant.wait_status(lambda s, g=goal_id: s['goal_id'] == g)
        assert st['state'] == 'rejected', st
        assert st['code'] == code, st
        assert words in st['reason'], st
        plant.tick()     # time goes on between rejections, the goal keeps executing
        plant.report(start_ns, 'executing', plan_time=(plant.t - start_ns) * 1e-9)
    log = node.log_text()
    for _, code, _ in cases:
        assert f'rejected: {code}:' in log, code
    # a rejected goal publishes no plan: the controller's plan was never replaced
    probe.spin_for(0.2)
    assert len(plant.plans()) == plans_before
    assert not [s for s in plant.statuses() if s['goal_id'] == '2' and s['state'] in
                ('preempted', 'aborted', 'succeeded')]
    # the controller reports the plan done: succeeded, with the time lost to speed scaling
    plant.tick()
    plant.report(start_ns, 'done', plan_time=traj.duration, time_lost=0.046)
    st = plant.wait_status(lambda s: s['goal_id'] == '2' and s['state'] == 'succeeded')
    assert 'final waypoint reached' in st['reason'] and '0.046 s' in st['reason'], st
    last = probe.messages['/trajectory_status'][-1]
    assert {kv.key: kv.value for kv in last.status[0].values}['state'] == 'succeeded'
    path = probe.messages['/planned_path'][-1]
    end = path.poses[-1].pose.position
    assert np.allclose([end.x, end.y, end.z], target, atol=1e-9)
    # a status of another plan (an unknown start) changes nothing
    plant.report(start_ns + 1, 'aborted', reason='not ours')
    probe.spin_for(0.3)
    assert not [s for s in plant.statuses() if s['state'] == 'aborted']


def test_preempting_goal_starts_where_the_controller_is_without_a_jump(graph, probe):
    graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    plant.start()
    home, quat = home_pose(), home_quat()
    plant.goal.publish(goal_msg([home + [0.4, 0.0, 0.0]]))
    st1 = plant.wait_status(lambda s: s['state'] == 'accepted' and s['goal_id'] == '1')
    start1 = int(round(float(st1['start_time']) * 1e9))
    first, _ = core_plan(ReferenceSample.at_rest(home, quat), [home + [0.4, 0.0, 0.0]])
    plant.wait_plan(start1)
    # a goal replacing one not started yet: the first is preempted before it started
    plant.tick()
    plant.goal.publish(goal_msg([home + [0.4, 0.0, 0.0]]))
    st = plant.wait_status(lambda s: s['state'] == 'accepted' and s['goal_id'] == '2')
    plant.wait_status(lambda s: s['goal_id'] == '1' and s['state'] == 'preempted')
    start2 = int(round(float(st['start_time']) * 1e9))
    plant.wait_plan(start2)
    # the controller executes goal 2 (the same line from home) and is 0.8 s in, cruising
    plan_time = 0.0
    for _ in range(80):
        plant.tick()
        plan_time = (plant.t - start2) * 1e-9
    ref_stamp = plant.t
    plant.track(first.sample(plan_time), plan_time)
    plant.report(start2, 'executing', plan_time=plan_time)
    plant.wait_status(lambda s: s['goal_id'] == '2' and s['state'] == 'executing')
    assert np.linalg.norm(first.sample(plan_time).linear_velocity) > 0.2
    probe.spin_for(0.2)        # the /reference is in before the goal
    second = home + [0.2, 0.2, 0.1]          # turn left and up while moving forward
    plant.tick(1_000_000)
    plant.goal.publish(goal_msg([second]))
    st3 = plant.wait_status(lambda s: s['state'] == 'accepted' and s['goal_id'] == '3')
    start3 = int(round(float(st3['start_time']) * 1e9))
    assert ref_stamp <= start3 <= plant.t
    msg = plant.wait_plan(start3)
    t, p, _, v, a = plan_arrays(msg)
    # it starts from the plan the controller executes, continued at f = 1 to its start
    there = first.sample(plan_time + (start3 - ref_stamp) * 1e-9)
    assert np.allclose(p[0], there.position, atol=1e-9)
    assert np.allclose(v[0], there.linear_velocity, atol=1e-9)
    assert np.allclose(a[0], there.linear_acceleration, atol=1e-9)
    assert np.allclose(p[-1], second, atol=1e-9) and np.allclose(v[-1], 0, atol=1e-12)
    # within the limits throughout: no jump (velocity and acceleration norms)
    speed, accel = np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)
    assert speed.max() <= LIMITS['linear_velocity'] * (1 + 1e-6)
    assert accel.max() <= LIMITS['linear_acceleration'] * (1 + 1e-6)
    jerk = np.linalg.norm(np.diff(a, axis=0), axis=1) / np.diff(t)
    assert jerk.max() <= LIMITS['linear_jerk'] * (1 + 1e-6)
    # goal 3 is still pending: goal 2 goes on until the controller starts goal 3
    assert not [s for s in plant.statuses() if s['goal_id'] == '2' and s['state'] != 'executing'
                and s['state'] != 'accepted']
    plant.tick()
    plant.report(start3, 'executing', plan_time=0.01)
    plant.wait_status(lambda s: s['goal_id'] == '2' and s['state'] == 'preempted')
    plant.wait_status(lambda s: s['goal_id'] == '3' and s['state'] == 'executing')
    plant.tick()
    plant.report(start3, 'done', plan_time=float(st3['duration']))
    plant.wait_status(lambda s: s['goal_id'] == '3' and s['state'] == 'succeeded')
    states = [(s['goal_id'], s['state']) for s in plant.statuses()]
    assert ('2', 'succeeded') not in states and ('1', 'succeeded') not in states
    assert ('1', 'executing') not in states


def test_a_tip_aborts_the_goal_and_later_goals_are_rejected(graph, probe):
    node = graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    plant.start()
    target = home_pose() + [0.3, 0.0, 0.0]
    plant.goal.publish(goal_msg([target]))
    st = plant.wait_status(lambda s: s['state'] == 'accepted' and s['goal_id'] == '1')
    start = int(round(float(st['start_time']) * 1e9))
    plant.tick()
    plant.report(start, 'executing', plan_time=0.01)
    plant.wait_status(lambda s: s['goal_id'] == '1' and s['state'] == 'executing')
    plant.tick()
    plant.tip()
    st = plant.wait_status(lambda s: s['goal_id'] == '1' and s['state'] == 'aborted')
    assert 'the plant reports tipped' in st['reason'] and 'roll 0.31 rad' in st['reason'], st
    plant.tick()
    plant.goal.publish(goal_msg([target]))
    st = plant.wait_status(lambda s: s['goal_id'] == '2')
    assert st['state'] == 'rejected' and st['code'] == 'ROBOT_TIPPED', st
    assert 'tipped' in st['reason']
    assert 'rejected: ROBOT_TIPPED:' in node.log_text()
    # the controller then reporting the plan aborted adds no second verdict for goal 1
    plant.report(start, 'aborted', reason='the plant reports tipped')
    probe.spin_for(0.3)
    assert len([s for s in plant.statuses() if s['goal_id'] == '1' and
                s['state'] == 'aborted']) == 1


def test_the_controller_aborting_the_plan_aborts_the_goal(graph, probe):
    graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    plant.start()
    plant.goal.publish(goal_msg([home_pose() + [0.3, 0.0, 0.0]]))
    st = plant.wait_status(lambda s: s['state'] == 'accepted' and s['goal_id'] == '1')
    start = int(round(float(st['start_time']) * 1e9))
    plant.tick()
    plant.report(start, 'executing', plan_time=0.01)
    plant.tick()
    plant.report(start, 'aborted', plan_time=0.02, reason='stale inputs: zmp,com')
    st = plant.wait_status(lambda s: s['goal_id'] == '1' and s['state'] == 'aborted')
    assert st['reason'] == 'stale inputs: zmp,com', st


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


def test_send_goal_paper_is_accepted_and_its_plan_ends_at_the_final_waypoint(graph, probe):
    graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    plant.start()
    # send_goal starts relative goals from the tool's reference: the controller's /reference
    plant.hold = ReferenceSample.at_rest(home_pose(), home_quat())
    code, out = run_send_goal(probe, plant, '-w', '0.6,0,2.5')
    assert code == 1 and 'rejected' in out and 'OUT_OF_REACH_HEIGHT' in out, out
    assert plant.plans() == []                   # a rejected goal is not handed over
    code, out = run_send_goal(probe, plant, 'paper')
    assert code == 0, out
    assert 'accepted' in out and 'linear_velocity=0.1' in out, out
    st = plant.wait_status(lambda s: s['state'] == 'accepted')
    start_ns = int(round(float(st['start_time']) * 1e9))
    msg = plant.wait_plan(start_ns)
    scenario = yaml.safe_load(scenario_path('paper').read_text())
    final = np.array(scenario['goal']['waypoints'][-1]['position'])
    t, p, _, v, a = plan_arrays(msg)
    assert np.allclose(p[0], home_pose(), atol=1e-9)
    assert np.allclose(p[-1], final, atol=1e-9) and np.allclose(v[-1], 0) \
        and np.allclose(a[-1], 0)
    assert np.allclose(np.diff(t)[:-1], 0.02, atol=1e-9)
    speeds, accels = np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)
    assert 0.09 < speeds.max() <= 0.1 + 1e-9      # the scenario's limits were applied
    assert accels.max() <= 1.0 + 1e-9
    assert 25.0 < float(st['duration']) < 35.0   # about 30 s, like the paper's run
    assert t[-1] == pytest.approx(float(st['duration']), abs=1e-6)


def test_a_goal_too_fast_is_re_timed_and_one_timed_too_tightly_is_unstable_timing(graph,
                                                                                   probe):
    from zmp_mm_control.core.zmp_prediction import StabilityLimits, com_in_base
    graph.start('trajectory_generator', params=PARAMS)
    plant = FakePlant(probe)
    plant.connect()
    plant.start()
    plant.hold = ReferenceSample.at_rest(home_pose(), home_quat())
    fast = ('-w', '1.5,0,0', '--relative', '--limit', 'linear_velocity=1.0',
            '--limit', 'linear_acceleration=3.0')
    code, out = run_send_goal(probe, plant, *fast)
    assert code == 0 and 're-timed for stability: linear acceleration 3 -> ' in out, out
    st = plant.wait_status(lambda s: s['state'] == 'accepted')
    # what the core check gives for this start (test/core/test_zmp_prediction.py checks that
    # against a hand computation): the node used the joint states it was sent
    model = RobotModel.from_urdf()
    com = com_in_base(model, HOME)
    stab = StabilityLimits.from_model(model)
    k = stab.traction_coefficient * com[2] / 0.45
    bound = 9.81 * ((com[0] + k * 0.45) / (1 + k) - stab.model_margin - com[0]) / com[2]
    retimed = float(st['retimed_acceleration'])
    assert 0.95 * bound <= retimed <= bound, (retimed, bound)
    assert float(st['predicted_traction']) >= stab.model_margin - 1e-4
    assert float(st['predicted_margin']) > stab.band + stab.model_margin
    msg = plant.wait_plan(int(round(float(st['start_time']) * 1e9)))
    _, _, _, _, a = plan_arrays(msg)
    assert np.linalg.norm(a, axis=1).max() <= retimed + 1e-4     # the status: 4 decimals
    # the same goal timed too tightly: refused, naming the point and the predicted margin
    code, out = run_send_goal(probe, plant, *fast, '--times', '2.0')
    assert code == 1 and 'UNSTABLE_TIMING' in out and 'point 0: predicted ZMP margin' in out, out
    assert plant.wait_status(lambda s: s['code'] == 'UNSTABLE_TIMING')['state'] == 'rejected'
    # with the check off (stability.check false) it is taken at 3 m/s^2
    code, out = run_send_goal(probe, plant, *fast, '--times', '2.0', '--stability-check', 'off')
    assert code == 0 and 'stability check: off' in out, out
    st = plant.wait_status(lambda s: s['state'] == 'accepted' and s['timed'] == 'true')
    assert 'retimed_acceleration' not in st and 'predicted_margin' not in st
    _, _, _, _, a = plan_arrays(plant.wait_plan(int(round(float(st['start_time']) * 1e9))))
    assert np.linalg.norm(a, axis=1).max() == pytest.approx(3.0, abs=1e-6)
