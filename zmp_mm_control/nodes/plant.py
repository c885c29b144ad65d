"""plant: the PyBullet world (``sim/world.py``) behind ROS topics.

A thin shell around ``World``: parameters -> ``PlantConfig`` + model errors + initial pose,
``/joint_commands`` -> ``World.step(effort)``, ``PlantState`` -> state messages. Publishes
``/clock``, ``/joint_states``, ``/odom``, ``/ground_truth/ee_pose``, ``/ground_truth/cop``
(all stamped with the sim time t_k they describe; lockstep every step, realtime every
``realtime_publish_period``), ``/ground_truth/external_wrench`` and ``/ground_truth/payload``
(latched, on change), ``/plant/status`` (DiagnosticArray) and ``/robot_description`` (the
nominal URDF, latched).

Disturbances (docs/disturbances.md): the scenario's ``plant: disturbances:`` at their sim times,
and at run time ``/plant/push`` (WrenchStamped: ``header.frame_id`` ``ee_link`` or
``base_link`` is where the force acts, ``wrench.force`` [N] in odom axes, torque zero; applied
for ``push_duration`` from the next step) and ``/plant/payload`` (InertiaStamped, frame
``ee_link``: ``inertia.m`` [kg] held at ``inertia.com`` [m] in the tool frame from the next
step; m = 0 puts it down). Bad ones are dropped, counted and logged with the reason.

Modes (docs/conventions.md, "Lockstep"; docs/plant.md):
- ``lockstep``: publish t_k, wait for a valid command stamped exactly t_k, step, publish
  t_{k+1}. Stepping happens in the command callback (event driven). While waiting, the state of
  t_k is re-published (same stamp) every ``REPUBLISH_PERIOD`` of wall time for late joiners.
- ``realtime``: a steady wall timer wakes every published period and steps what is due with
  the newest valid command; no command yet, or one older than ``watchdog_timeout`` of sim time,
  brakes the robot (``World.step(brake=True)``) until the commands have been fresh for
  ``brake_release_time`` (``core/command_watchdog.py``).

Bad commands (non-finite efforts, unknown / missing / duplicate joint names, wrong array
lengths) are dropped whole, counted and logged (throttled) with the culprit named; commands with
a stamp the mode cannot use are counted separately as stale.
"""
from __future__ import annotations

import array
import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import InertiaStamped, PointStamped, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ..core.command_watchdog import CommandWatchdog
from ..core.model import JOINT_NAMES, parse_urdf
from ..paths import urdf_path
from ..ros.common import (
    CLOCK_QOS,
    LATCHED_QOS,
    STATE_QOS,
    ParameterError,
    ParameterSpec,
    dataclass_specs,
    dataclass_values,
    declare_parameters,
    in_range,
    is_bool,
    mode_spec,
    non_negative,
    ns_to_stamp,
    one_of,
    positive,
    run_node,
    stamp_to_ns,
)
from ..ros.diagnostics import Diagnostics
from ..ros.params import REALTIME_PERIOD
from ..sim.disturbances import MAX_IMPULSE, Payload, Push
from ..sim.model_errors import ModelErrors, apply_model_errors
from ..sim.plant_conditions import PlantConditions, load_plant_conditions
from ..sim.world import CASTER_LINKS, PAYLOAD_RADIUS, WHEEL_LINKS, PlantConfig, PlantState, World

NODE_NAME = 'plant'
N_JOINTS = len(JOINT_NAMES)
GATE_PERIOD = 0.02          # [s wall] start gate: look for the awaited subscribers this often
GATE_SETTLE = 0.2           # [s wall] start gate: held this long once all are there, so that
                            # the other publishers match the readers the plant already sees
REPUBLISH_PERIOD = 0.5      # [s wall] lockstep: re-publish the waiting state this often
# realtime: most published periods stepped in one wake. A stalled plant that caught up 20 ms at
# once ran the robot past its controller's reach (no command could come in between): the
# watchdog braked. Beyond this the sim time falls behind (an overrun), as a simulator should.
MAX_CATCH_UP_PERIODS = 2
LOG_THROTTLE = 1.0          # [s wall] at most one rejection / stale log line this often
TIMING_WINDOW = 1000        # [steps] ring buffer of step timings for the status medians
STATUS_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
# /ground_truth/external_wrench: latched, one message per push point (two at most)
WRENCH_QOS = QoSProfile(depth=2, reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
                        history=QoSHistoryPolicy.KEEP_LAST)

# /plant/push frames -> the push point; the tool frame is what /ground_truth/ee_pose reports
PUSH_FRAMES = {'ee_link': 'tool', 'base_link': 'base'}
POINT_FRAMES = {point: frame for frame, point in PUSH_FRAMES.items()}
TOOL_FRAME = 'ee_link'

# PlantConfig fields that are no plant parameter (gui is one of the node's, below).
_NOT_PARAMETERS = ('contact_stiffness', 'contact_damping', 'gui')


def _is_str(v) -> str | None:
    return None if isinstance(v, str) else 'must be a string'


