"""controller: the whole-body controller (``core/controller.py``) behind ROS topics.

Inputs: ``/joint_states`` + ``/odom`` (always), ``/planned_trajectory`` (``use_reference``: the
plan the generator accepted, followed with speed scaling, core/plan_executor.py), ``/zmp`` +
``/com`` (``use_zmp``, for the stability controller), ``/plant/status`` (a tip). Output every
control tick: ``/joint_commands`` stamped with the stamp of the state it answers, ``/reference``
(what it tracked), ``/controller/ee_pose``, ``/controller/ee_twist``,
``/controller/base_command`` (v0, psi0dot), ``/controller/base_acceleration`` (their rates)
and, every ``status_period``, ``/controller/status`` (mode, plan progress, speed scaling) and
``/controller/payload`` (InertiaStamped in ``ee_link``: the payload the DOB sees, mass and COM).

- lockstep: for each state stamp t_k the node waits until it holds every configured input
  stamped t_k, then answers once; a state re-published with the same stamp gets the same answer
  again (the core is not stepped twice).
- realtime: it answers each state once (on its arrival) with the newest other inputs; an input
  older than ``watchdog_timeout`` (sim time) is stale. A stale state brakes. A stale ZMP aborts
  the plan, brakes the base at a bounded deceleration and holds the tool (the controller never
  steers the base on old ZMP data; docs/faults.md).
- the plant reports tipped: the plan is aborted and the controller stays in its safe mode
  (wheels braked; the arm held or limp, ``tip_response``) until it is restarted.
"""
from __future__ import annotations

import array
import struct
from dataclasses import fields

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    AccelStamped,
    InertiaStamped,
    PointStamped,
    PoseStamped,
    Transform,
    Twist,
    TwistStamped,
)
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from ..core.controller import (
    Command,
    ControllerConfig,
    Observation,
    Reference,
    WholeBodyController,
)
from ..core.input_sync import REPEAT, InputSync
from ..core.model import JOINT_NAMES, RobotModel, yaw_from_quaternion
from ..core.parameter_tables import CONTROLLER, SPEED_SCALING
from ..core.plan_executor import EXECUTING, PlanExecutor, settle_error
from ..core.sampled_trajectory import PlanSamples, SampledTrajectory
from ..core.speed_scaling import SpeedScalingConfig, StabilitySignals, joint_limit_slack
from ..core.supervisor import IdleHold, OverrideWatch, StaleZmpStop, TipLatch, label
from ..core.support_polygon import support_polygon_from_urdf
from ..core.trajectory import ReferenceSample
from ..ros import cdr
from ..ros.common import (
    LATCHED_QOS,
    STATE_QOS,
    ParameterError,
    ParameterSpec,
    dataclass_specs,
    dataclass_values,
    declare_parameters,
    input_qos,
    is_bool,
    mode_spec,
    one_of,
    positive,
    realtime_period_spec,
    run_node,
    stamp_to_ns,
)
from ..ros.diagnostics import Diagnostics
from ..ros.plan_cdr import decode_plan

NODE_NAME = 'controller'
_CDR_ERRORS = (cdr.CdrError, struct.error, ValueError)


def _check_config_field(name):
    def check(value):
        try:
            ControllerConfig(**{name: value}).validate()
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None
    return check


def _check_scaling_field(name):
    def check(value):
        try:
            SpeedScalingConfig(**{name: value}).validate()
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None
    return check


class ControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        specs = dataclass_specs(ControllerConfig, CONTROLLER, check=_check_config_field)
        specs += [
            mode_spec('lockstep or realtime (docs/conventions.md)'),
            realtime_period_spec(),
            ParameterSpec('dt', 0.001, '[s] control period (the plant step, or a multiple)',
                          positive, read_only=True),
            ParameterSpec('use_reference', True, 'follow the plans on /planned_trajectory '
                          '(false: hold in place)', is_bool, read_only=True),
            ParameterSpec('use_zmp', False, 'wait for /zmp and /com and steer the base with the '
                          'stability controller (eqs. 28-31)', is_bool, read_only=True),
            ParameterSpec('stability_enabled', True, 'stability controller on (false: the '
                          "reference's feed-forward only, the paper's ablation)", is_bool),
            ParameterSpec('watchdog_timeout', 0.02, '[s sim time] realtime: inputs older than '
                          'this are stale', positive),
            ParameterSpec('status_period', 0.1, '[s sim time] /controller/status period',
                          positive),
            ParameterSpec('base_stop_deceleration', 0.5, '[m/s^2] realtime: deceleration of '
                          'the base to a stop when /zmp goes stale', positive),
            ParameterSpec('stop_angular_deceleration', 2.0, '[rad/s^2] realtime: angular '
                          'deceleration of the base to a stop when /zmp goes stale',
                          positive),
            ParameterSpec('tip_response', 'hold', "the plant reports tipped: wheels braked and "
                          "the arm 'hold' (gravity-compensated, damped) or 'limp' (damped only)",
                          one_of('hold', 'limp')),
        ]
        specs += dataclass_specs(SpeedScalingConfig, SPEED_SCALING, check=_check_scaling_field)
        self.values = declare_parameters(self, specs, on_change=self._on_change)
        self.model = RobotModel.from_urdf()
        self.core = WholeBodyController(self.model, self._config())
        self.stability = self._make_stability()
        self.mode = self.values['mode']
        self.dt = float(self.values['dt'])
        self._joint_index = None
        self.sync = InputSync(self.mode, tuple(self._required()),
                              int(self.values['watchdog_timeout'] * 1e9),
                              period_ns=int(round(self.values['realtime_period'] * 1e9)))
        self._answered: tuple[int, JointState] | None = None
        self._last_status_ns = None
        self._stats = {'stale_inputs': 0, 'dropped_inputs': 0, 'ticks': 0, 'saturated': 0,
                       'overridden': 0}
        self._last_command: Command | None = None
        self._stale = ''
        self.plan_executor = PlanExecutor(dataclass_values(SpeedScalingConfig, self.values,
                                                           SPEED_SCALING))
        self.polygon = support_polygon_from_urdf(self.model.urdf_text)
        self.tip = TipLatch()          # the plant's tip report (latched): safe mode
        # realtime: the commands the plant may still apply (those within its watchdog)
        self.override = OverrideWatch(int(self.values['watchdog_timeout']
                                          / max(self.values['realtime_period'], self.dt)) + 2)
        self._first_state_ns: int | None = None     # the first state this controller saw
        self.idle_hold = IdleHold()    # the pose held while no plan is followed
        self._unchecked_plan: tuple | None = None   # a plan received before that state
        self._tracked: Reference | None = None   # the last tick's reference
        self.zmp_stop = StaleZmpStop(float(self.values['base_stop_deceleration']),
                                     float(self.values['stop_angular_deceleration']))
        self._zmp_latest = None       # the last tick's ZMP (base_link [m]) for the scaling

        self.pub_cmd = self.create_publisher(JointState, 'joint_commands', STATE_QOS)
        self.pub_pose = self.create_publisher(PoseStamped, 'controller/ee_pose', STATE_QOS)
        self.pub_twist = self.create_publisher(TwistStamped, 'controller/ee_twist', STATE_QOS)
        self.pub_base = self.create_publisher(TwistStamped, 'controller/base_command', STATE_QOS)
        self.pub_base_accel = self.create_publisher(AccelStamped, 'controller/base_acceleration',
                                                    STATE_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, 'controller/status', 10)
        # the payload the DOB sees (core/payload.py's fit), at the status's rate
        self.pub_payload = self.create_publisher(InertiaStamped, 'controller/payload', 10)
        self._payload_msg = InertiaStamped()
        self._payload_msg.header.frame_id = 'ee_link'
        self.pub_reference = self.create_publisher(MultiDOFJointTrajectory, 'reference',
                                                   STATE_QOS)
        self.diagnostics = Diagnostics(self, 'control loop', 'zmp_mm_control')
        # Every input is taken serialized and read with ros/cdr.py (no Python message objects
        # every tick); _on_state, _on_odom, ... take message objects (the fallback for a
        # buffer cdr.py does not read).
        self._js_reader = cdr.JointStateReader()
        inputs = input_qos(self.mode)    # realtime: the newest samples, no backlog
        self.create_subscription(JointState, 'joint_states', self._on_state_raw, inputs,
                                 raw=True)
        self.create_subscription(Odometry, 'odom', self._on_odom_raw, inputs, raw=True)
        if self.values['use_reference']:
            self.create_subscription(MultiDOFJointTrajectory, 'planned_trajectory',
                                     self._on_plan_raw, LATCHED_QOS, raw=True)
        self.create_subscription(DiagnosticArray, 'plant/status', self._on_plant_status, 10)
        self._ref_msg = MultiDOFJointTrajectory()
        self._ref_msg.header.frame_id = 'odom'
        self._ref_msg.joint_names = ['ee_link']
        point = MultiDOFJointTrajectoryPoint()
        point.transforms = [Transform()]
        point.velocities = [Twist()]
        point.accelerations = [Twist()]
        self._ref_msg.points = [point]
        if self.values['use_zmp']:
            self.create_subscription(PointStamped, 'zmp', self._on_zmp_raw, inputs, raw=True)
            self.create_subscription(PointStamped, 'com', self._on_com_raw, inputs, raw=True)
        # preallocated outputs; the command's efforts are filled through a numpy view of the
        # message's own array
        self._cmd_msg = JointState()
        self._cmd_msg.name = list(JOINT_NAMES)
        self._cmd_msg.effort = array.array('d', bytes(8 * len(JOINT_NAMES)))
        self._cmd_effort = np.frombuffer(self._cmd_msg.effort, dtype=np.float64)
        self._pose_msg = PoseStamped()
        self._pose_msg.header.frame_id = 'odom'
        self._twist_msg = TwistStamped()
        self._twist_msg.header.frame_id = 'odom'
        self._base_msg = TwistStamped()
        self._base_msg.header.frame_id = 'base_link'
        self._base_accel_msg = AccelStamped()
        self._base_accel_msg.header.frame_id = 'base_link'
        self.get_logger().info(
            f"controller ready: mode={self.mode}, task={self.core.config.task}, "
            f"use_reference={self.values['use_reference']}, use_zmp={self.values['use_zmp']}, "
            f"stability={'on' if self._stability_active() else 'off'}")

    # --- configuration ----------------------------------------------------------------
    def _config(self, overrides: dict | None = None) -> ControllerConfig:
        values = {**self.values, **(overrides or {})}
        cfg = ControllerConfig(**{f.name: values[f.name] for f in fields(ControllerConfig)})
        cfg.validate()
        return cfg

    def _on_change(self, changed: dict) -> None:
        if 'watchdog_timeout' in changed:
            self.sync.watchdog_ns = int(float(changed['watchdog_timeout']) * 1e9)
        if 'base_stop_deceleration' in changed:
            self.zmp_stop.deceleration = float(changed['base_stop_deceleration'])
        if 'stop_angular_deceleration' in changed:
            self.zmp_stop.angular_deceleration = float(changed['stop_angular_deceleration'])
        names = {f.name for f in fields(ControllerConfig)}
        if names & set(changed):
            try:
                config = self._config(changed)
            except ValueError as exc:
                raise ParameterError(str(exc)) from None
            self.core.reconfigure(config)
        if self.stability is not None:
            try:
                self.stability.update_parameters(changed)
            except ValueError as exc:
                raise ParameterError(str(exc)) from None

    def _make_stability(self):
        """The stability controller (eqs. 28-31) when the ZMP observer feeds this node."""
        if not self.values['use_zmp']:
            return None
        from .stability_binding import StabilityBinding
        return StabilityBinding(self)

    def _stability_active(self) -> bool:
        return self.stability is not None and bool(self.values['stability_enabled'])

    # --- inputs -----------------------------------------------------------------------
    def _store(self, kind: str, stamp_ns: int, value) -> None:
        self.sync.store(kind, stamp_ns, value)

    # serialized inputs (the subscriptions)
    def _decode(self, data: bytes, msg_type, callback) -> None:
        try:
            msg = deserialize_message(data, msg_type)
        except Exception as exc:  # noqa: BLE001 -- a message that cannot be read is dropped
            self._stats['dropped_inputs'] += 1
            self.get_logger().error(f'undecodable {msg_type.__name__}: {exc}',
                                    throttle_duration_sec=1.0)
            return
        callback(msg)

    def _on_state_raw(self, data: bytes) -> None:
        try:
            stamp, names, position, velocity, effort = self._js_reader.read(data)
        except _CDR_ERRORS:
            self._decode(data, JointState, self._on_state)
            return
        self._state_arrived(stamp, self._parse_arrays(names, position, velocity, effort))

    def _on_odom_raw(self, data: bytes) -> None:
        try:
            stamp, _, (ox, oy, oz, ow), lin, ang = odom = cdr.read_odometry(data)
        except _CDR_ERRORS:
            self._decode(data, Odometry, self._on_odom)
            return
        p = odom[1]
        self._store('odom', stamp, (np.array([p[0], p[1], yaw_from_quaternion(ox, oy, oz, ow)]),
                                    np.array([lin[0], ang[2]])))
        self._try_answer()

    def _on_zmp_raw(self, data: bytes) -> None:
        try:
            stamp, p = cdr.read_point_stamped(data)
        except _CDR_ERRORS:
            self._decode(data, PointStamped, self._on_zmp)
            return
        self._store('zmp', stamp, np.array(p[:2]))
        self._try_answer()

    def _on_com_raw(self, data: bytes) -> None:
        try:
            stamp, p = cdr.read_point_stamped(data)
        except _CDR_ERRORS:
            self._decode(data, PointStamped, self._on_com)
            return
        self._store('com', stamp, np.array(p))
        self._try_answer()

    # message objects
    def _on_state(self, msg: JointState) -> None:
        self._state_arrived(stamp_to_ns(msg.header.stamp), self._parse_state(msg))

    def _state_arrived(self, stamp: int, parsed) -> None:
        if parsed is None:
            return
        if self._first_state_ns is None:
            self._first_state_ns = stamp
            if self._unchecked_plan is not None:
                plan, self._unchecked_plan = self._unchecked_plan, None
                self._receive_plan(*plan)
        last = self.sync.answered
        if self.sync.restart_if_back(stamp):
            # sim time went back (a restarted plant): answer the new time line from scratch
            self.get_logger().warning(
                f'/joint_states stamped {stamp * 1e-9:.6f} s, before the last answered '
                f'{last * 1e-9:.6f} s: sim time went back, answering anew')
            self._answered = None
        self._store('state', stamp, parsed)
        self._try_answer(state=True)

    def _on_odom(self, msg: Odometry) -> None:
        p = msg.pose.pose
        yaw = yaw_from_quaternion(p.orientation.x, p.orientation.y, p.orientation.z,
                                  p.orientation.w)
        tw = msg.twist.twist
        value = (np.array([p.position.x, p.position.y, yaw]),
                 np.array([tw.linear.x, tw.angular.z]))
        self._store('odom', stamp_to_ns(msg.header.stamp), value)
        self._try_answer()

    def _on_plan_raw(self, data: bytes) -> None:
        """/planned_trajectory read from its bytes (ros/plan_cdr.py: a long plan's message
        objects took ~90 ms, a stall of the loop); other layouts through rclpy."""
        try:
            start, _, _, samples = decode_plan(data)
        except _CDR_ERRORS:
            try:
                msg = deserialize_message(data, MultiDOFJointTrajectory)
            except Exception as exc:  # noqa: BLE001 -- a plan that cannot be read is dropped
                self._drop_plan(f'undecodable: {exc}')
                return
            self._on_plan(msg)
            return
        self._plan_samples(samples, start)

    def _on_plan(self, msg: MultiDOFJointTrajectory) -> None:
        """A plan from the generator: followed from its header stamp on (docs/trajectory.md)."""
        try:
            samples = plan_from_msg(msg)
        except (ValueError, IndexError) as exc:
            self._drop_plan(str(exc))
            return
        self._plan_samples(samples, stamp_to_ns(msg.header.stamp))

    def _drop_plan(self, reason: str) -> None:
        self._stats['dropped_inputs'] += 1
        self.get_logger().error(f'/planned_trajectory dropped: {reason}')

    def _plan_samples(self, samples: PlanSamples, start: int) -> None:
        try:
            plan = SampledTrajectory(samples)
        except (ValueError, IndexError) as exc:
            self._drop_plan(str(exc))
            return
        if self.tip.tipped:
            self.get_logger().error('/planned_trajectory ignored: the robot tipped')
            return
        points = len(samples.times)
        if self._first_state_ns is None:
            self._unchecked_plan = (plan, start, points)   # decided on the first state
            return
        self._receive_plan(plan, start, points)

    def _receive_plan(self, plan: SampledTrajectory, start: int, points: int) -> None:
        if start < self._first_state_ns:
            # a plan that began before this controller came up (a respawned controller reading
            # the latched plan) is not resumed: the tool holds where it is
            self.get_logger().warning(f'/planned_trajectory from t = {start * 1e-9:.3f} s began '
                                      'before this controller came up: not followed, holding')
            return
        self.plan_executor.receive(plan, start)
        self.get_logger().info(f'plan of {points} samples, {plan.duration:.3f} s, '
                               f'from t = {start * 1e-9:.3f} s')

    def _on_plant_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if self.tip.report(values, status.message):
                self.plan_executor.abort(f'the plant reports tipped: {self.tip.reason}')
                self.get_logger().error(f'the plant reports tipped ({self.tip.reason}): plan '
                                        f'aborted, safe mode ({self.values["tip_response"]})')

    def _on_zmp(self, msg: PointStamped) -> None:
        self._store('zmp', stamp_to_ns(msg.header.stamp), np.array([msg.point.x, msg.point.y]))
        self._try_answer()

    def _on_com(self, msg: PointStamped) -> None:
        self._store('com', stamp_to_ns(msg.header.stamp),
                    np.array([msg.point.x, msg.point.y, msg.point.z]))
        self._try_answer()

    def _parse_state(self, msg: JointState):
        return self._parse_arrays(tuple(msg.name), msg.position, msg.velocity, msg.effort)

    def _parse_arrays(self, names: tuple, position, velocity, effort):
        if self._joint_index is None or names is not self._joint_index[1] and \
                names != self._joint_index[1]:
            try:
                self._joint_index = ([names.index(n) for n in JOINT_NAMES], names)
            except ValueError:
                self._stats['dropped_inputs'] += 1
                self.get_logger().error(
                    f'/joint_states lacks joints: {set(JOINT_NAMES) - set(names)}',
                    throttle_duration_sec=1.0)
                self._joint_index = None
                return None
        idx = self._joint_index[0]
        try:
            pos = np.asarray(position, float)[idx]
            vel = np.asarray(velocity, float)[idx]
            eff = np.asarray(effort, float)[idx] if len(effort) else None
        except IndexError:
            self._stats['dropped_inputs'] += 1
            self.get_logger().error('/joint_states arrays shorter than its names',
                                    throttle_duration_sec=1.0)
            return None
        return pos, vel, eff

    # --- the tick ---------------------------------------------------------------------
    def _required(self) -> list[str]:
        kinds = ['state', 'odom']
        if self.values['use_zmp']:
            kinds += ['zmp', 'com']
        return kinds

    def _try_answer(self, state: bool = False) -> None:
        """After an input arrived (`state`: it was /joint_states): core/input_sync.py says
        whether a state is to be answered (one command per state stamp) or a re-published
        state gets its cached answer again."""
        decision = self.sync.next(state)
        if decision is None:
            return
        if decision == REPEAT:
            if self._answered is not None:
                self.pub_cmd.publish(self._answered[1])  # a re-published state: same answer
            return
        self._tick(decision.stamp, decision.inputs, stale=decision.stale,
                   dt=decision.dt(self.dt, self.sync.watchdog_ns * 1e-9))

    def _tick(self, stamp: int, inputs: dict, stale: str, dt: float) -> None:
        state, odom = inputs['state'], inputs['odom']
        self._stale = stale
        if stale:
            self._stats['stale_inputs'] += 1
        if state is None or odom is None:
            return   # nothing to answer with (realtime, before the first odometry)
        pos, vel, eff = state
        obs = Observation(t=stamp * 1e-9, arm_position=pos[:7], arm_velocity=vel[:7],
                          wheel_velocity=vel[7:9], base_pose=odom[0], base_velocity=odom[1],
                          applied_effort=eff)
        if self.mode == 'realtime' and (self._last_command is None
                                        or self.override.overridden(eff)):
            # the realtime plant brakes until the first command and on its watchdog. After a
            # brake the controller starts afresh from where the robot stopped, as a respawned
            # one does: filters and observers forgotten (they integrated a motion the brake
            # stopped), the pose of now held, the ramp from the brake's torques; a plan it
            # was following is aborted (its reference ran on meanwhile)
            if self._last_command is not None:
                if self.plan_executor.progress().state == EXECUTING:
                    self.plan_executor.abort('the plant braked (its watchdog): the plan is '
                                             'not resumed; holding')
                self.core.reset()
                if self.stability is not None:
                    self.stability.reset()
                self.idle_hold.hold = None
            self.core.take_over(eff)
            self._stats['overridden'] += 1
        if self.tip.tipped:
            command = self._safe_mode(obs, dt)
            self._tracked = None
            self._publish(stamp, command)
            return
        zmp_stale = self.values['use_zmp'] and (inputs.get('zmp') is None
                                                or inputs.get('com') is None)
        if self.zmp_stop.aborts(zmp_stale, self.plan_executor.progress().state == EXECUTING):
            self.plan_executor.abort(f'stale inputs: {stale}')
        sample = (self.plan_executor.reference(stamp, self._signals(obs), dt)
                  if self.values['use_reference'] else None)
        if self.plan_executor.started:
            self.core.begin_plan()
        reference = reference_from_sample(sample) if sample is not None else None
        idle = False
        if self.values['use_reference']:
            reference, idle = self.idle_hold.reference(
                reference, self.plan_executor.started, lambda: self.core.hold_reference(obs))
        shaping = None
        # stale ZMP: the tool held, the base ramped to rest (core/supervisor.py)
        held, base_command = self.zmp_stop.tick(stamp, zmp_stale, odom[1],
                                                lambda: self.core.hold_reference(obs))
        if held is not None:
            reference = held
        else:
            if self.values['use_zmp']:
                self._zmp_latest = inputs['zmp']
            if self._stability_active() and reference is not None:
                base_command, shaping = self.stability.command(
                    inputs['zmp'], inputs['com'], reference, float(odom[0][2]), stamp)
        command = label(self.core.step(obs, reference, base_command, dt, shaping),
                        idle, stale, zmp_held=self.zmp_stop.hold is not None)
        # what was tracked, for /reference (read only when someone subscribes)
        self._tracked = reference if reference is not None else self.core.held_reference
        self._publish(stamp, command)

    def _signals(self, obs: Observation) -> StabilitySignals:
        """The stability signals for the speed scaling: the last tick's observed ZMP, the
        core's predicted ZMP and reach (the controller's belief), the arm's joint-limit slack
        now."""
        margin = float('inf')
        zmp = self._zmp_latest
        if zmp is not None:
            margin = (self.polygon.margin(zmp)[0] if np.all(np.isfinite(zmp[:2])) else 0.0)
        if self.core.predicted_zmp is not None:
            margin = min(margin, self.polygon.margin(self.core.predicted_zmp)[0])
        lim, cfg = self.model.limits, self.plan_executor.scaling_config
        slack = joint_limit_slack(obs.arm_position, obs.arm_velocity, lim.lower, lim.upper,
                                  cfg.joint_limit_deceleration)
        return StabilitySignals(zmp_margin=margin, reach=self.core.projected_reach[0],
                                bearing=self.core.projected_reach[1], joint_limit=slack,
                                zmp_settle_error=settle_error(zmp, self.core.zmp_goal),
                                base_speed=abs(float(obs.base_velocity[0])),
                                base_yaw_rate=abs(float(obs.base_velocity[1])))

    def _safe_mode(self, obs: Observation, dt: float) -> Command:
        """After a tip: wheels braked; the arm gravity-compensated and damped ('hold') or only
        damped ('limp')."""
        return self.core.brake(obs, f'the plant reports tipped: {self.tip.reason}', dt,
                               arm_gravity=self.values['tip_response'] != 'limp')

    def _publish(self, stamp: int, command: Command) -> None:
        msg = self._cmd_msg
        msg.header.stamp.sec = stamp // 1_000_000_000
        msg.header.stamp.nanosec = stamp % 1_000_000_000
        self._cmd_effort[:] = command.effort          # the message's own buffer
        self.pub_cmd.publish(msg)
        # the message itself is the cached answer: it is not touched until the next answer
        self._answered = (stamp, msg)
        self.sync.mark_answered(stamp)
        self._last_command = command
        if self.mode == 'realtime':
            self.override.sent(command.effort)
        self._stats['ticks'] += 1
        self._stats['saturated'] += int(command.saturated)
        header_stamp = msg.header.stamp
        # what the controller believes and commands: only when someone listens (the recorder,
        # a test); a publisher without readers delivers to nobody
        if self.pub_pose.get_subscription_count() and np.all(np.isfinite(command.ee_position)):
            pose = self._pose_msg
            pose.header.stamp = header_stamp
            p, q = command.ee_position.tolist(), command.ee_quaternion.tolist()
            pos, orn = pose.pose.position, pose.pose.orientation
            pos.x, pos.y, pos.z = p[0], p[1], p[2]
            orn.x, orn.y, orn.z, orn.w = q[0], q[1], q[2], q[3]
            self.pub_pose.publish(pose)
        if self.pub_twist.get_subscription_count() and np.all(np.isfinite(command.ee_position)):
            twist = self._twist_msg
            twist.header.stamp = header_stamp
            t = command.ee_twist.tolist()
            lin, ang = twist.twist.linear, twist.twist.angular
            lin.x, lin.y, lin.z = t[0], t[1], t[2]
            ang.x, ang.y, ang.z = t[3], t[4], t[5]
            self.pub_twist.publish(twist)
        if self.pub_base.get_subscription_count():
            base = self._base_msg
            base.header.stamp = header_stamp
            bc = command.base_command
            base.twist.linear.x = float(bc.v0)
            base.twist.angular.z = float(bc.psi0_dot)
            self.pub_base.publish(base)
        if self.pub_base_accel.get_subscription_count():   # eq. 30's rates of the command
            accel = self._base_accel_msg
            accel.header.stamp = header_stamp
            bc = command.base_command
            accel.accel.linear.x = float(bc.v0_dot)
            accel.accel.angular.z = float(bc.psi0_ddot)
            self.pub_base_accel.publish(accel)
        if self._tracked is not None and self.pub_reference.get_subscription_count():
            self.pub_reference.publish(fill_reference(self._ref_msg, self._tracked, stamp,
                                                      self.plan_executor.progress()))
        period = int(self.values['status_period'] * 1e9)
        if self._last_status_ns is None or stamp - self._last_status_ns >= period:
            self._last_status_ns = stamp
            self._publish_status(header_stamp, command)

    def _publish_status(self, header_stamp, command: Command) -> None:
        status = DiagnosticStatus()
        status.name = 'controller'
        status.hardware_id = 'zmp_mm_control'
        status.level = (DiagnosticStatus.ERROR if command.mode == 'brake' else
                        DiagnosticStatus.WARN if self._stale else DiagnosticStatus.OK)
        status.message = command.reason or command.mode
        fit = self.core.payload.fit
        values = {
            'mode': command.mode,
            'reason': command.reason,
            'step_time_us': f'{command.compute_time * 1e6:.1f}',
            'saturated': str(command.saturated).lower(),
            'saturated_ticks': str(self._stats['saturated']),
            'stale_inputs': self._stale or 'none',
            'stale_ticks': str(self._stats['stale_inputs']),
            'dropped_inputs': str(self._stats['dropped_inputs']),
            'ticks': str(self._stats['ticks']),
            'overridden_ticks': str(self._stats['overridden']),
            'stability': 'on' if self._stability_active() else 'off',
            'manipulability': f'{command.manipulability:.5f}',
            # the payload: the fit to the DOB [kg, m in ee_link], and what the model holds
            'payload_fit_mass': f'{fit.mass:.3f}',
            'payload_fit_com': ' '.join(f'{x:.4f}' for x in fit.com),
            'payload_mass': f'{command.payload_mass:.3f}',
            'base_v0_cmd': f'{command.base_command.v0:.5f}',
            'base_psi0dot_cmd': f'{command.base_command.psi0_dot:.5f}',
            'tipped': str(self.tip.tipped).lower(),
        }
        progress = self.plan_executor.progress()
        values.update({
            'plan_state': progress.state,
            'plan_start': '' if progress.start_ns is None else str(progress.start_ns),
            'plan_time': f'{progress.plan_time:.4f}',
            'plan_duration': f'{progress.duration:.4f}',
            'plan_reason': progress.reason,
            'plan_pending': '' if progress.pending_ns is None else str(progress.pending_ns),
            'plan_settle': progress.settle,
            'speed_scaling': f'{progress.speed_scaling:.4f}',
            'scaling_reason': progress.scaling_reason or 'none',
            'time_lost': f'{progress.time_lost:.4f}',
        })
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = header_stamp
        arr.status = [status]
        self.pub_status.publish(arr)
        self.diagnostics.publish(arr)
        pm = self._payload_msg
        pm.header.stamp = header_stamp
        pm.inertia.m = float(fit.mass)
        pm.inertia.com.x, pm.inertia.com.y, pm.inertia.com.z = (float(x) for x in fit.com)
        self.pub_payload.publish(pm)


