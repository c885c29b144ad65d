"""Node ``recorder``: records topics to a rosbag2 MCAP bag, never deserializing a message.

Parameters (all read at start; ``flush_interval`` may also be changed while recording):
- ``output`` (string): bag folder to create; default ``bags/<date>_<time>_<scenario>``.
  An existing path is refused (the node exits non-zero, naming it).
- ``scenario`` (string): the scenario name for the default output name and custom_data.
- ``topics`` (string array): topics to record; empty = all (see ``regex``).
- ``regex`` / ``exclude_regex`` (string): record the topics a Python ``re.search`` of the regex
  finds (empty: every topic), minus those ``exclude_regex`` finds.
- ``include_hidden`` (bool): also record hidden topics (a name part starting with ``_``).
- ``flush_interval`` [s of log time] in (0, 1], default 0.5: after a SIGKILL everything logged
  more than this before the last message is on disk and readable.
- ``depth`` (int): subscription queue depth per topic (default 1000: nothing lost at 1 kHz
  while the recorder writes a chunk).
- ``drain`` (int): messages a callback takes from its topic's queue besides its own (64).
- ``discovery_period`` [s, wall clock]: how often new topics are looked for (default 0.2).
- ``status_period`` [s, wall clock]: ``/recorder/status`` (DiagnosticArray) rate; 0 disables.
- ``use_sim_time``: when true, log time = receive time on the ROS (``/clock``) clock.
- ``tf`` (bool, default true): also write ``/tf`` and ``/tf_static`` into the bag, the nominal
  URDF's forward kinematics of the recorded ``/joint_states`` and ``/odom``
  (:mod:`zmp_mm_control.bag.tf`), when the selection (``topics``, ``regex``...) takes ``/tf``;
  the graph's own ``/tf`` topics are then not recorded.

Every subscription is raw (serialized CDR in, CDR out) and its QoS adapts to the publishers'
offers the way rosbag2 does (reliable if all offer reliable, transient_local if all offer it,
so latched topics are recorded). SIGINT and SIGTERM close the bag: MCAP summary and index, then
``metadata.yaml``.
"""
from __future__ import annotations

import datetime
import re
import signal
import sys
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from zmp_mm_control.bag.interrupts import defer_sigint_during_writes
from zmp_mm_control.bag.tf import TF_STATIC_TOPIC, TF_TOPIC, attach_tf
from zmp_mm_control.bag.types import UnknownMessageType, message_class, qos_to_dict, type_hash
from zmp_mm_control.bag.writer import BagExistsError, BagWriter
from zmp_mm_control.ros.common import ParameterError, spin_profiled
from zmp_mm_control.ros.diagnostics import Diagnostics
from zmp_mm_control.ros.runtime import freeze_heap
from zmp_mm_control.ros.runtime import make_executor as runtime_executor

STATUS_TOPIC = '/recorder/status'


def default_output(scenario: str, now: datetime.datetime | None = None,
                   root: Path = Path('bags')) -> Path:
    """``bags/2026-12-12_10-31-05_paper`` (a ``_2``, ``_3`` ... suffix if that exists)."""
    now = now or datetime.datetime.now()
    stem = now.strftime('%Y-%m-%d_%H-%M-%S')
    if scenario:
        stem += '_' + re.sub(r'[^A-Za-z0-9_.-]+', '-', scenario)
    candidate = root / stem
    n = 2
    while candidate.exists():
        candidate = root / f'{stem}_{n}'
        n += 1
    return candidate


def _is_hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