def _dt_check(v) -> str | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or not (0 < v <= 0.01):
        return 'must be a finite number in (0, 0.01] [s]'
    ns = v * 1e9
    if ns < 1000 or abs(ns - round(ns)) > 1e-3:
        return 'must be a whole number of nanoseconds, at least 1 us [s]'
    return None


def _push_duration_check(v) -> str | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v <= 1.0):
        return 'must be a finite number in (0, 1] [s]'
    return None


def parse_gate(text: str) -> list[tuple[str, str]]:
    """'recorder:/zmp controller:/odom' -> [('recorder', '/zmp'), ('controller', '/odom')]."""
    pairs = []
    for item in text.split():
        node, sep, topic = item.partition(':')
        if not (sep and node and topic.startswith('/')):
            raise ValueError(f"entry {item!r} is not 'node:/topic'")
        pairs.append((node, topic))
    return pairs


def _gate_check(v) -> str | None:
    if not isinstance(v, str):
        return 'must be a string'
    try:
        parse_gate(v)
    except ValueError as exc:
        return str(exc)
    return None


def parameter_specs() -> list[ParameterSpec]:
    """Every plant parameter: name, default, description with its unit, check."""
    specs = [
        mode_spec('lockstep: step on each command stamped with the current sim time; '
                  'realtime: step on the wall clock with the newest command [-]'),
        ParameterSpec('gui', False, 'open the PyBullet GUI (needs a display) [-]', is_bool,
                      read_only=True),
        ParameterSpec('scenario', '',
                      "scenario whose 'plant:' section sets model errors and the initial pose: "
                      "a name under config/scenarios/ or a path; '' = none [-]", _is_str,
                      read_only=True),
        ParameterSpec('model_errors', 'default',
                      "model errors of the true robot when the scenario gives none: "
                      "'default' or 'none' [-]", one_of('default', 'none'), read_only=True),
        ParameterSpec('watchdog_timeout', 0.02,
                      'realtime: brake when the newest valid command is older than this '
                      '[s sim time]', positive),
        ParameterSpec('brake_release_time', 0.2,
                      'realtime: after a brake, the commands must be fresh this long before it '
                      'is released (no brake-release-brake cycling) [s sim time]',
                      non_negative),
        ParameterSpec('realtime_publish_period', REALTIME_PERIOD,
                      'realtime: publish the state and /clock every this much sim time (rounded '
                      'to whole steps; physics steps at dt), as a robot driver publishes at '
                      'its own rate; lockstep: every step [s sim time]',
                      in_range(0.0, 0.02), read_only=True),
        ParameterSpec('realtime_factor', 1.0,
                      'realtime: sim time per wall time the plant aims at [-]', positive),
        ParameterSpec('status_period', 0.1, 'period of /plant/status [s wall time]', positive,
                      read_only=True),
        ParameterSpec('start_after_subscribers', '',
                      'lockstep: hold the first state back until these nodes (comma-separated '
                      "names) subscribe to /joint_states, so that a viewer or a test probe "
                      "sees the run from t = 0; '' = start at once [-]", _is_str,
                      read_only=True),
        ParameterSpec('start_gate', '',
                      "lockstep: hold the first state back until each 'node:/topic' of this "
                      "space-separated list subscribes (graph.py: every node of the graph to "
                      "its inputs, the recorder to every topic of the graph); '' = no gate [-]",
                      _gate_check, read_only=True),
        ParameterSpec('duration', 0.0,
                      'stop stepping (braked, final status) at this sim time; 0 = forever '
                      '[s sim time]', non_negative, read_only=True),
        ParameterSpec('push_duration', 0.1,
                      'a /plant/push force acts this long from the next step (whole steps, at '
                      'least one) [s sim time]', _push_duration_check),
    ]
    specs += [s for s in dataclass_specs(PlantConfig, check=lambda name: _dt_check
                                         if name == 'dt' else None)
              if s.name not in _NOT_PARAMETERS]
    return specs


def _arm_limits(urdf_text: str) -> tuple[np.ndarray, np.ndarray]:
    joints = [parse_urdf(urdf_text).joint(name) for name in JOINT_NAMES[:7]]
    return np.array([j.lower for j in joints]), np.array([j.upper for j in joints])