def _vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def reference_from_sample(s: ReferenceSample) -> Reference:
    return Reference(position=s.position, quaternion=s.quaternion,
                     linear_velocity=s.linear_velocity, angular_velocity=s.angular_velocity,
                     linear_acceleration=s.linear_acceleration,
                     angular_acceleration=s.angular_acceleration)


def plan_from_msg(msg: MultiDOFJointTrajectory) -> PlanSamples:
    """/planned_trajectory's points (one transform, twist and acceleration each) as samples;
    ValueError naming what is wrong."""
    if not msg.points:
        raise ValueError('no points')
    rows = []
    for i, pt in enumerate(msg.points):
        if not pt.transforms or not pt.velocities or not pt.accelerations:
            raise ValueError(f'point {i} lacks a transform, velocity or acceleration')
        tf, v, a = pt.transforms[0], pt.velocities[0], pt.accelerations[0]
        rows.append((pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9,
                     (tf.translation.x, tf.translation.y, tf.translation.z),
                     (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w),
                     (v.linear.x, v.linear.y, v.linear.z), (v.angular.x, v.angular.y, v.angular.z),
                     (a.linear.x, a.linear.y, a.linear.z),
                     (a.angular.x, a.angular.y, a.angular.z)))
    cols = list(zip(*rows, strict=False))
    return PlanSamples(*(np.array(c, float) for c in cols))


def fill_reference(msg: MultiDOFJointTrajectory, s: Reference | ReferenceSample, stamp_ns: int,
                   progress) -> MultiDOFJointTrajectory:
    """/reference: the tick's reference in the reused message; time_from_start = the plan
    time it was sampled at."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_ns // 10**9, stamp_ns % 10**9
    pt = msg.points[0]
    tf, vel, acc = pt.transforms[0], pt.velocities[0], pt.accelerations[0]
    p, q = s.position.tolist(), s.quaternion.tolist()
    tf.translation.x, tf.translation.y, tf.translation.z = p
    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = q
    for dst, src in ((vel.linear, s.linear_velocity), (vel.angular, s.angular_velocity),
                     (acc.linear, s.linear_acceleration), (acc.angular, s.angular_acceleration)):
        dst.x, dst.y, dst.z = (float(c) for c in src)
    t = int(round(progress.sample_time * 1e9)) if progress.state != 'idle' else 0
    pt.time_from_start.sec, pt.time_from_start.nanosec = t // 10**9, t % 10**9
    return msg


def main(args=None) -> int:
    return run_node(ControllerNode, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