class Recorder(Node):
    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        d = self._declare
        d('output', '', 'bag folder to create; empty: bags/<date>_<time>_<scenario>')
        d('scenario', '', 'scenario name, used in the default output name and custom_data')
        d('topics', Parameter.Type.STRING_ARRAY, 'topics to record; empty: all topics')
        d('regex', '', 'record topics this Python regex finds (re.search); empty: all')
        d('exclude_regex', '', 'do not record topics this Python regex finds (re.search)')
        d('include_hidden', False, 'also record hidden topics (a name part starting with _)')
        d('flush_interval', 0.5, '[s] of log time a chunk may span before it is written; '
          'bounds what a SIGKILL loses; in (0, 1]')
        d('depth', 1000, 'subscription queue depth per topic [messages], >= 1')
        d('drain', 64, 'messages a topic callback takes from its queue besides its own '
          '(0: one message per executor wake-up), >= 0')
        d('discovery_period', 0.2, '[s] wall-clock period of the search for new topics')
        d('status_period', 1.0, '[s] wall-clock period of /recorder/status; 0 disables it')
        d('tf', True, 'write /tf and /tf_static (nominal URDF forward kinematics of '
          '/joint_states and /odom) into the bag')

        self.flush_interval = self._validated_flush(self.get_parameter('flush_interval').value)
        self.depth = int(self.get_parameter('depth').value)
        if self.depth < 1:
            raise ParameterError(f"parameter 'depth' must be >= 1 [messages], got {self.depth}")
        self.drain = int(self.get_parameter('drain').value)
        if self.drain < 0:
            raise ParameterError(f"parameter 'drain' must be >= 0 [messages], got {self.drain}")
        self.discovery_period = self._positive('discovery_period')
        self.status_period = float(self.get_parameter('status_period').value)
        if self.status_period < 0:
            raise ParameterError(f"parameter 'status_period' must be >= 0 [s], "
                                 f'got {self.status_period}')
        try:
            topics = self.get_parameter('topics').value or []
        except rclpy.exceptions.ParameterUninitializedException:
            topics = []  # declared as a string array with no default: none given
        self.topic_list = [self._resolve(t) for t in topics if t]
        self.regex = self._regex('regex')
        self.exclude_regex = self._regex('exclude_regex')
        self.include_hidden = bool(self.get_parameter('include_hidden').value)
        scenario = self.get_parameter('scenario').value
        output = self.get_parameter('output').value
        self.output = Path(output) if output else default_output(scenario)
        custom = {'recorder': 'zmp_mm_control', 'scenario': scenario} if scenario else {
            'recorder': 'zmp_mm_control'}
        try:
            self.writer = BagWriter(self.output, int(round(self.flush_interval * 1e9)),
                                    custom_data=custom)
        except BagExistsError as exc:
            raise ParameterError(f"parameter 'output': {exc}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._subscriptions_by_topic: dict[str, object] = {}
        self._skipped: set[str] = set()
        self._own_status = self._resolve(STATUS_TOPIC)
        defer_sigint_during_writes()    # a Ctrl-C waits until the message is written
        self._own_topics: set[str] = set()
        if self.get_parameter('tf').value and self.wanted(TF_TOPIC):   # as the selection says
            attach_tf(self.writer, warn=self.get_logger().warning)
            self._own_topics = {TF_TOPIC, TF_STATIC_TOPIC}
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_write_wall = time.monotonic()
        self._status_pub = None
        if self.status_period > 0:
            from diagnostic_msgs.msg import DiagnosticArray
            self._diag_type = DiagnosticArray
            self._status_pub = self.create_publisher(DiagnosticArray, STATUS_TOPIC, 10)
            self._diagnostics = Diagnostics(self, 'recording', 'zmp_mm_control')
            self.create_timer(self.status_period, self._publish_status, clock=self._wall)
        self.create_timer(self.discovery_period, self._discover, clock=self._wall)
        self.create_timer(max(self.flush_interval, 0.1), self._flush_if_idle, clock=self._wall)
        self.get_logger().info(
            f"recording to '{self.output}' "
            f"({'sim' if self.get_parameter('use_sim_time').value else 'system'} time, "
            f'flush every {self.flush_interval} s of log time): '
            + (', '.join(self.topic_list) if self.topic_list else
               f"all topics{' matching ' + self.regex.pattern if self.regex else ''}"))
        self._discover()

    # -- parameters ---------------------------------------------------------------------------
    def _declare(self, name, default, description):
        # Ranges are checked here (a message naming the parameter), not by rclpy.
        self.declare_parameter(name, default, ParameterDescriptor(description=description))

    @staticmethod
    def _validated_flush(value) -> float:
        value = float(value)
        if not (0.0 < value <= 1.0):
            raise ParameterError(f"parameter 'flush_interval' must be in (0, 1] [s], "
                                 f'got {value}')
        return value

    def _positive(self, name) -> float:
        value = float(self.get_parameter(name).value)
        if not value > 0:
            raise ParameterError(f"parameter '{name}' must be > 0 [s], got {value}")
        return value

    def _regex(self, name):
        text = self.get_parameter(name).value
        if not text:
            return None
        try:
            return re.compile(text)
        except re.error as exc:
            raise ParameterError(f"parameter '{name}': '{text}' is not a valid regex "
                                 f'({exc})') from None

    def _resolve(self, topic: str) -> str:
        return self.resolve_topic_name(topic)

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'flush_interval':
                try:
                    value = self._validated_flush(p.value)
                except (ParameterError, TypeError, ValueError) as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                self.flush_interval = value
                self.writer.flush_interval_ns = int(round(value * 1e9))
            elif p.name in ('use_sim_time',):
                continue
            elif p.name in ('output', 'scenario', 'topics', 'regex', 'exclude_regex',
                            'include_hidden', 'depth', 'drain', 'discovery_period',
                            'status_period', 'tf'):
                return SetParametersResult(
                    successful=False,
                    reason=f"parameter '{p.name}' is read at start only; restart the recorder")
        return SetParametersResult(successful=True)

    # -- topics -------------------------------------------------------------------------------
    def wanted(self, topic: str) -> bool:
        if topic == self._own_status or topic in self._own_topics:
            return False
        if self.topic_list:
            return topic in self.topic_list
        if not self.include_hidden and _is_hidden(topic):
            return False
        if self.regex is not None and not self.regex.search(topic):
            return False
        if self.exclude_regex is not None and self.exclude_regex.search(topic):
            return False
        return True

    def _discover(self) -> None:
        try:
            names_and_types = self.get_topic_names_and_types()
        except Exception:  # noqa: BLE001 - context shutting down
            return
        for topic, types in names_and_types:
            if topic in self._subscriptions_by_topic or topic in self._skipped:
                continue
            if not self.wanted(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: wait for a publisher and its QoS offer
            self._subscribe(topic, types, publishers)

    def _subscribe(self, topic: str, types: list[str], publishers) -> None:
        type_name = publishers[0].topic_type or types[0]
        if len(set(types)) > 1:
            self.get_logger().warning(f"topic '{topic}' has several types {types}; "
                                      f"recording '{type_name}'")
        try:
            msg_class = message_class(type_name)
            offers = [qos_to_dict(p.qos_profile) for p in publishers
                      if p.topic_type == type_name]
            hash_ = type_hash(type_name) or str(publishers[0].topic_type_hash)
            self.writer.add_topic(topic, type_name, offers, hash_)
        except (UnknownMessageType, AttributeError, ModuleNotFoundError, ValueError) as exc:
            self.get_logger().warning(f"not recording '{topic}': type '{type_name}' is not "
                                      f'installed here ({exc})')
            self._skipped.add(topic)
            return
        reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                       for p in publishers)
        latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for p in publishers)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        callback = self._callback_for(topic)
        sub = self.create_subscription(msg_class, topic, callback, qos, raw=True)
        callback.holder['sub'] = sub
        self._subscriptions_by_topic[topic] = sub
        self.get_logger().info(f"recording '{topic}' ({type_name}, "
                               f"{'reliable' if reliable else 'best_effort'}"
                               f"{', transient_local' if latched else ''})")

    def _callback_for(self, topic: str):
        """The raw callback of `topic`: write this message, then drain what else is queued.

        Taking the queued messages here (up to ``drain``) instead of one per executor wake-up
        saves the executor's wait-set round trip per message: that is what lets one Python
        thread keep up with 1 kHz on ~10 topics (bench/bench_recorder.py).
        """
        write = self.writer.write
        clock = self.get_clock()
        holder = {}
        drain = self.drain

        def callback(data: bytes, info: dict) -> None:
            write(topic, clock.now().nanoseconds, data,
                  info.get('source_timestamp'), info.get('publication_sequence_number', 0))
            sub = holder.get('sub')
            if sub is not None and drain:
                handle, msg_type = sub.handle, sub.msg_type
                for _ in range(drain):
                    with handle:
                        taken = handle.take_message(msg_type, True)
                    if taken is None:
                        break
                    data, info = taken
                    write(topic, clock.now().nanoseconds, data, info.get('source_timestamp'),
                          info.get('publication_sequence_number', 0))
            self._last_write_wall = time.monotonic()

        callback.holder = holder
        return callback

    # -- housekeeping -------------------------------------------------------------------------
    def _flush_if_idle(self) -> None:
        """A stalled sim clock must not keep messages in memory: flush on the wall clock too."""
        if self.writer.closed or not self.writer.unflushed:
            return
        if time.monotonic() - self._last_write_wall >= self.flush_interval:
            self.writer.flush()

    def _publish_status(self) -> None:
        if self._status_pub is None or self.writer.closed:
            return
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        counts = self.writer.counts()
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name='recorder',
                                  message=f'recording to {self.output}',
                                  hardware_id='zmp_mm_control')
        status.values = [KeyValue(key='bag', value=str(self.output)),
                         KeyValue(key='messages', value=str(sum(counts.values()))),
                         KeyValue(key='topics', value=str(len(counts))),
                         KeyValue(key='unflushed', value=str(self.writer.unflushed))]
        status.values += [KeyValue(key=f'count {t}', value=str(n)) for t, n in counts.items()]
        msg = self._diag_type(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._status_pub.publish(msg)
        self._diagnostics.publish(msg)

    def close(self) -> dict | None:
        """Close the bag (idempotent); returns its metadata."""
        if self.writer.closed:
            return None
        info = self.writer.close()
        n = info['message_count']
        print(f"[recorder] closed bag '{self.output}': {n} messages on "
              f"{len(info['topics_with_message_count'])} topics", flush=True)
        return info


def make_executor(context=None):
    """The executor the recorder spins in: the package's (``ros/runtime.py``, the LeanExecutor
    by default), which takes every message a ready subscription holds in one wake; rclpy's
    SingleThreadedExecutor rebuilt its wait set per message (in a realtime run at 250 Hz it
    spent 6.4 s of 10 in that, the largest CPU user of the graph)."""
    return runtime_executor(context=context)


def main(args=None) -> int:
    rclpy.init(args=args)  # rclpy's handlers: SIGINT and SIGTERM both end the spin
    try:
        recorder = Recorder()
    except (ParameterError, rclpy.exceptions.ParameterException, TypeError) as exc:
        print(f'[recorder] error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    executor.add_node(recorder)
    freeze_heap()
    try:
        spin_profiled(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # A second signal must not cut the closing of the bag short.
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        recorder.close()
        executor.shutdown(timeout_sec=0.5)
        recorder.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
