"""trajectory_generator: /goal_trajectory -> /reference every control tick (lockstep).

Subscribes ``/clock`` explicitly (every tick, deterministic), ``/joint_states`` + ``/odom`` (the
current end-effector pose by forward kinematics of the core model while idle) and
``/goal_trajectory``. Publishes ``/reference`` stamped with each control tick's sim time,
``/planned_path`` (latched) and ``/trajectory_status`` (diagnostic_msgs/DiagnosticArray with one
status, latched). The math is in ``core/trajectory.py`` and ``core/goal_validation.py``; the
interface is described in docs/trajectory.md.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Transform, Twist
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from ..core.goal_validation import (Code, Context, Goal, GoalPoint, Problem, Verdict,
                                    Workspace, goal_digest, validate_goal)
from ..core.model import ARM_JOINTS, RobotModel, yaw_from_quaternion
from ..core.trajectory import Limits, ReferenceSample, Trajectory, hold
from ..ros.common import (CLOCK_QOS, LATCHED_QOS, STATE_QOS, ParameterError, ParameterSpec,
                      declare_parameters, in_range, is_bool, non_negative, ns_to_stamp,
                      positive, run_node, stamp_to_ns)
from ..ros.diagnostics import Diagnostics

NODE_NAME = 'trajectory_generator'
# Deep enough that a burst of goals is queued, not dropped unseen: a KEEP_LAST reader that is
# full drops the oldest goal before the callback takes it (no verdict, no goal id). With depth
# 10, 50 of a burst of 60 goals got no verdict (test/faults/test_floods.py).
GOAL_QOS = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE)

# Status states (the ``state`` value of /trajectory_status)
ACCEPTED, REJECTED, EXECUTING = 'accepted', 'rejected', 'executing'
SUCCEEDED, PREEMPTED, ABORTED, HOLDING = 'succeeded', 'preempted', 'aborted', 'holding'

LIMIT_NAMES = ('linear_velocity', 'linear_acceleration', 'linear_jerk',
               'angular_velocity', 'angular_acceleration', 'angular_jerk')
_LIMIT_UNITS = dict(linear_velocity=('m/s', 5.0), linear_acceleration=('m/s^2', 50.0),
                    linear_jerk=('m/s^3', 1e4), angular_velocity=('rad/s', 10.0),
                    angular_acceleration=('rad/s^2', 100.0), angular_jerk=('rad/s^3', 1e4))
_LIMIT_DEFAULTS = dict(linear_velocity=0.25, linear_acceleration=1.0, linear_jerk=50.0,
                       angular_velocity=0.5, angular_acceleration=2.0, angular_jerk=50.0)


def _limit_check(hi: float):
    def check(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or not (0 < v <= hi):
            return f'must be a finite number in (0, {hi:g}]'
        return None
    return check


def parameter_specs() -> list[ParameterSpec]:
    specs = [ParameterSpec(f'limits.{n}', _LIMIT_DEFAULTS[n],
                           f'maximum norm of the end-effector {n.replace("_", " ")} '
                           f'[{_LIMIT_UNITS[n][0]}]', _limit_check(_LIMIT_UNITS[n][1]))
             for n in LIMIT_NAMES]
    specs += [
        ParameterSpec('workspace.min_height', 0.05,
                      'lowest waypoint height of the tool point above the ground [m]',
                      in_range(0.0, 1.0)),
        ParameterSpec('workspace.reach_margin', 0.05,
                      'kept off the fully stretched arm when checking reach [m]',
                      in_range(0.0, 0.5)),
        ParameterSpec('quaternion_tolerance', 1e-3,
                      'accepted | |q| - 1 | of goal orientations [-]', in_range(1e-9, 0.1)),
        ParameterSpec('blend', True,
                      'pass-through waypoints are blended (true) or stopped at (false) [-]',
                      is_bool),
        ParameterSpec('control_period', 0.0,
                      'answer /clock ticks whose stamp is a multiple of this; 0 = every '
                      'tick [s]', non_negative),
        ParameterSpec('path_resolution', 0.1,
                      'time between the poses of /planned_path [s]', positive),
    ]
    return specs


def _vec(v) -> tuple:
    return (v.x, v.y, v.z)


def goal_from_msg(msg: MultiDOFJointTrajectory) -> Goal:
    """The message as plain data for core.goal_validation."""
    points = []
    for pt in msg.points:
        points.append(GoalPoint(
            positions=tuple(_vec(t.translation) for t in pt.transforms),
            quaternions=tuple((t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w)
                              for t in pt.transforms),
            velocities=tuple(_vec(v.linear) + _vec(v.angular) for v in pt.velocities),
            accelerations=tuple(_vec(a.linear) + _vec(a.angular) for a in pt.accelerations),
            time_from_start_ns=pt.time_from_start.sec * 1_000_000_000
            + pt.time_from_start.nanosec))
    return Goal(joint_names=tuple(msg.joint_names), frame_id=msg.header.frame_id,
                stamp_ns=stamp_to_ns(msg.header.stamp), points=tuple(points))


def _set_vec(dst, v) -> None:
    x, y, z = np.asarray(v, dtype=float).tolist()
    dst.x, dst.y, dst.z = x, y, z


def reference_msg(sample: ReferenceSample, stamp_ns: int, since_start_ns: int
                  ) -> MultiDOFJointTrajectory:
    """/reference for `sample` at `stamp_ns`, a new message (see fill_reference)."""
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = 'odom'
    msg.joint_names = ['ee_link']
    pt = MultiDOFJointTrajectoryPoint()
    pt.transforms, pt.velocities, pt.accelerations = [Transform()], [Twist()], [Twist()]
    msg.points = [pt]
    return fill_reference(msg, sample, stamp_ns, since_start_ns)


def fill_reference(msg: MultiDOFJointTrajectory, sample: ReferenceSample, stamp_ns: int,
                   since_start_ns: int) -> MultiDOFJointTrajectory:
    """Write `sample` into a message made by reference_msg (no new objects: the generator
    reuses one message every tick)."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    pt = msg.points[0]
    tf = pt.transforms[0]
    _set_vec(tf.translation, sample.position)
    q = np.asarray(sample.quaternion, dtype=float).tolist()
    rot = tf.rotation
    rot.x, rot.y, rot.z, rot.w = q[0], q[1], q[2], q[3]
    vel, acc = pt.velocities[0], pt.accelerations[0]
    _set_vec(vel.linear, sample.linear_velocity)
    _set_vec(vel.angular, sample.angular_velocity)
    _set_vec(acc.linear, sample.linear_acceleration)
    _set_vec(acc.angular, sample.angular_acceleration)
    since = max(int(since_start_ns), 0)
    pt.time_from_start.sec, pt.time_from_start.nanosec = since // 10**9, since % 10**9
    return msg


