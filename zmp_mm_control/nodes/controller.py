"""controller: the whole-body controller (``core/controller.py``) behind ROS topics.

Inputs: ``/joint_states`` + ``/odom`` (always), ``/reference`` (``use_reference``), ``/zmp`` +
``/com`` (``use_zmp``, for the stability controller). Output every control tick:
``/joint_commands`` stamped with the stamp of the state it answers, plus
``/controller/ee_pose``, ``/controller/ee_twist``, ``/controller/base_command`` and, every
``status_period``, ``/controller/status``.

- lockstep: for each state stamp t_k the node waits until it holds every configured input
  stamped t_k, then answers once; a state re-published with the same stamp gets the same answer
  again (the core is not stepped twice).
- realtime: it answers each state once (on its arrival) with the newest other inputs,
  whatever arrives after that for the same stamp publishes nothing; an input older than
  ``watchdog_timeout`` (sim time) is stale. A stale state (or no reference ever) brakes. A
  stale reference (the trajectory generator died or lags) is a smooth stop: the tool continues
  from the last reference with its velocity brought to zero at ``stop_deceleration`` [m/s^2]
  (``stop_angular_deceleration`` [rad/s^2] for the rotation), reached and left over
  ``stop_ramp_time`` [s] (bounded jerk, core/stop_profile.py), then holds that pose
  (docs/faults.md). A stale ZMP brakes the base (the controller never steers the base on old
  ZMP data) and holds the tool.
"""
from __future__ import annotations

import array
import math
import struct
from collections import OrderedDict
from dataclasses import fields

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.controller import (BaseCommand, Command, ControllerConfig, Observation, Reference,
                               WholeBodyController)
from ..core.model import JOINT_NAMES, RobotModel, yaw_from_quaternion
from ..core.parameter_tables import CONTROLLER
from ..core.stop_profile import StopProfile, extrapolate
from ..ros import cdr
from ..ros.common import (STATE_QOS, ParameterError, ParameterSpec, dataclass_specs,
                      declare_parameters, is_bool, non_negative, one_of, positive, run_node,
                      stamp_to_ns)
from ..ros.diagnostics import Diagnostics

NODE_NAME = 'controller'
_CDR_ERRORS = (cdr.CdrError, struct.error, ValueError)
PENDING_LIMIT = 200   # [stamps] inputs kept while waiting for the rest of a tick


def _check_config_field(name):
    def check(value):
        try:
            ControllerConfig(**{name: value}).validate()
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None
    return check


class ControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        specs = dataclass_specs(ControllerConfig, CONTROLLER, check=_check_config_field)
        specs += [
            ParameterSpec('mode', 'lockstep', 'lockstep or realtime (docs/conventions.md)',
                          one_of('lockstep', 'realtime'), read_only=True),
            ParameterSpec('dt', 0.001, '[s] control period (the plant step, or a multiple)',
                          positive, read_only=True),
            ParameterSpec('use_reference', True, 'wait for /reference (false: hold in place)',
                          is_bool, read_only=True),
            ParameterSpec('use_zmp', False, 'wait for /zmp and /com and steer the base with the '
                          'stability controller (eqs. 28-31)', is_bool, read_only=True),
            ParameterSpec('stability_enabled', True, 'stability controller on (false: the '
                          "reference's feed-forward only, the paper's ablation)", is_bool),
            ParameterSpec('watchdog_timeout', 0.02, '[s sim time] realtime: inputs older than '
                          'this are stale', positive),
            ParameterSpec('status_period', 0.1, '[s sim time] /controller/status period',
                          positive),
            ParameterSpec('stop_deceleration', 1.0, '[m/s^2] realtime: deceleration of the '
                          'tool to a stop when /reference goes stale', positive),
            ParameterSpec('stop_ramp_time', 0.1, '[s] realtime: the tool\'s stop '
                          'deceleration ramps in and out over this (jerk at most '
                          'stop_deceleration / stop_ramp_time); 0 = a step', non_negative),
            ParameterSpec('base_stop_deceleration', 0.5, '[m/s^2] realtime: deceleration of '
                          'the base to a stop when /zmp goes stale', positive),
            ParameterSpec('stop_angular_deceleration', 2.0, '[rad/s^2] realtime: angular '
                          'deceleration of the tool to a stop when /reference goes stale',
                          positive),
        ]
        self.values = declare_parameters(self, specs, on_change=self._on_change)
        self.model = RobotModel.from_urdf()
        self.core = WholeBodyController(self.model, self._config())
        self.stability = self._make_stability()
        self.mode = self.values['mode']
        self.dt = float(self.values['dt'])
        self._joint_index = None
        self._pending = {name: OrderedDict() for name in ('state', 'odom', 'ref', 'zmp', 'com')}
        self._answered: tuple[int, JointState] | None = None
        self._last_status_ns = None
        self._stats = {'stale_inputs': 0, 'dropped_inputs': 0, 'ticks': 0, 'saturated': 0}
        self._last_command: Command | None = None
        self._stale = ''
        self._latest = {}
        self._used: dict = {}     # realtime: kind -> (stamp, value) of the last tick's inputs
        self._stop: StopProfile | None = None   # realtime: smooth stop on a stale reference
        self._base_stop_from = None   # (stamp [ns], v0 [m/s], psi0_dot [rad/s]) on a stale ZMP
        self._zmp_hold = None         # the tool pose held while the ZMP is stale

        self.pub_cmd = self.create_publisher(JointState, 'joint_commands', STATE_QOS)
        self.pub_pose = self.create_publisher(PoseStamped, 'controller/ee_pose', STATE_QOS)
        self.pub_twist = self.create_publisher(TwistStamped, 'controller/ee_twist', STATE_QOS)
        self.pub_base = self.create_publisher(TwistStamped, 'controller/base_command', STATE_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, 'controller/status', 10)
        self.diagnostics = Diagnostics(self, 'control loop', 'zmp_mm_control')
        # Every input is taken serialized and read with ros/cdr.py (no Python message objects
        # every tick); _on_state, _on_odom, ... take message objects (the fallback for a
        # buffer cdr.py does not read).
        self._js_reader = cdr.JointStateReader()
        self.create_subscription(JointState, 'joint_states', self._on_state_raw, STATE_QOS,
                                 raw=True)
        self.create_subscription(Odometry, 'odom', self._on_odom_raw, STATE_QOS, raw=True)
        if self.values['use_reference']:
            self.create_subscription(MultiDOFJointTrajectory, 'reference',
                                     self._on_reference_raw, STATE_QOS, raw=True)
        if self.values['use_zmp']:
            self.create_subscription(PointStamped, 'zmp', self._on_zmp_raw, STATE_QOS, raw=True)
            self.create_subscription(PointStamped, 'com', self._on_com_raw, STATE_QOS, raw=True)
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
        names = {f.name for f in fields(ControllerConfig)}
        if names & set(changed):
            try:
                config = self._config(changed)
            except ValueError as exc:
                raise ParameterError(str(exc)) from None
            self.core.config = config
            self.core.wheel_controller.K_v = config.wheel_velocity_gain
            self.core.dob.cutoff = config.dob_cutoff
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
        self._latest[kind] = (stamp_ns, value)
        if self._answered is not None and stamp_ns <= self._answered[0]:
            # an input of a tick already answered (the lockstep plant re-publishing the state
            # it waits on, and the observer's and generator's answers to it): kept out of
            # the pending inputs, or the next tick would find that stamp complete again and
            # step the core a second time for it
            return
        pending = self._pending[kind]
        pending[stamp_ns] = value
        while len(pending) > PENDING_LIMIT:
            pending.popitem(last=False)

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

    def _on_reference_raw(self, data: bytes) -> None:
        try:
            stamp, tf, vel, acc = cdr.read_reference(data)
        except _CDR_ERRORS:
            self._decode(data, MultiDOFJointTrajectory, self._on_reference)
            return
        if tf is None:
            self._stats['dropped_inputs'] += 1
            return
        z3 = np.zeros(3)
        self._store('ref', stamp, Reference(
            position=np.array(tf[:3]), quaternion=np.array(tf[3:]),
            linear_velocity=np.array(vel[:3]) if vel else z3,
            angular_velocity=np.array(vel[3:]) if vel else z3,
            linear_acceleration=np.array(acc[:3]) if acc else z3,
            angular_acceleration=np.array(acc[3:]) if acc else z3))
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
        if self._answered is not None and stamp < self._answered[0]:
            # sim time went back (a restarted plant): answer the new time line from scratch
            self.get_logger().warning(
                f'/joint_states stamped {stamp * 1e-9:.6f} s, before the last answered '
                f'{self._answered[0] * 1e-9:.6f} s: sim time went back, answering anew')
            self._answered = None
            for pending in self._pending.values():
                pending.clear()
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

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        if not msg.points or not msg.points[0].transforms:
            self._stats['dropped_inputs'] += 1
            return
        pt = msg.points[0]
        tf = pt.transforms[0]
        z3 = np.zeros(3)
        vel = pt.velocities[0] if pt.velocities else None
        acc = pt.accelerations[0] if pt.accelerations else None
        ref = Reference(
            position=np.array([tf.translation.x, tf.translation.y, tf.translation.z]),
            quaternion=np.array([tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w]),
            linear_velocity=_vec(vel.linear) if vel else z3,
            angular_velocity=_vec(vel.angular) if vel else z3,
            linear_acceleration=_vec(acc.linear) if acc else z3,
            angular_acceleration=_vec(acc.angular) if acc else z3)
        self._store('ref', stamp_to_ns(msg.header.stamp), ref)
        self._try_answer()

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
        if self.values['use_reference']:
            kinds.append('ref')
        if self.values['use_zmp']:
            kinds += ['zmp', 'com']
        return kinds

    def _try_answer(self, state: bool = False) -> None:
        """After an input arrived (`state`: it was /joint_states): answer the newest state
        once. A state already answered gets its cached answer again only when the state itself
        comes again (the lockstep plant re-publishing the state whose command was lost); the
        other inputs of an answered tick (and, realtime, the inputs that arrive after the
        answer) publish nothing: one command per state stamp."""
        if 'state' not in self._latest:
            return
        stamp = self._latest['state'][0]
        if self._answered is not None and stamp <= self._answered[0]:
            if state and stamp == self._answered[0]:
                self.pub_cmd.publish(self._answered[1])  # a re-published state: same answer
            return
        if self.mode == 'lockstep':
            self._answer_lockstep()
        else:
            self._answer_realtime(stamp)

    def _answer_lockstep(self) -> None:
        # the newest state stamp for which every required input is present
        state_pending = self._pending['state']
        answered = self._answered[0] if self._answered is not None else None
        for stamp in reversed(state_pending):
            if answered is not None and stamp <= answered:
                break         # never a second answer (and core step) for a stamp
            if all(stamp in self._pending[k] for k in self._required()):
                inputs = {k: self._pending[k][stamp] for k in self._required()}
                self._drop_through(stamp)
                self._tick(stamp, inputs, stale='')
                return

    def _answer_realtime(self, stamp: int) -> None:
        limit = int(self.values['watchdog_timeout'] * 1e9)
        # The joints and the odometry of one instant: the newest state whose odometry (same
        # stamp, published with it) is here. Paired with an older odometry, the tool seen from
        # a base that moved on is millimetres off: kp times that is a jolt (after a stall, the
        # states and odometries of the backlog arrive as two runs).
        odoms = self._pending['odom']
        if 'odom' in self._latest and stamp not in odoms:
            answered = self._answered[0] if self._answered is not None else -1
            paired = [s for s in self._pending['state'] if s in odoms and s > answered]
            if not paired or stamp - paired[-1] > limit:
                return    # its odometry is on its way (its arrival answers)
            stamp = paired[-1]
        inputs, stale = {}, []
        for kind in self._required():
            chosen = self._input_at(kind, stamp)
            if chosen is None or stamp - chosen[0] > limit:
                stale.append(kind)
                inputs[kind] = None
            else:
                inputs[kind] = chosen[1]
                self._used[kind] = chosen
        ref = inputs.get('ref')
        if ref is not None and self._used['ref'][0] < stamp:
            # the newest reference lags the state (realtime): carried to the state's stamp
            inputs['ref'] = extrapolate(ref, (stamp - self._used['ref'][0]) * 1e-9)
        self._drop_through(stamp)
        self._tick(stamp, inputs, stale=','.join(stale))

    def _input_at(self, kind: str, stamp: int):
        """realtime: (stamp, value) of the newest input of `kind` stamped at or before
        `stamp`, never one from the state's future: a controller that lags the plant (a stall,
        a backlog) gets references, ZMPs and odometries newer than the state it answers, and
        a reference 20 ms ahead is 5 mm ahead at 0.25 m/s, a jolt of kp times that."""
        best = self._used.get(kind)
        candidates = list(self._pending[kind].items())
        if kind in self._latest:       # an input may come after its own tick's answer
            candidates.append(self._latest[kind])
        for s, value in candidates:
            if s <= stamp and (best is None or s > best[0]):
                best = (s, value)
        return best

    def _drop_through(self, stamp: int) -> None:
        for pending in self._pending.values():
            while pending and next(iter(pending)) <= stamp:
                pending.popitem(last=False)

    def _tick(self, stamp: int, inputs: dict, stale: str) -> None:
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
        reference = inputs.get('ref')
        stopping = ''
        if self.values['use_reference'] and reference is None:
            reference, stopping = self._stop_reference(stamp)
        elif self._stop is not None:
            self._stop = None
            self.get_logger().info(f'fresh /reference at t = {stamp * 1e-9:.3f} s: tracking')
        if self.values['use_reference'] and reference is None:
            command = self.core.brake(obs, f'stale inputs: {stale}')
        else:
            base_command = None
            if self.values['use_zmp']:
                if inputs.get('zmp') is None or inputs.get('com') is None:
                    # stale ZMP: brake the base at a bounded deceleration (a step to zero
                    # speed pitches a top-heavy robot onto its casters) and hold the tool
                    base_command = self._base_stop(stamp, odom[1])
                    if self._zmp_hold is None:
                        self._zmp_hold = self.core._hold_reference(obs)
                    reference = self._zmp_hold
                else:
                    self._base_stop_from = self._zmp_hold = None
                if base_command is None and self._stability_active() and \
                        reference is not None:
                    base_command = self.stability.command(inputs['zmp'], inputs['com'],
                                                          reference, float(odom[0][2]), stamp)
            command = self.core.step(obs, reference, base_command, self.dt)
            if stale and command.mode != 'brake':
                command.reason = f'stale inputs: {stale}' + (f'; {stopping}' if stopping else '')
                if (stopping.startswith('stopped') or self._zmp_hold is not None) and \
                        command.mode == 'tracking':
                    command.mode = 'hold'
        self._publish(stamp, command)

    def _base_stop(self, stamp: int, base_velocity) -> BaseCommand:
        """Stale ZMP: the base's speed and yaw rate ramped to zero from what they were."""
        if self._base_stop_from is None:
            self._base_stop_from = (stamp, float(base_velocity[0]), float(base_velocity[1]))
        t0, v0, w0 = self._base_stop_from
        tau = (stamp - t0) * 1e-9
        a = float(self.values['base_stop_deceleration'])             # [m/s^2]
        alpha = float(self.values['stop_angular_deceleration'])      # [rad/s^2]
        v = math.copysign(max(abs(v0) - a * tau, 0.0), v0)
        w = math.copysign(max(abs(w0) - alpha * tau, 0.0), w0)
        return BaseCommand(v0=v, psi0_dot=w, v0_dot=-math.copysign(a, v0) if v else 0.0,
                           psi0_ddot=-math.copysign(alpha, w0) if w else 0.0)

    def _stop_reference(self, stamp: int):
        """realtime, /reference stale: the smooth-stop reference for `stamp`, or (None, '') when
        there is nothing to continue from (no fresh reference ever, or state stale: brake)."""
        latest = self._latest.get('ref')
        if latest is None:
            return None, ''
        if self._stop is None:
            # from the last reference carried to the moment it went stale (continuous pose and
            # velocity), then ramped down
            t_stale = latest[0] + int(self.values['watchdog_timeout'] * 1e9)
            self._stop = StopProfile(t_stale, extrapolate(latest[1], (t_stale - latest[0]) * 1e-9),
                                     float(self.values['stop_deceleration']),
                                     float(self.values['stop_angular_deceleration']),
                                     float(self.values['stop_ramp_time']))
            self.get_logger().warning(
                f'/reference stale at t = {stamp * 1e-9:.3f} s (last {latest[0] * 1e-9:.3f} s): '
                f'stopping the tool in {self._stop.duration:.3f} s, then holding')
        ref = self._stop.sample(stamp)
        state = 'stopped, holding' if stamp >= self._stop.end_ns else 'stopping'
        return ref, (f'{state} (smooth stop at {self._stop.deceleration:g} m/s^2 from '
                     f'{self._stop.speed:.3f} m/s)')

    def _publish(self, stamp: int, command: Command) -> None:
        msg = self._cmd_msg
        msg.header.stamp.sec = stamp // 1_000_000_000
        msg.header.stamp.nanosec = stamp % 1_000_000_000
        self._cmd_effort[:] = command.effort          # the message's own buffer
        self.pub_cmd.publish(msg)
        # the message itself is the cached answer: it is not touched until the next answer
        self._answered = (stamp, msg)
        self._last_command = command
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
            base.twist.linear.y = float(bc.v0_dot)   # v0dot_cmd [m/s^2] (eq. 30)
            self.pub_base.publish(base)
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
        values = {
            'mode': command.mode,
            'reason': command.reason,
            'step_time_us': f'{command.compute_time * 1e6:.1f}',
            'saturated': str(command.saturated).lower(),
            'saturated_ticks': str(self._stats['saturated']),
            'stale_inputs': self._stale or 'none',
            'stopping': ('none' if self._stop is None else 'stopped' if
                         self._last_status_ns >= self._stop.end_ns else 'stopping'),
            'stale_ticks': str(self._stats['stale_inputs']),
            'dropped_inputs': str(self._stats['dropped_inputs']),
            'ticks': str(self._stats['ticks']),
            'stability': 'on' if self._stability_active() else 'off',
            'manipulability': f'{command.manipulability:.5f}',
            'base_v0_cmd': f'{command.base_command.v0:.5f}',
            'base_psi0dot_cmd': f'{command.base_command.psi0_dot:.5f}',
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = header_stamp
        arr.status = [status]
        self.pub_status.publish(arr)
        self.diagnostics.publish(arr)


def _vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def main(args=None) -> int:
    return run_node(ControllerNode, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