# --- command validation --------------------------------------------------------------------
class CommandCheck:
    """Validates a /joint_commands message and puts its efforts in JOINT_NAMES order.

    ``check(names, effort, n_position, n_velocity)`` returns ``(effort, None)`` with `effort`
    the (9,) torques [N m] in JOINT_NAMES order (a reused buffer), or ``(None, reason)``.
    The usual case (names exactly in JOINT_NAMES order) costs one list comparison; other
    orders are resolved once and cached.
    """

    def __init__(self, joint_names=JOINT_NAMES):
        self.joint_names = list(joint_names)
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        self._orders: dict[tuple, np.ndarray] = {}
        self._out = np.zeros(len(self.joint_names))

    def check(self, names, effort, n_position: int = 0, n_velocity: int = 0):
        n = len(self.joint_names)
        if names == self.joint_names:
            order = None
        else:
            key = tuple(names)
            order = self._orders.get(key)
            if order is None:
                reason = self._names_problem(key)
                if reason:
                    return None, reason
                order = np.array([self._index[x] for x in key])
                if len(self._orders) < 64:
                    self._orders[key] = order
        if len(effort) != n:
            return None, f'effort has {len(effort)} values for {n} joint names'
        if n_position not in (0, n):
            return None, f'position has {n_position} values for {n} joint names (0 or {n})'
        if n_velocity not in (0, n):
            return None, f'velocity has {n_velocity} values for {n} joint names (0 or {n})'
        values = np.frombuffer(effort, dtype=np.float64) if isinstance(effort, array.array) \
            else np.asarray(effort, dtype=np.float64)
        if not np.isfinite(values).all():
            bad = [(names[i], values[i]) for i in range(n) if not math.isfinite(values[i])]
            return None, 'non-finite effort: ' + ', '.join(f'{j}={v}' for j, v in bad)
        if order is None:
            self._out[:] = values
        else:
            self._out[order] = values
        return self._out, None

    def _names_problem(self, names: tuple) -> str | None:
        problems = []
        seen, dup = set(), []
        for x in names:
            if x in seen and x not in dup:
                dup.append(x)
            seen.add(x)
        if dup:
            problems.append(f'duplicate joint names {dup}')
        unknown = [x for x in names if x not in self._index]
        if unknown:
            problems.append(f'unknown joint names {unknown}')
        missing = [x for x in self.joint_names if x not in seen]
        if missing:
            problems.append(f'missing joint names {missing}')
        return '; '.join(problems) if problems else None


def check_push(msg: WrenchStamped, duration: float) -> tuple[Push | None, str | None]:
    """A /plant/push message as a Push of `duration` [s] (time: the caller's), or a reason."""
    frame = msg.header.frame_id
    if frame not in PUSH_FRAMES:
        return None, f'frame_id {frame!r} is not one of {list(PUSH_FRAMES)}'
    f, m = msg.wrench.force, msg.wrench.torque
    force = (f.x, f.y, f.z)
    if not all(math.isfinite(x) for x in force):
        return None, f'non-finite force {list(force)} [N]'
    if any(x != 0.0 for x in (m.x, m.y, m.z)):
        return None, (f'torque {[m.x, m.y, m.z]} must be zero (a push is a force at the frame '
                      'origin)')
    impulse = tuple(x * duration for x in force)
    magnitude = math.sqrt(sum(x * x for x in impulse))
    if magnitude > MAX_IMPULSE:
        return None, (f'force {list(force)} N for push_duration {duration:g} s is '
                      f'{magnitude:.4g} N s, above {MAX_IMPULSE:g} N s')
    return Push(0.0, impulse, PUSH_FRAMES[frame], duration), None


def check_payload(msg: InertiaStamped) -> tuple[Payload | None, str | None]:
    """A /plant/payload message as a Payload (time: the caller's), or a reason."""
    if msg.header.frame_id != TOOL_FRAME:
        return None, f'frame_id {msg.header.frame_id!r} is not the tool frame {TOOL_FRAME!r}'
    c = msg.inertia.com
    payload = Payload(0.0, msg.inertia.m, (c.x, c.y, c.z))
    try:
        payload.validate('payload')
    except ValueError as exc:
        return None, str(exc)
    return payload, None


class _Throttled:
    """At most one log line per `period` [s wall]; says how many were suppressed."""

    def __init__(self, log, period: float = LOG_THROTTLE):
        self._log = log
        self._period = period
        self._last = -math.inf
        self._suppressed = 0

    def __call__(self, text: str) -> None:
        now = time.monotonic()
        if now - self._last < self._period:
            self._suppressed += 1
            return
        more = f' ({self._suppressed} more since the last report)' if self._suppressed else ''
        self._log(text + more)
        self._last = now
        self._suppressed = 0


def _quat_to_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


