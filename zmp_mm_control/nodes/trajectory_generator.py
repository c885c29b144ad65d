"""trajectory_generator: /goal_trajectory -> the accepted plan on /planned_trajectory.

A goal is validated and planned once (``core/goal_validation.py``, ``core/trajectory.py``); the
accepted plan goes to the controller as timed samples (``/planned_trajectory``, latched,
header stamp = the plan's start in sim time; core/sampled_trajectory.py), which follows it with
speed scaling. The generator has no per-tick work: it learns the tool's reference from the
controller's ``/reference`` (where a new plan starts), the plan's progress from
``/controller/status`` and a tip from ``/plant/status``, and reports on ``/trajectory_status``
(diagnostic_msgs/DiagnosticArray with one status, latched): accepted / rejected / executing /
succeeded / preempted / aborted. ``/planned_path`` (latched) is for views. docs/trajectory.md.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.goal_validation import (
    Code,
    Context,
    Goal,
    GoalPoint,
    Problem,
    Verdict,
    Workspace,
    check_size,
    goal_digest,
    validate_goal,
)
from ..core.model import ARM_JOINTS, RobotModel, yaw_from_quaternion
from ..core.plan_executor import SETTLING
from ..core.sampled_trajectory import sample_plan
from ..core.supervisor import TipLatch
from ..core.trajectory import Limits, ReferenceSample, Trajectory, hold
from ..core.zmp_prediction import StabilityLimits, com_in_base
from ..ros.common import (
    CLOCK_QOS,
    LATCHED_QOS,
    ParameterError,
    ParameterSpec,
    declare_parameters,
    in_range,
    input_qos,
    is_bool,
    mode_spec,
    ns_to_stamp,
    positive,
    run_node,
    stamp_to_ns,
)
from ..ros.diagnostics import Diagnostics
from ..ros.plan_cdr import encode_plan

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
        mode_spec('lockstep or realtime: realtime takes only the newest /clock, state and '
                  '/reference samples [-]'),
        ParameterSpec('workspace.min_height', 0.05,
                      'lowest waypoint height of the tool point above the ground [m]',
                      in_range(0.0, 1.0)),
        ParameterSpec('workspace.reach_margin', 0.05,
                      'kept off the fully stretched arm when checking reach [m]',
                      in_range(0.0, 0.5)),
        ParameterSpec('workspace.max_distance', 10.0,
                      "a waypoint's horizontal distance from the base, at most (the base turns "
                      'and drives to any other; OUT_OF_REACH_HORIZONTAL) [m]',
                      in_range(0.1, 100.0)),
        ParameterSpec('workspace.joint_margin', 0.25,
                      'every pose of a plan must be reachable with each arm joint this far '
                      'inside its limits [rad] (OUT_OF_REACH_JOINT_LIMITS)', in_range(0.0, 1.0)),
        ParameterSpec('workspace.reach_band', 0.12,
                      "... with the base where the controller's reach loop keeps it: the tool's "
                      'reach from the arm mount within this of its start value [m] (the '
                      "controller's reach_deadband plus what its spring lets pass)",
                      in_range(0.0, 2.0)),
        ParameterSpec('workspace.bearing_band', 0.25,
                      "... and the tool's bearing from the heading within this [rad]",
                      in_range(0.0, 3.2)),
        ParameterSpec('stability.check', True,
                      "the plan's ZMP, predicted with the nominal model, must keep the safety "
                      'band: an untimed goal is re-timed, a timed one that cannot is '
                      'UNSTABLE_TIMING (docs/zmp_prediction.md) [-]', is_bool),
        ParameterSpec('stability.band', StabilityLimits.band,
                      "the predicted ZMP this far inside the support polygon's edges, plus "
                      "model_margin (the controller's zmp_band) [m]", in_range(0.0, 0.2)),
        ParameterSpec('stability.model_margin', StabilityLimits.model_margin,
                      'kept besides the band and behind the traction front for what the rigid '
                      'model does not know [m]', in_range(0.0, 0.2)),
        ParameterSpec('stability.traction_coefficient', StabilityLimits.traction_coefficient,
                      "wheel-floor friction the braking prediction counts on (the controller's "
                      'traction_coefficient; 0: no traction front) [-]', in_range(0.0, 2.0)),
        ParameterSpec('quaternion_tolerance', 1e-3,
                      'accepted | |q| - 1 | of goal orientations [-]', in_range(1e-9, 0.1)),
        ParameterSpec('blend', True,
                      'pass-through waypoints are blended (true) or stopped at (false) [-]',
                      is_bool),
        ParameterSpec('plan_spacing', 0.02,
                      'time between the samples of /planned_trajectory [s] (the controller '
                      'interpolates them exactly to about 1 um)', in_range(0.001, 0.1)),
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


class _ActiveGoal:
    def __init__(self, goal_id: str, digest: str, verdict: Verdict):
        self.goal_id = goal_id
        self.digest = digest
        self.verdict = verdict
        self.trajectory: Trajectory = verdict.trajectory
        self.start_ns = verdict.start_ns
        self.end_ns = verdict.start_ns + int(round(verdict.trajectory.duration * 1e9))
        self.started = False
        self.settling = False      # said on /trajectory_status that it waits for the robot

    def sample(self, t_ns: int) -> ReferenceSample:
        return self.trajectory.sample((t_ns - self.start_ns) / 1e9)


class TrajectoryGenerator(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.model = RobotModel.from_urdf()
        self._params = declare_parameters(self, parameter_specs(), self._on_params)
        self._apply_params(self._params)
        self.joint_positions: dict[str, float] | None = None
        self.base_pose: tuple | None = None      # (x, y, yaw) from /odom
        self.last_tick_ns: int | None = None
        self.hold_traj: Trajectory | None = None
        self.active: _ActiveGoal | None = None   # the plan the controller executes
        self.pending: _ActiveGoal | None = None  # accepted, handed over, not started yet
        self.goal_count = 0
        self._tracked: tuple[int, ReferenceSample, float] | None = None   # /reference
        self.tip = TipLatch()     # the plant's tip report: no goal accepted after it
        self._raw_state: dict[str, bytes] = {}   # the newest /joint_states, /odom, unparsed

        self.pub_plan = self.create_publisher(MultiDOFJointTrajectory, 'planned_trajectory',
                                              LATCHED_QOS)
        self.pub_path = self.create_publisher(Path, 'planned_path', LATCHED_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, 'trajectory_status',
                                                LATCHED_QOS)
        self.diagnostics = Diagnostics(self, 'goal', 'ee_link')
        realtime = self._params['mode'] == 'realtime'
        inputs = input_qos(self._params['mode'])   # realtime: the newest samples, no backlog
        self.create_subscription(Clock, 'clock', self._on_clock,
                                 inputs if realtime else CLOCK_QOS)
        # The state is needed only for the pose to start from before the controller tracks
        # anything, and to validate a goal: taken serialized, deserialized only then.
        self.create_subscription(JointState, 'joint_states',
                                 lambda data: self._on_raw_state('joint_states', data),
                                 inputs, raw=True)
        self.create_subscription(Odometry, 'odom', lambda data: self._on_raw_state('odom', data),
                                 inputs, raw=True)
        self.create_subscription(MultiDOFJointTrajectory, 'reference', self._on_reference_raw,
                                 inputs, raw=True)
        self.create_subscription(DiagnosticArray, 'controller/status', self._on_controller,
                                 10)
        self.create_subscription(DiagnosticArray, 'plant/status', self._on_plant, 10)
        self.create_subscription(MultiDOFJointTrajectory, 'goal_trajectory', self._on_raw_goal,
                                 GOAL_QOS, raw=True)
        self._raw_reference: bytes | None = None
        self.get_logger().info(
            f'ready: limits {self._limits}, workspace: shoulder '
            f'{self._workspace.shoulder_height:.3f} m high, reach {self._workspace.reach:.3f} m, '
            f'goals within {self._workspace.max_distance:g} m of the base')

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
                                               margin=float(p['workspace.reach_margin']),
                                               max_distance=float(p['workspace.max_distance']),
                                               joint_margin=float(p['workspace.joint_margin']),
                                               reach_band=float(p['workspace.reach_band']),
                                               bearing_band=float(p['workspace.bearing_band']))
        self._stability = None
        if p['stability.check']:
            self._stability = StabilityLimits.from_model(
                self.model, band=float(p['stability.band']),
                model_margin=float(p['stability.model_margin']),
                traction_coefficient=float(p['stability.traction_coefficient']))
            problems = self._stability.problems()
            if problems:
                raise ParameterError('; '.join(problems))
        self._quat_tol = float(p['quaternion_tolerance'])
        self._blend = bool(p['blend'])
        self._plan_spacing = float(p['plan_spacing'])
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
        positions = dict(zip(msg.name, msg.position, strict=False))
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

    def _measured_pose(self):
        q = self.model.configuration(self.base_pose,
                                     [self.joint_positions[n] for n in ARM_JOINTS])
        placement = self.model.ee_placement(q)
        quat = pin.Quaternion(placement.rotation).coeffs()   # [x, y, z, w]
        return np.array(placement.translation), np.array(quat)

    def _capture_hold(self) -> None:
        position, quat = self._measured_pose()
        self.hold_traj = hold(position, quat)
        self.get_logger().info(f'the end-effector is at {position.round(4)}')
        self._publish_path(self.hold_traj, self.last_tick_ns or 0)

    # -- the controller's side --------------------------------------------------------------
    def _on_reference_raw(self, data: bytes) -> None:
        self._raw_reference = data        # decoded only when a goal needs it

    def _reference(self) -> tuple[int, ReferenceSample, float] | None:
        """(stamp [ns], sample, plan time [s]) of the controller's newest /reference."""
        data, self._raw_reference = self._raw_reference, None
        if data is not None:
            msg = deserialize_message(data, MultiDOFJointTrajectory)
            if msg.points and msg.points[0].transforms:
                pt = msg.points[0]
                tf = pt.transforms[0]
                v = pt.velocities[0] if pt.velocities else Twist()
                a = pt.accelerations[0] if pt.accelerations else Twist()
                q = np.array([tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w])
                sample = ReferenceSample(np.array(_vec(tf.translation)), q / np.linalg.norm(q),
                                         np.array(_vec(v.linear)), np.array(_vec(v.angular)),
                                         np.array(_vec(a.linear)), np.array(_vec(a.angular)))
                self._tracked = (stamp_to_ns(msg.header.stamp), sample,
                                 pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9)
        return self._tracked

    def _source_at(self, t_ns: int) -> ReferenceSample:
        """Where the tool's reference will be at t_ns as far as the generator knows: the plan
        executing, continued from the plan time the controller reached (at f = 1 from there);
        else the pose the controller holds (or the measured pose before it tracks anything)."""
        tracked = self._reference()
        if tracked is None:
            return self.hold_traj.sample(0.0)
        stamp, sample, plan_time = tracked
        goal = self.active
        if goal is not None and stamp >= goal.start_ns:
            return goal.trajectory.sample(plan_time + max(t_ns - stamp, 0) * 1e-9)
        return ReferenceSample.at_rest(sample.position, sample.quaternion)

    def _on_clock(self, msg: Clock) -> None:
        t = stamp_to_ns(msg.clock)
        if self.last_tick_ns is not None and t < self.last_tick_ns:
            self._time_went_back(t)
        self.last_tick_ns = t

    def _time_went_back(self, t: int) -> None:
        reason = f'sim time went back from {self.last_tick_ns / 1e9:.6f} s to {t / 1e9:.6f} s'
        self._parse_state()
        for g in (self.active, self.pending):
            if g is not None:
                self._status(ABORTED, g, Code.OK, reason, level=DiagnosticStatus.ERROR,
                             stamp_ns=t)
                self.get_logger().error(f'goal {g.goal_id} aborted: {reason}')
        self.active = self.pending = None
        self._tracked = self._raw_reference = None
        self.hold_traj = None
        if self._state_known():
            self._capture_hold()

    def _on_controller(self, msg: DiagnosticArray) -> None:
        """The plan's progress as the controller reports it -> the goal's status."""
        for status in msg.status:
            v = {kv.key: kv.value for kv in status.values}
            t = stamp_to_ns(msg.header.stamp)
            start = int(v['plan_start']) if v.get('plan_start') else None
            active = self.active
            if active is not None and active.started and start != active.start_ns and \
                    (self.pending is None or start != self.pending.start_ns):
                # a controller that restarted does not resume a plan: it holds
                self._abort(active, 'the controller no longer follows this plan (it '
                            'restarted?): holding', t)
            pending = self.pending
            if pending is not None and v.get('plan_reason') == SETTLING and \
                    v.get('plan_pending') == str(pending.start_ns) and not pending.settling:
                pending.settling = True      # said once: the goal waits for the robot
                self._status(ACCEPTED, pending, Code.OK, SETTLING, stamp_ns=t)
            if start is None:
                continue
            state = v.get('plan_state', '')
            goal = self._goal_starting_at(start)
            if goal is None:
                continue
            if goal is self.pending and state in ('executing', 'done', 'aborted'):
                if self.active is not None:
                    self._finish(self.active, PREEMPTED, f'preempted by goal {goal.goal_id}', t)
                self.active, self.pending = goal, None
            if goal is not self.active:
                continue
            if not goal.started and state in ('executing', 'done'):
                goal.started = True
                settle = v.get('plan_settle', '')
                reason = '; '.join(r for r in (goal.verdict.reason, settle) if r)
                self._status(EXECUTING, goal, Code.OK, reason, stamp_ns=t)
            if state == 'done':
                self._finish(goal, SUCCEEDED, 'final waypoint reached (time lost to speed '
                             f"scaling {float(v.get('time_lost', 0)):.3f} s)", t)
                self.active = None
            elif state == 'aborted':
                self._abort(goal, v.get('plan_reason') or 'the controller aborted the plan', t)

    def _goal_starting_at(self, start_ns: int):
        for goal in (self.pending, self.active):
            if goal is not None and goal.start_ns == start_ns:
                return goal
        return None

    def _on_plant(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            v = {kv.key: kv.value for kv in status.values}
            if self.tip.report(v, status.message):
                t = stamp_to_ns(msg.header.stamp)
                for goal in (self.active, self.pending):
                    if goal is not None:
                        self._abort(goal, f'the plant reports tipped: {self.tip.reason}', t)
                self.active = self.pending = None

    def _abort(self, goal: _ActiveGoal, reason: str, t: int) -> None:
        self._finish(goal, ABORTED, reason, t, level=DiagnosticStatus.ERROR)
        self.get_logger().error(f'goal {goal.goal_id} aborted: {reason}')
        if goal is self.active:
            self.active = None
        if goal is self.pending:
            self.pending = None

    def _finish(self, goal: _ActiveGoal, state: str, reason: str, t: int,
                level=DiagnosticStatus.OK) -> None:
        self._status(state, goal, Code.OK, reason, level=level, stamp_ns=t)

    # -- goals ------------------------------------------------------------------------------
    def _on_raw_goal(self, data: bytes) -> None:
        """A goal over MAX_GOAL_BYTES is refused before it is deserialized (no digest)."""
        too_large = check_size(0, len(data))
        if too_large is None:
            self._on_goal(deserialize_message(data, MultiDOFJointTrajectory))
            return
        self.goal_count += 1
        self.get_logger().error(f'goal {self.goal_count} rejected: {too_large.code.name}: '
                                f'{too_large.reason}')
        self._status(REJECTED, None, too_large.code, too_large.reason,
                     level=DiagnosticStatus.ERROR, stamp_ns=self.last_tick_ns or 0,
                     goal_id=str(self.goal_count))

    def _on_goal(self, msg: MultiDOFJointTrajectory) -> None:
        self.goal_count += 1
        goal_id = str(self.goal_count)
        goal = goal_from_msg(msg)
        digest = goal_digest(goal)
        now = self.last_tick_ns if self.last_tick_ns is not None else 0
        self._parse_state()
        if self.tip.tipped:
            verdict = Verdict(code=Code.ROBOT_TIPPED, reason='the plant reports the robot '
                              f'tipped ({self.tip.reason}): no goal is accepted',
                              problems=[Problem(Code.ROBOT_TIPPED, 'tipped')])
        elif not self._state_known() or self.hold_traj is None:
            verdict = Verdict(code=Code.NO_STATE, reason='no /joint_states and /odom received '
                              'yet: the current end-effector pose is unknown',
                              problems=[Problem(Code.NO_STATE, 'no state')])
        else:
            com = com_in_base(self.model, [self.joint_positions[n] for n in ARM_JOINTS])
            ctx = Context(now_ns=now, base_pose=self.base_pose, state_at=self._source_at,
                          com=com)
            verdict = validate_goal(goal, ctx, self._limits, self._workspace,
                                    quaternion_tolerance=self._quat_tol, blend=self._blend,
                                    stability=self._stability)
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
        self._publish_plan(new)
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
            pred = goal.verdict.prediction
            if pred is not None:
                # check 6 (core/zmp_prediction.py): the predicted least margins [m]
                values.update(predicted_margin=f'{pred.margin:.4f}',
                              predicted_traction=f'{pred.traction:.4f}',
                              predicted_time=f'{pred.time:.3f}')
            if goal.verdict.retimed is not None:
                values.update(retimed_acceleration=f'{goal.verdict.retimed[1]:.4f}')
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = ns_to_stamp(stamp_ns)
        arr.status = [st]
        self.pub_status.publish(arr)
        self.diagnostics.publish(arr)

    def _publish_plan(self, goal: _ActiveGoal) -> None:
        # written as CDR bytes (ros/plan_cdr.py): message objects for a long plan took ~100 ms
        samples = sample_plan(goal.trajectory, self._plan_spacing)
        self.pub_plan.publish(encode_plan(goal.start_ns, samples))

    def _publish_path(self, traj: Trajectory, start_ns: int) -> None:
        n = max(int(math.ceil(traj.duration / self._path_dt)), 0) + 1
        ts = np.linspace(0.0, traj.duration, n) if n > 1 else np.zeros(1)
        s = traj.sample_many(ts)
        path = Path()
        path.header.stamp = ns_to_stamp(start_ns)
        path.header.frame_id = 'odom'
        for t, p, q in zip(ts, s['position'], s['quaternion'], strict=False):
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