class _ActiveGoal:
    def __init__(self, goal_id: str, digest: str, verdict: Verdict):
        self.goal_id = goal_id
        self.digest = digest
        self.verdict = verdict
        self.trajectory: Trajectory = verdict.trajectory
        self.start_ns = verdict.start_ns
        self.end_ns = verdict.start_ns + int(round(verdict.trajectory.duration * 1e9))
        self.started = False

    def sample(self, t_ns: int) -> ReferenceSample:
        return self.trajectory.sample((t_ns - self.start_ns) / 1e9)


class TrajectoryGenerator(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.model = RobotModel.from_urdf()
        self._params = declare_parameters(self, parameter_specs(), self._on_params)
        self._apply_params(self._params)
        self.arm_index = None
        self.joint_positions: dict[str, float] | None = None
        self.base_pose: tuple | None = None      # (x, y, yaw) from /odom
        self.last_tick_ns: int | None = None
        self.unanswered_tick_ns: int | None = None
        self.hold_traj: Trajectory | None = None
        self.active: _ActiveGoal | None = None
        self.pending: _ActiveGoal | None = None
        self.goal_count = 0
        self.last_good: ReferenceSample | None = None
        self._answer_cache: tuple[int, MultiDOFJointTrajectory] | None = None   # (tick, msg)
        self._reference_out = reference_msg(hold(np.zeros(3), np.array([0.0, 0, 0, 1]))
                                            .sample(0.0), 0, 0)
        self._raw_state: dict[str, bytes] = {}   # the newest /joint_states, /odom, unparsed

        self.pub_reference = self.create_publisher(MultiDOFJointTrajectory, 'reference',
                                                   STATE_QOS)
        self.pub_path = self.create_publisher(Path, 'planned_path', LATCHED_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, 'trajectory_status',
                                                LATCHED_QOS)
        self.diagnostics = Diagnostics(self, 'goal', 'ee_link')
        self.create_subscription(Clock, 'clock', self._on_clock, CLOCK_QOS)
        # The state is needed only to capture the pose to hold (at start, after time went back)
        # and to validate a goal: taken serialized (no message objects built every tick) and
        # deserialized only then.
        self.create_subscription(JointState, 'joint_states',
                                 lambda data: self._on_raw_state('joint_states', data),
                                 STATE_QOS, raw=True)
        self.create_subscription(Odometry, 'odom', lambda data: self._on_raw_state('odom', data),
                                 STATE_QOS, raw=True)
        self.create_subscription(MultiDOFJointTrajectory, 'goal_trajectory', self._on_goal,
                                 GOAL_QOS)
        self.get_logger().info(
            f'ready: limits {self._limits}, workspace: shoulder '
            f'{self._workspace.shoulder_height:.3f} m high, reach {self._workspace.reach:.3f} m')

    # -- parameters -------------------------------------------------------------------------
    def _on_params(self, changed: dict) -> None:
        merged = dict(self._params)
        merged.update(changed)
        self._apply_params(merged)

    def _apply_params(self, p: dict) -> None:
        limits = Limits(**{n: float(p[f'limits.{n}']) for n in LIMIT_NAMES})
        problems = limits.problems()
        if problems:
            raise ParameterError('; '.join(problems))
        self._limits = limits
        self._workspace = Workspace.from_model(self.model,
                                               min_height=float(p['workspace.min_height']),
                                               margin=float(p['workspace.reach_margin']))
        self._quat_tol = float(p['quaternion_tolerance'])
        self._blend = bool(p['blend'])
        self._period_ns = int(round(float(p['control_period']) * 1e9))
        self._path_dt = float(p['path_resolution'])

    # -- state ------------------------------------------------------------------------------
    def _on_raw_state(self, topic: str, data: bytes) -> None:
        self._raw_state[topic] = data
        if self.hold_traj is None:
            self._parse_state()

    def _parse_state(self) -> None:
        """The newest /joint_states and /odom received, into joint_positions and base_pose."""
        raw, self._raw_state = self._raw_state, {}
        if 'joint_states' in raw:
            self._on_joint_states(deserialize_message(raw['joint_states'], JointState))
        if 'odom' in raw:
            self._on_odom(deserialize_message(raw['odom'], Odometry))

    def _on_joint_states(self, msg: JointState) -> None:
        if not msg.name or len(msg.position) != len(msg.name):
            return
        positions = dict(zip(msg.name, msg.position))
        if not all(n in positions for n in ARM_JOINTS):
            self.get_logger().warn('/joint_states without every arm joint: ignored',
                                   throttle_duration_sec=5.0)
            return
        self.joint_positions = positions
        self._state_arrived()

    def _on_odom(self, msg: Odometry) -> None:
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        self.base_pose = (p.x, p.y, yaw_from_quaternion(o.x, o.y, o.z, o.w))
        self._state_arrived()

    def _state_known(self) -> bool:
        return self.joint_positions is not None and self.base_pose is not None

    def _state_arrived(self) -> None:
        if self.hold_traj is None and self._state_known():
            self._capture_hold()
            if self.unanswered_tick_ns is not None:
                t = self.unanswered_tick_ns
                self.unanswered_tick_ns = None
                self._answer(t)

    def _measured_pose(self):
        q = self.model.configuration(self.base_pose,
                                     [self.joint_positions[n] for n in ARM_JOINTS])
        placement = self.model.ee_placement(q)
        quat = pin.Quaternion(placement.rotation).coeffs()   # [x, y, z, w]
        return np.array(placement.translation), np.array(quat)

    def _capture_hold(self) -> None:
        position, quat = self._measured_pose()
        self.hold_traj = hold(position, quat)
        self.get_logger().info(f'holding at the current end-effector pose {position.round(4)}')
        self._publish_path(self.hold_traj, self.last_tick_ns or 0)

    # -- reference --------------------------------------------------------------------------
    def _source_at(self, t_ns: int) -> ReferenceSample:
        """The reference the generator would publish at t_ns with what it has now."""
        if self.active is not None and t_ns >= self.active.start_ns:
            return self.active.sample(t_ns)
        return self.hold_traj.sample(0.0)

    def _on_clock(self, msg: Clock) -> None:
        t = stamp_to_ns(msg.clock)
        if self.last_tick_ns is not None and t < self.last_tick_ns:
            self._time_went_back(t)
        self.last_tick_ns = t
        if self._period_ns > 0 and t % self._period_ns != 0:
            return
        if self._answer_cache is not None and self._answer_cache[0] == t:
            # the lockstep plant re-publishing the tick it waits on: the same answer again,
            # without a second pass through the goal state machine
            self.pub_reference.publish(self._answer_cache[1])
            return
        if self.hold_traj is None:
            self.unanswered_tick_ns = t     # answered as soon as the state is known
            return
        self._answer(t)

    def _time_went_back(self, t: int) -> None:
        reason = f'sim time went back from {self.last_tick_ns / 1e9:.6f} s to {t / 1e9:.6f} s'
        self._answer_cache = None
        self._parse_state()
        for g in (self.active, self.pending):
            if g is not None:
                self._status(ABORTED, g, Code.OK, reason, level=DiagnosticStatus.ERROR,
                             stamp_ns=t)
                self.get_logger().error(f'goal {g.goal_id} aborted: {reason}')
        self.active = self.pending = None
        self.hold_traj = None
        if self._state_known():
            self._capture_hold()

    def _answer(self, t: int) -> None:
        if self.pending is not None and t >= self.pending.start_ns:
            if self.active is not None:
                self._finish(self.active, PREEMPTED, f'preempted by goal '
                             f'{self.pending.goal_id}', t)
            self.active, self.pending = self.pending, None
        goal = self.active
        if goal is not None and t >= goal.start_ns and not goal.started:
            goal.started = True
            self._status(EXECUTING, goal, Code.OK, goal.verdict.reason, stamp_ns=t)
        try:
            sample = self._source_at(t)
            if not sample.is_finite():
                raise FloatingPointError('non-finite reference sample')
        except Exception as exc:  # noqa: BLE001 -- hold the last good reference, say why
            sample = self.last_good or self.hold_traj.sample(0.0)
            if goal is not None:
                self._finish(goal, ABORTED, f'reference could not be computed: {exc!r}', t,
                             level=DiagnosticStatus.ERROR)
                self.get_logger().error(f'goal {goal.goal_id} aborted: {exc!r}')
            self.hold_traj = hold(sample.position, sample.quaternion)
            self.active = None
            goal = None
        since = t - goal.start_ns if goal is not None and t >= goal.start_ns else 0
        msg = fill_reference(self._reference_out, sample, t, since)   # reused every tick
        self.pub_reference.publish(msg)
        self._answer_cache = (t, msg)
        self.last_good = sample
        if goal is not None and goal.started and t >= goal.end_ns:
            final = goal.trajectory.final_sample
            self.hold_traj = hold(final.position, final.quaternion)
            self._finish(goal, SUCCEEDED, 'final waypoint reached', t)
            self.active = None

    def _finish(self, goal: _ActiveGoal, state: str, reason: str, t: int,
                level=DiagnosticStatus.OK) -> None:
        self._status(state, goal, Code.OK, reason, level=level, stamp_ns=t)

    # -- goals ------------------------------------------------------------------------------
    def _on_goal(self, msg: MultiDOFJointTrajectory) -> None:
        self.goal_count += 1
        goal_id = str(self.goal_count)
        goal = goal_from_msg(msg)
        digest = goal_digest(goal)
        now = self.last_tick_ns if self.last_tick_ns is not None else 0
        self._parse_state()
        if not self._state_known() or self.hold_traj is None:
            verdict = Verdict(code=Code.NO_STATE, reason='no /joint_states and /odom received '
                              'yet: the current end-effector pose is unknown',
                              problems=[Problem(Code.NO_STATE, 'no state')])
        else:
            ctx = Context(now_ns=now, base_pose=self.base_pose, state_at=self._source_at)
            verdict = validate_goal(goal, ctx, self._limits, self._workspace,
                                    quaternion_tolerance=self._quat_tol, blend=self._blend)
        if not verdict.accepted:
            self.get_logger().error(
                f'goal {goal_id} rejected: {verdict.code.name}: {verdict.reason}')
            self._status(REJECTED, None, verdict.code, verdict.reason,
                         level=DiagnosticStatus.ERROR, stamp_ns=now, goal_id=goal_id,
                         digest=digest)
            return
        new = _ActiveGoal(goal_id, digest, verdict)
        if self.pending is not None:
            self._finish(self.pending, PREEMPTED, f'replaced before it started by goal '
                         f'{goal_id}', now)
            self.pending = None
        self.get_logger().info(f'goal {goal_id} accepted: {verdict.reason}, starts at '
                               f'{new.start_ns / 1e9:.6f} s')
        self._status(ACCEPTED, new, Code.OK, verdict.reason, stamp_ns=now)
        self.pending = new
        self._publish_path(new.trajectory, new.start_ns)

    # -- outputs ----------------------------------------------------------------------------
    def _status(self, state: str, goal: _ActiveGoal | None, code: Code, reason: str,
                level=DiagnosticStatus.OK, stamp_ns: int = 0, goal_id: str | None = None,
                digest: str | None = None) -> None:
        st = DiagnosticStatus()
        st.level = level
        st.name = self.get_fully_qualified_name()
        st.hardware_id = 'ee_link'
        st.message = f'{state}: {reason}' if reason else state
        values = dict(state=state, code=code.name, code_value=str(int(code)), reason=reason,
                      goal_id=goal_id or (goal.goal_id if goal else ''),
                      goal_digest=digest or (goal.digest if goal else ''))
        if goal is not None:
            traj = goal.trajectory
            values.update(start_time=f'{goal.start_ns / 1e9:.9f}',
                          duration=f'{traj.duration:.6f}',
                          waypoints=str(len(traj.waypoints)),
                          timed=str(goal.verdict.timed).lower())
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = ns_to_stamp(stamp_ns)
        arr.status = [st]
        self.pub_status.publish(arr)
        self.diagnostics.publish(arr)

    def _publish_path(self, traj: Trajectory, start_ns: int) -> None:
        n = max(int(math.ceil(traj.duration / self._path_dt)), 0) + 1
        ts = np.linspace(0.0, traj.duration, n) if n > 1 else np.zeros(1)
        s = traj.sample_many(ts)
        path = Path()
        path.header.stamp = ns_to_stamp(start_ns)
        path.header.frame_id = 'odom'
        for t, p, q in zip(ts, s['position'], s['quaternion']):
            ps = PoseStamped()
            ps.header.frame_id = 'odom'
            ps.header.stamp = ns_to_stamp(start_ns + int(round(t * 1e9)))
            _set_vec(ps.pose.position, p)
            (ps.pose.orientation.x, ps.pose.orientation.y, ps.pose.orientation.z,
             ps.pose.orientation.w) = (float(c) for c in q)
            path.poses.append(ps)
        self.pub_path.publish(path)


def main(args=None) -> None:
    raise SystemExit(run_node(TrajectoryGenerator, args=args))


if __name__ == '__main__':
    main()