# --- the node ------------------------------------------------------------------------------
class PlantNode(Node):
    """The plant: one World, its publishers, the command subscription, the mode's timers.

    No module state: several instances can live in one process (composed mode).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        try:
            self._p = declare_parameters(self, parameter_specs(), self._on_parameters)
        except ParameterException as exc:   # e.g. a wrong type given with -p
            raise ParameterError(f'parameter refused: {exc}') from None
        p = self._p
        self.mode = p['mode']
        self.lockstep = self.mode == 'lockstep'
        try:
            config = dataclass_values(PlantConfig, p, gui=bool(p['gui']))
            config.validate()
        except ValueError as exc:   # PlantConfig's cross checks name the parameter
            raise ParameterError(str(exc)) from None
        self.config = config
        self._dt_ns = int(round(config.dt * 1e9))

        # Scenario, model errors, initial pose.
        nominal = urdf_path().read_text()
        conditions = PlantConditions()
        if p['scenario']:
            try:
                conditions = load_plant_conditions(p['scenario'])
            except (OSError, ValueError) as exc:
                raise ParameterError(f"parameter 'scenario' = {p['scenario']!r} refused: "
                                     f'{exc}') from None
        if conditions.model_errors is not None:
            errors, self.model_errors_label = (conditions.model_errors,
                                               conditions.model_errors_label)
        else:
            self.model_errors_label = p['model_errors']
            errors = ModelErrors.from_dict(p['model_errors'])
        arm = conditions.initial_arm_positions or (0.0,) * 7
        lower, upper = _arm_limits(nominal)
        outside = [f'{JOINT_NAMES[i]}={a:.4g} not in [{lower[i]:.4g}, {upper[i]:.4g}]'
                   for i, a in enumerate(arm) if not (lower[i] <= a <= upper[i])]
        if outside:
            raise ParameterError(f"parameter 'scenario' = {p['scenario']!r} refused: "
                                 f"plant.initial_arm_positions outside the joint limits: "
                                 f"{', '.join(outside)}")
        base = conditions.initial_base_pose or (0.0, 0.0, 0.0)
        try:
            true_urdf = apply_model_errors(nominal, errors)
        except ValueError as exc:
            raise ParameterError(f"parameter 'scenario' = {p['scenario']!r} refused: "
                                 f'{exc}') from None
        self.world = World(true_urdf, config)
        self._state: PlantState = self.world.reset(arm, base)
        self.world.schedule(conditions.disturbances)     # pushes and payloads at their times

        # Counters and flags (the status).
        self._steps = 0
        self._t_ns = 0
        self._publish_steps = max(1, int(round(p['realtime_publish_period'] * 1e9))
                                  // self._dt_ns)
        self._duration_steps = (int(round(p['duration'] * 1e9)) // self._dt_ns
                                if p['duration'] > 0 else 0)
        self.finished = False
        self.accepted = 0
        self.rejected = 0
        self.last_reject_reason = ''
        self.stale = 0
        self.last_stale_reason = ''
        self.overruns = 0     # realtime: times the wall clock ran away (sim time dropped)
        self.braking = not self.lockstep      # realtime: braked until the first command
        self.braking_reason = 'no command yet' if not self.lockstep else ''
        self._tipped_reported = False
        self._cmd = np.zeros(N_JOINTS)        # realtime: the newest valid command [N m]
        self.watchdog = self._make_watchdog(p)
        self._check = CommandCheck()
        self.pushes = 0                       # /plant/push and /plant/payload messages applied
        self.payloads = 0
        self.disturbances_rejected = 0
        self.last_disturbance_reject_reason = ''
        log = self.get_logger()
        self._log_reject = _Throttled(log.warning)
        self._log_disturbance = _Throttled(log.warning)
        self._log_stale = _Throttled(log.warning)
        self._world_us = np.zeros(TIMING_WINDOW)   # [us] World.step per step
        self._node_us = np.zeros(TIMING_WINDOW)    # [us] whole step incl. publishing
        self._timing_i = 0
        self._timing_n = 0
        self._rtf_wall = time.monotonic()
        self._rtf_steps = 0
        self.real_time_factor = 0.0

        # Publishers and preallocated messages.
        self.pub_clock = self.create_publisher(ClockMsg, 'clock', CLOCK_QOS)
        self.pub_joints = self.create_publisher(JointState, 'joint_states', STATE_QOS)
        self.pub_odom = self.create_publisher(Odometry, 'odom', STATE_QOS)
        self.pub_ee = self.create_publisher(PoseStamped, 'ground_truth/ee_pose', STATE_QOS)
        self.pub_cop = self.create_publisher(PointStamped, 'ground_truth/cop', STATE_QOS)
        self.pub_wrench = self.create_publisher(WrenchStamped, 'ground_truth/external_wrench',
                                                WRENCH_QOS)
        self.pub_payload = self.create_publisher(InertiaStamped, 'ground_truth/payload',
                                                 LATCHED_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, 'plant/status', STATUS_QOS)
        self.diagnostics = Diagnostics(self, 'physics', 'pybullet')
        self.pub_description = self.create_publisher(String, 'robot_description', LATCHED_QOS)
        self._make_messages()
        self.pub_description.publish(String(data=nominal))

        self._cmd_sub = self.create_subscription(JointState, 'joint_commands', self._on_command,
                                                 STATE_QOS)
        self.create_subscription(WrenchStamped, 'plant/push', self._on_push, STATUS_QOS)
        self.create_subscription(InertiaStamped, 'plant/payload', self._on_payload, STATUS_QOS)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p['status_period'], self.publish_status, clock=self._wall)
        self._step_timer = None
        awaited = [n.strip() for n in p['start_after_subscribers'].split(',') if n.strip()]
        # the start gate: (node, topic) subscriptions that must exist before the first state
        self._awaited = ([(n, self.pub_joints.topic_name) for n in awaited]
                         + parse_gate(p['start_gate'])) if self.lockstep else []
        self._gate_since: float | None = None
        if self.lockstep:
            self._last_published_steps = -1
            self.create_timer(REPUBLISH_PERIOD, self._republish, clock=self._wall)
        else:
            self._start_step_timer()
        self._missing = list(self._awaited)   # awaited subscriptions not seen yet
        self._gate_topics = sorted({t for _, t in self._awaited})
        self._gate_open = not self._missing
        if self._missing:
            self._gate_timer = self.create_timer(GATE_PERIOD, self._open_gate, clock=self._wall)
        else:
            self.publish_state()
            self._last_published_steps = self._steps
        log.info(f'plant up: mode {self.mode}, dt {config.dt * 1e3:g} ms, model errors '
                 f"{self.model_errors_label}, scenario {p['scenario'] or 'none'}, "
                 f"duration {p['duration'] or 'forever'}"
                 + ('' if self.lockstep else '; braked until the first command'))

    # --- parameters --------------------------------------------------------------------
    def _make_watchdog(self, p: dict) -> CommandWatchdog:
        # late: the answer came after the plant had published the next state
        return CommandWatchdog(int(round(p['watchdog_timeout'] * 1e9)),
                               2 * self._publish_steps * self._dt_ns,
                               int(round(p['brake_release_time'] * 1e9)))

    def _on_parameters(self, changed: dict) -> None:
        if 'watchdog_timeout' in changed:
            self.watchdog.timeout_ns = int(round(changed['watchdog_timeout'] * 1e9))
        if 'brake_release_time' in changed:
            self.watchdog.release_ns = int(round(changed['brake_release_time'] * 1e9))
        self._p.update(changed)
        if 'realtime_factor' in changed and not self.lockstep:
            self._start_step_timer()

    def _start_step_timer(self) -> None:
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
        self._rt_anchor_wall = time.monotonic()
        self._rt_anchor_steps = self._steps
        # one wake per published state: the steps between take the newest command as it is
        period = self._publish_steps * self.config.dt / self._p['realtime_factor']
        self._step_timer = self.create_timer(period, self._on_step_timer, clock=self._wall)

    # --- messages ----------------------------------------------------------------------
    def _make_messages(self) -> None:
        self._clock_msg = ClockMsg()
        js = JointState()
        js.name = list(JOINT_NAMES)
        js.position = array.array('d', bytes(8 * N_JOINTS))
        js.velocity = array.array('d', bytes(8 * N_JOINTS))
        js.effort = array.array('d', bytes(8 * N_JOINTS))
        # Views on the message's own buffers: filled without per-element Python work.
        self._js_q = np.frombuffer(js.position, dtype=np.float64)
        self._js_v = np.frombuffer(js.velocity, dtype=np.float64)
        self._js_e = np.frombuffer(js.effort, dtype=np.float64)
        self._js_msg = js
        od = Odometry()
        od.header.frame_id = 'odom'
        od.child_frame_id = 'base_link'
        self._odom_msg = od
        ee = PoseStamped()
        ee.header.frame_id = 'odom'
        self._ee_msg = ee
        cop = PointStamped()
        cop.header.frame_id = 'odom'
        self._cop_msg = cop
        # one per push point, frame_id = where the force acts, force in odom axes
        self._wrench_msgs = {point: WrenchStamped() for point in POINT_FRAMES}
        for point, msg in self._wrench_msgs.items():
            msg.header.frame_id = POINT_FRAMES[point]
        self._no_wrench_msg = WrenchStamped()          # none acts: zero, at base_link
        self._no_wrench_msg.header.frame_id = 'base_link'
        self._payload_published: tuple | None = None   # (mass, offset) last on the topic
        self._wrench_published: tuple | None = None    # ((point, force), ...) likewise
        self._epoch_published = -1                     # World.disturbance_epoch last seen
        self._status_values = {}
        keys = ['mode', 'tipped', 'braking', 'braking_reason', 'finished', 'commands_accepted',
                'commands_rejected', 'last_reject_reason', 'stale_commands',
                'last_stale_reason', 'pushes', 'payloads', 'disturbances_rejected',
                'last_disturbance_reject_reason', 'external_force', 'payload_mass',
                'real_time_factor', 'sim_time', 'steps', 'dt', 'tilt']
        keys += [f'normal_force.{n}' for n in WHEEL_LINKS + CASTER_LINKS]
        keys += ['world_step_us', 'node_step_us', 'overruns', 'model_errors',
                 'watchdog_timeout', 'late_commands', 'command_age_ms_median',
                 'command_age_ms_p99', 'command_age_ms_max']
        status = DiagnosticStatus(name='plant', hardware_id='pybullet')
        for k in keys:
            kv = KeyValue(key=k, value='')
            self._status_values[k] = kv
            status.values.append(kv)
        self._status = status
        self._status_msg = DiagnosticArray(status=[status])

    def publish_state(self) -> None:
        """Publish /clock, then the state messages, all for the current sim time t_k."""
        s = self._state
        stamp = ns_to_stamp(self._t_ns)
        self._clock_msg.clock = stamp
        self.pub_clock.publish(self._clock_msg)
        js = self._js_msg
        js.header.stamp = stamp
        self._js_q[:] = s.position
        self._js_v[:] = s.velocity
        self._js_e[:] = s.effort
        self.pub_joints.publish(js)
        od = self._odom_msg
        od.header.stamp = stamp
        pos, orn = s.base_position, s.base_orientation
        pose = od.pose.pose
        pose.position.x, pose.position.y, pose.position.z = float(pos[0]), float(pos[1]), \
            float(pos[2])
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
            float(orn[0]), float(orn[1]), float(orn[2]), float(orn[3]))
        rot_t = _quat_to_matrix(orn).T          # odom -> base_link axes
        v = rot_t @ s.base_linear_velocity
        w = rot_t @ s.base_angular_velocity
        tw = od.twist.twist
        tw.linear.x, tw.linear.y, tw.linear.z = float(v[0]), float(v[1]), float(v[2])
        tw.angular.x, tw.angular.y, tw.angular.z = float(w[0]), float(w[1]), float(w[2])
        self.pub_odom.publish(od)
        # the ground truth only when someone listens (the recorder, a test): a publisher
        # without readers delivers to nobody, so skipping it changes nothing but the cost
        if self.pub_ee.get_subscription_count():
            ee = self._ee_msg
            ee.header.stamp = stamp
            p, q = s.ee_position.tolist(), s.ee_orientation.tolist()
            pos, orn = ee.pose.position, ee.pose.orientation
            pos.x, pos.y, pos.z = p[0], p[1], p[2]
            orn.x, orn.y, orn.z, orn.w = q[0], q[1], q[2], q[3]
            self.pub_ee.publish(ee)
        if self.pub_cop.get_subscription_count():
            cop = self._cop_msg
            cop.header.stamp = stamp
            c = s.cop.tolist()
            cop.point.x, cop.point.y, cop.point.z = c[0], c[1], c[2]
            self.pub_cop.publish(cop)
        # on change only: a 1 kHz topic of zeros would cost every recorded run a topic
        if self.world.disturbance_epoch != self._epoch_published:
            self._epoch_published = self.world.disturbance_epoch
            wrench = tuple((point, tuple(force.tolist())) for point, force
                           in sorted(s.external_forces.items()))
            if wrench != self._wrench_published:
                self._publish_wrench(s, stamp)
                self._wrench_published = wrench
            payload = (s.payload_mass, tuple(s.payload_offset.tolist()))
            if payload != self._payload_published:
                self._publish_payload(payload, stamp)

    def _publish_wrench(self, s: PlantState, stamp) -> None:
        """The pushes from the step that led to t_k on: one message per point (frame_id the
        link, force [N] in odom axes, torque zero), or one zero message at base_link."""
        if not s.external_forces:
            self._no_wrench_msg.header.stamp = stamp
            self.pub_wrench.publish(self._no_wrench_msg)
            return
        for point, force in s.external_forces.items():
            msg = self._wrench_msgs[point]
            msg.header.stamp = stamp
            f = msg.wrench.force
            f.x, f.y, f.z = (float(x) for x in force)
            self.pub_wrench.publish(msg)

    def _publish_payload(self, payload: tuple, stamp) -> None:
        """The payload held from t_k on (latched): mass [kg], its centre in ee_link [m] and a
        solid sphere's inertia about it [kg m^2]; m = 0: none."""
        mass, offset = payload
        msg = InertiaStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = TOOL_FRAME
        msg.inertia.m = float(mass)
        msg.inertia.com.x, msg.inertia.com.y, msg.inertia.com.z = offset
        i = 0.4 * mass * PAYLOAD_RADIUS ** 2
        msg.inertia.ixx = msg.inertia.iyy = msg.inertia.izz = i
        self.pub_payload.publish(msg)
        self._payload_published = payload

    def publish_status(self) -> None:
        now = time.monotonic()
        wall = now - self._rtf_wall
        if wall > 0:
            self.real_time_factor = (self._steps - self._rtf_steps) * self.config.dt / wall
        self._rtf_wall, self._rtf_steps = now, self._steps
        s = self._state
        tipped = bool(s.tipped)
        v = self._status_values
        v['mode'].value = self.mode
        v['tipped'].value = 'true' if tipped else 'false'
        v['braking'].value = 'true' if self.braking else 'false'
        v['braking_reason'].value = self.braking_reason
        v['finished'].value = 'true' if self.finished else 'false'
        v['commands_accepted'].value = str(self.accepted)
        v['commands_rejected'].value = str(self.rejected)
        v['last_reject_reason'].value = self.last_reject_reason
        v['stale_commands'].value = str(self.stale)
        v['last_stale_reason'].value = self.last_stale_reason
        v['pushes'].value = str(self.pushes)
        v['payloads'].value = str(self.payloads)
        v['disturbances_rejected'].value = str(self.disturbances_rejected)
        v['last_disturbance_reject_reason'].value = self.last_disturbance_reject_reason
        v['external_force'].value = ' '.join(
            f'{point}:[{", ".join(f"{x:.3f}" for x in force)}]'
            for point, force in s.external_forces.items())
        v['payload_mass'].value = f'{s.payload_mass:g}'
        v['real_time_factor'].value = f'{self.real_time_factor:.4f}'
        v['sim_time'].value = f'{self._t_ns * 1e-9:.9f}'
        v['steps'].value = str(self._steps)
        v['dt'].value = f'{self.config.dt:g}'
        v['tilt'].value = f'{s.tilt:.6f}'
        for name, force in s.normal_forces.items():
            kv = v.get(f'normal_force.{name}')
            if kv is not None:
                kv.value = f'{force:.3f}'
        n = self._timing_n
        v['world_step_us'].value = f'{np.median(self._world_us[:n]):.1f}' if n else ''
        v['node_step_us'].value = f'{np.median(self._node_us[:n]):.1f}' if n else ''
        v['overruns'].value = str(self.overruns)
        v['model_errors'].value = self.model_errors_label
        v['watchdog_timeout'].value = f"{self._p['watchdog_timeout']:g}"
        wd = self.watchdog           # realtime: commands that came after the next state
        v['late_commands'].value = str(wd.late)
        for key, age in zip(('median', 'p99', 'max'), wd.age_stats(), strict=True):
            v[f'command_age_ms_{key}'].value = f'{age * 1e3:.1f}'
        st = self._status
        if tipped:
            st.level, st.message = DiagnosticStatus.ERROR, 'tipped'
        elif self.finished:
            st.level, st.message = DiagnosticStatus.OK, 'finished: duration reached'
        elif self.braking:
            st.level, st.message = DiagnosticStatus.WARN, f'braking: {self.braking_reason}'
        elif not self._gate_open:
            shown = ', '.join(n if t == self.pub_joints.topic_name else f'{n}:{t}'
                              for n, t in self._missing[:5])
            more = len(self._missing) - 5
            st.level, st.message = (DiagnosticStatus.OK, 'waiting for subscribers: '
                                    + (shown or 'all there, settling')
                                    + (f' and {more} more' if more > 0 else ''))
        elif self.lockstep and self.accepted == 0:
            st.level, st.message = DiagnosticStatus.OK, 'waiting for the first command'
        else:
            st.level, st.message = DiagnosticStatus.OK, 'running'
        self._status_msg.header.stamp = ns_to_stamp(self._t_ns)
        self.pub_status.publish(self._status_msg)
        self.diagnostics.publish(self._status_msg)

    # --- stepping ----------------------------------------------------------------------
    def _step(self, effort: np.ndarray | None) -> None:
        """One physics step (effort [N m] in JOINT_NAMES order, or None: brake), publish."""
        t0 = time.perf_counter()
        self._state = self.world.step(effort, brake=effort is None)
        t1 = time.perf_counter()
        self._steps += 1
        self._t_ns = self._steps * self._dt_ns
        if self.lockstep or self._steps % self._publish_steps == 0:
            self.publish_state()
        i = self._timing_i
        self._world_us[i] = (t1 - t0) * 1e6
        self._node_us[i] = (time.perf_counter() - t0) * 1e6
        self._timing_i = (i + 1) % TIMING_WINDOW
        if self._timing_n < TIMING_WINDOW:
            self._timing_n += 1
        if self._state.tipped and not self._tipped_reported:
            self._tipped_reported = True
            self.get_logger().warning(
                f'robot tipped at t = {self._t_ns * 1e-9:.3f} s (tilt {self._state.tilt:.3f} '
                f'rad, limit {self.config.tilt_limit} rad, normal forces '
                + ', '.join(f'{k} {f:.1f} N' for k, f in self._state.normal_forces.items())
                + ')')
        if self._duration_steps and self._steps >= self._duration_steps:
            self._finish()

    def _finish(self) -> None:
        self.finished = True
        self._set_braking(True, 'duration reached')
        self.get_logger().info(f'duration reached at t = {self._t_ns * 1e-9:.3f} s after '
                               f'{self._steps} steps: braked, no further steps')
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
            self._step_timer = None
        self.publish_status()

    def _set_braking(self, on: bool, reason: str = '') -> None:
        if on and not self.braking:
            self.get_logger().warning(f'braking at t = {self._t_ns * 1e-9:.3f} s: {reason}')
        elif not on and self.braking:
            self.get_logger().info(f'fresh commands at t = {self._t_ns * 1e-9:.3f} s: '
                                   'brake released')
        self.braking, self.braking_reason = on, reason

    def _reject(self, reason: str) -> None:
        self.rejected += 1
        self.last_reject_reason = reason
        self._log_reject(f'/joint_commands dropped: {reason}')

    def _stale(self, reason: str) -> None:
        self.stale += 1
        self.last_stale_reason = reason
        self._log_stale(f'/joint_commands ignored (stale): {reason}')

    def _on_command(self, msg: JointState) -> None:
        effort, reason = self._check.check(msg.name, msg.effort, len(msg.position),
                                           len(msg.velocity))
        if effort is None:
            self._reject(reason)
            return
        ns = stamp_to_ns(msg.header.stamp)
        if self.finished:
            return
        if self.lockstep:
            if not self._gate_open:
                self._stale('the start gate is closed (no state published yet)')
                return
            if ns != self._t_ns:
                self._stale(f'stamp {ns} ns is not the current sim time {self._t_ns} ns')
                return
            self.accepted += 1
            self._step(effort)
            return
        # realtime: keep the newest valid command; the step timer applies it
        refusal = self.watchdog.refusal(ns, self._t_ns)
        if refusal:
            self._stale(refusal)
            return
        self.accepted += 1
        self._cmd[:] = effort
        self.watchdog.arrive(ns, self._t_ns)

    def _reject_disturbance(self, topic: str, reason: str) -> None:
        self.disturbances_rejected += 1
        self.last_disturbance_reject_reason = f'{topic}: {reason}'
        self._log_disturbance(f'{topic} dropped: {reason}')

    def _on_push(self, msg: WrenchStamped) -> None:
        push, reason = check_push(msg, self._p['push_duration'])
        if push is None:
            self._reject_disturbance('/plant/push', reason)
            return
        self.pushes += 1
        self.world.push(push.at, push.force, push.duration)
        self.get_logger().info(f'push at t = {self._t_ns * 1e-9:.3f} s: {push.at}, force '
                               f'{list(push.force)} N for {push.duration:g} s')

    def _on_payload(self, msg: InertiaStamped) -> None:
        payload, reason = check_payload(msg)
        if payload is None:
            self._reject_disturbance('/plant/payload', reason)
            return
        self.payloads += 1
        self.world.set_payload(payload.mass, payload.offset)
        self.get_logger().info(f'payload at t = {self._t_ns * 1e-9:.3f} s: {payload.mass:g} '
                               f'kg at {list(payload.offset)} m in {TOOL_FRAME}')

    def _open_gate(self) -> None:
        """lockstep start gate: publish the first state once every awaited (node, topic)
        subscription exists and GATE_SETTLE has passed since."""
        present = set()
        for topic in self._gate_topics:
            present.update((i.node_name, topic)
                           for i in self.get_subscriptions_info_by_topic(topic))
        self._missing = [a for a in self._awaited if a not in present]
        if not self._missing:
            # and the plant's own writers matched to them (the graph can list a reader that a
            # writer has not matched yet: its first states would go past it)
            self._missing = [(f'{n} readers', t) for t, n in self._unmatched()]
        if self._missing:
            self._gate_since = None
            return
        now = time.monotonic()
        if self._gate_since is None:
            self._gate_since = now
        if now - self._gate_since < GATE_SETTLE:
            return
        self.destroy_timer(self._gate_timer)
        self._gate_open = True
        nodes = sorted({n for n, _ in self._awaited})
        self.get_logger().info(f"start gate open: {', '.join(nodes)} subscribed to "
                               f'{len(self._awaited)} awaited (node, topic) pairs')
        self.publish_state()
        self._last_published_steps = self._steps

    def _unmatched(self) -> list[tuple[str, int]]:
        """(topic, awaited readers) of the plant's state topics whose writer has matched
        fewer readers than the gate awaits on them."""
        out = []
        for pub in (self.pub_clock, self.pub_joints, self.pub_odom, self.pub_ee, self.pub_cop,
                    self.pub_wrench):
            want = sum(1 for _, t in self._awaited if t == pub.topic_name)
            if want and pub.get_subscription_count() < want:
                out.append((pub.topic_name, want))
        return out

    def _republish(self) -> None:
        """lockstep: while waiting for the command of t_k, say t_k again (same stamp)."""
        if not self._gate_open:
            return      # the start gate is still closed
        if self._steps == self._last_published_steps:
            self.publish_state()
        self._last_published_steps = self._steps

    def _on_step_timer(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        target = int((now - self._rt_anchor_wall) * self._p['realtime_factor']
                     / self.config.dt)
        due = target - (self._steps - self._rt_anchor_steps)
        if due <= 0:
            return
        most = MAX_CATCH_UP_PERIODS * self._publish_steps
        if due > most:   # overloaded: do not burst, fall behind honestly
            due = most
            self.overruns += 1
            self._rt_anchor_wall = now
            self._rt_anchor_steps = self._steps + due
        self._take_commands()
        for _ in range(due):
            verdict = self.watchdog.check(self._t_ns)
            self._set_braking(verdict.brake, verdict.reason)
            self._step(None if verdict.brake else self._cmd)
            if self.finished:
                return

    def _take_commands(self) -> None:
        """realtime: the commands that came since the last wake, taken before stepping (the
        executor runs timers before subscriptions: a command would otherwise wait a period)."""
        sub = self._cmd_sub
        while True:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            self._on_command(taken[0])

    # --- reading -----------------------------------------------------------------------
    @property
    def sim_time_ns(self) -> int:
        return self._t_ns

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def state(self) -> PlantState:
        return self._state

    def close(self) -> None:
        if getattr(self, 'world', None) is not None:
            self.world.close()
            self.world = None


def main(args=None) -> None:
    raise SystemExit(run_node(PlantNode, args=args))


if __name__ == '__main__':
    main()
