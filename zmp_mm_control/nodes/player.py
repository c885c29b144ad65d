"""Node ``player``: publishes a bag's messages with their recorded timing, and ``/clock``.

Parameters:
- ``bag`` (string, required): the bag folder or its ``.mcap`` file.
- ``rate`` (double > 0, default 1.0): playback speed factor (2.0: twice as fast).
- ``loop`` (bool): start again at the end, until SIGINT / SIGTERM.
- ``topics`` (string array): topics to play; empty: all (a recorded ``/clock`` is replaced
  by the player's own when ``publish_clock``). A topic that is not in the bag is refused.
- ``start_offset`` [s] (>= 0): skip the first seconds of the bag (log time).
- ``publish_clock`` (bool, default true): publish ``/clock`` = the log time of each message
  (once per new log time, before the message), so ``use_sim_time`` nodes run on the bag's time.
- ``delay`` [s, wall] (>= 0): wait before the first message (lets subscribers match).
- ``wait_for_subscribers`` (int >= 0): before playing, wait (up to 10 s) until the
  player's publishers (``/clock`` included) have that many subscriptions in total.
- ``linger`` [s, wall] (>= 0, default 0.5): stay up after the last message so reliable
  subscribers get it, then exit 0.
- ``lockstep`` (bool, default false): instead of the recorded timing, play one *state* (the
  played topics' messages with one header stamp) at a time and wait until the downstream
  answer stamped the same arrives on ``lockstep_topic``, then the next (see below).
- ``lockstep_topic`` (string, default ``/zmp``) and ``lockstep_type`` (default
  ``geometry_msgs/msg/PointStamped``): the answer; its type must begin with a
  ``std_msgs/Header``.
- ``lockstep_timeout`` [s, wall] (> 0, default 5.0): give up waiting for the answer of a
  state after this (a warning, counted); the state is re-published every 0.5 s meanwhile.
- ``lockstep_max_unanswered`` (int >= 1, default 3): this many states in a row without an
  answer end the replay (an error; exit 1): nothing is answering any more.
- ``lockstep_match_timeout`` [s, wall] (> 0, default 30): wait this long for the downstream to
  match; with no publisher on ``lockstep_topic`` by then the replay does not start (exit 1).

Each topic is published with the QoS its recorded publishers offered (reliability and
durability from the bag's ``offered_qos_profiles``; keep_last 1000, or 1 when latched).
Messages go out as recorded bytes (raw publishers): nothing is deserialized.
Message ``i`` is published at wall time ``start + (t_i - t_first) / rate``
(:func:`schedule`); a late message goes out at once, so the order is always the bag's.

**Lockstep** (deterministic replay into a node, e.g. the ZMP observer on a recorded run): every
played topic must be stamped (a message type beginning with ``std_msgs/Header``). Messages are
grouped by header stamp (read from the CDR bytes, nothing else is deserialized); a state is
played when it has a message on every played topic (a reorder window of
``LOCKSTEP_WINDOW`` stamps absorbs a realtime recording's interleaving), in stamp order,
``/clock`` = its stamp first. A repeated message (a lockstep plant's re-publication: same
topic, same stamp) or one not newer than the last played state is skipped and counted
(``repeats``); a state that lacks a topic is published without waiting for an answer
(``incomplete``). Before the first state the player waits (up to 30 s) until every state
publisher has a subscription and the answer topic a publisher (``lockstep_match_timeout``;
no answer publisher by then: exit 1). ``rate`` is not used; ``loop`` is refused (the
downstream drops stamps that are not newer). The final log line is ``lockstep: N states, A
answered, U unanswered, I incomplete, R repeats skipped``; the exit code is 1 when a state was
unanswered or the replay gave up, so that a bounded wait (at most ``lockstep_match_timeout`` +
``lockstep_max_unanswered`` x ``lockstep_timeout`` of waiting in vain) ends every replay.
"""
from __future__ import annotations

import struct
import sys
import threading
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from zmp_mm_control.bag.reader import BagReader, NotMcapError
from zmp_mm_control.bag.types import UnknownMessageType, message_class, qos_from_dicts
from zmp_mm_control.ros.common import ParameterError, ns_to_stamp

LOCKSTEP_WINDOW = 64        # stamps a lockstep replay keeps pending while a state completes
LOCKSTEP_REPUBLISH = 0.5    # [s wall] lockstep: re-publish the waiting state this often
LOCKSTEP_MATCH_TIMEOUT = 30.0   # [s wall] lockstep: default wait for the downstream to match


class LockstepAbort(RuntimeError):
    """The lockstep replay cannot go on: nothing answers."""


def header_stamp_ns(cdr: bytes) -> int:
    """[ns] the header stamp of a serialized message whose first field is a std_msgs/Header
    (CDR: 4 bytes of encapsulation, then ``int32 sec``, ``uint32 nanosec``)."""
    if len(cdr) < 12:
        raise ValueError(f'a {len(cdr)}-byte message has no header stamp')
    sec, nanosec = struct.unpack_from('<iI' if cdr[1] & 1 else '>iI', cdr, 4)
    return sec * 10**9 + nanosec


def has_header(cls) -> bool:
    """Whether messages of the rclpy class `cls` begin with a std_msgs/Header."""
    fields = cls.get_fields_and_field_types()
    return bool(fields) and next(iter(fields.items())) == ('header', 'std_msgs/Header')


def schedule(log_time_ns: int, first_ns: int, rate: float) -> float:
    """[s] wall-clock offset from the start of playback at which a message is due."""
    return (log_time_ns - first_ns) / 1e9 / rate


class Player(Node):
    def __init__(self, **kwargs):
        super().__init__('player', **kwargs)
        d = lambda name, default, text: self.declare_parameter(  # noqa: E731
            name, default, ParameterDescriptor(description=text))
        d('bag', '', 'bag folder or .mcap file to play (required)')
        d('rate', 1.0, 'playback speed factor, > 0 (2.0: twice as fast)')
        d('loop', False, 'play again from the start at the end')
        d('topics', Parameter.Type.STRING_ARRAY, 'topics to play; empty: all')
        d('start_offset', 0.0, '[s] of log time skipped at the start of the bag, >= 0')
        d('publish_clock', True, 'publish /clock from the log times')
        d('delay', 0.0, '[s] wall-clock wait before the first message, >= 0')
        d('wait_for_subscribers', 0, 'subscriptions (total over the publishers) to wait for '
          'before playing (max 10 s)')
        d('linger', 0.5, '[s] wall-clock stay after the last message, >= 0')
        d('lockstep', False, 'play one state (a header stamp) at a time, each after the answer '
          'to the previous one arrived on lockstep_topic')
        d('lockstep_topic', '/zmp', 'lockstep: the topic of the downstream answer')
        d('lockstep_type', 'geometry_msgs/msg/PointStamped',
          'lockstep: the answer type (stamped: it begins with a std_msgs/Header)')
        d('lockstep_timeout', 5.0, '[s] lockstep: wall-clock wait for an answer, > 0')
        d('lockstep_max_unanswered', 3, 'lockstep: states in a row without an answer that end '
          'the replay (exit 1), >= 1')
        d('lockstep_match_timeout', LOCKSTEP_MATCH_TIMEOUT, '[s] lockstep: wall-clock wait for '
          'the downstream to match; no answer publisher by then: exit 1; > 0')

        g = lambda name: self.get_parameter(name).value  # noqa: E731
        self.rate = float(g('rate'))
        if not self.rate > 0:
            raise ParameterError(f"parameter 'rate' must be > 0, got {self.rate}")
        self.loop = bool(g('loop'))
        self.start_offset = float(g('start_offset'))
        if self.start_offset < 0:
            raise ParameterError(f"parameter 'start_offset' must be >= 0 [s], "
                                 f'got {self.start_offset}')
        for name in ('delay', 'linger'):
            if float(g(name)) < 0:
                raise ParameterError(f"parameter '{name}' must be >= 0 [s], got {g(name)}")
        self.delay, self.linger = float(g('delay')), float(g('linger'))
        self.wait_subscribers = int(g('wait_for_subscribers'))
        if self.wait_subscribers < 0:
            raise ParameterError("parameter 'wait_for_subscribers' must be >= 0")
        self.publish_clock = bool(g('publish_clock'))
        self.lockstep = g('lockstep')
        if not isinstance(self.lockstep, bool):
            raise ParameterError(f"parameter 'lockstep' must be a boolean, got {self.lockstep!r}")
        self.lockstep_timeout = g('lockstep_timeout')
        if (isinstance(self.lockstep_timeout, bool)
                or not isinstance(self.lockstep_timeout, (int, float))
                or not self.lockstep_timeout > 0):
            raise ParameterError(f"parameter 'lockstep_timeout' must be > 0 [s], "
                                 f'got {self.lockstep_timeout!r}')
        self.lockstep_timeout = float(self.lockstep_timeout)
        self.max_unanswered = g('lockstep_max_unanswered')
        if isinstance(self.max_unanswered, bool) or not isinstance(self.max_unanswered, int) \
                or self.max_unanswered < 1:
            raise ParameterError(f"parameter 'lockstep_max_unanswered' must be an integer >= 1, "
                                 f'got {self.max_unanswered!r}')
        self.match_timeout = g('lockstep_match_timeout')
        if (isinstance(self.match_timeout, bool)
                or not isinstance(self.match_timeout, (int, float))
                or not self.match_timeout > 0):
            raise ParameterError(f"parameter 'lockstep_match_timeout' must be > 0 [s], "
                                 f'got {self.match_timeout!r}')
        self.match_timeout = float(self.match_timeout)
        self.failure: str | None = None     # why the replay ended early (exit 1)
        self._unanswered_in_a_row = 0
        if self.lockstep and self.loop:
            raise ParameterError("parameter 'loop' cannot be used with 'lockstep' (a second pass "
                                 'repeats stamps the downstream has already processed)')
        bag = g('bag')
        if not bag:
            raise ParameterError("parameter 'bag' is required: the bag folder or .mcap file")
        try:
            self.reader = BagReader(bag)
        except (FileNotFoundError, NotMcapError) as exc:
            raise ParameterError(f"parameter 'bag': {exc}") from None
        self.bag = Path(bag)
        try:
            requested = list(g('topics') or [])
        except rclpy.exceptions.ParameterUninitializedException:
            requested = []
        channels = self.reader.channels()
        missing = [t for t in requested if t not in channels]
        if missing:
            raise ParameterError(f"parameter 'topics': {missing} not in bag '{bag}' "
                                 f'(it has {sorted(channels)})')
        if self.lockstep and not requested:
            raise ParameterError("parameter 'topics' is required with 'lockstep': the state "
                                 "topics to play (e.g. ['/joint_states', '/odom'])")
        selected = requested or sorted(channels)
        if self.publish_clock and not requested:
            selected = [t for t in selected if t != '/clock']
        self.publishers_by_topic = {}
        for topic in selected:
            channel = channels[topic]
            try:
                cls = message_class(channel.type)
            except (UnknownMessageType, ValueError) as exc:
                if self.lockstep:
                    raise ParameterError(f"parameter 'topics': '{topic}' cannot be played in "
                                         f'lockstep: {exc}') from None
                self.get_logger().warning(f"not playing '{topic}': {exc}")
                continue
            if self.lockstep and not has_header(cls):
                raise ParameterError(f"parameter 'topics': '{topic}' ({channel.type}) has no "
                                     'header stamp; lockstep plays stamped topics only')
            self.publishers_by_topic[topic] = self.create_publisher(
                cls, topic, qos_from_dicts(channel.offered_qos_profiles(), depth=1000))
        self.answer_sub = None
        self.answer_topic = str(g('lockstep_topic'))
        self._answer_ns: int | None = None
        self._answer_cond = threading.Condition()
        self.lockstep_counts = dict.fromkeys(
            ('states', 'answered', 'unanswered', 'incomplete', 'repeats'), 0)
        if self.lockstep:
            self._make_answer_subscription(str(g('lockstep_type')))
        self.clock_pub = None
        if self.publish_clock:
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            from rosgraph_msgs.msg import Clock
            self._clock_type = Clock
            self.clock_pub = self.create_publisher(
                Clock, '/clock', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.counts = {t: 0 for t in self.publishers_by_topic}
        self.clock_count = 0
        self.done = threading.Event()
        self.stop = threading.Event()
        self.add_on_set_parameters_callback(self._on_set)
        clock = ''
        if self.publish_clock:
            clock = ', /clock = state stamps' if self.lockstep else ', /clock from log times'
        how = (f'in lockstep with {self.answer_topic}' if self.lockstep
               else f'at rate {self.rate}')
        self.get_logger().info(
            f"playing '{bag}' {how}"
            f"{', looping' if self.loop else ''}, from +{self.start_offset} s: "
            f'{len(self.publishers_by_topic)} topics{clock}')

    def _make_answer_subscription(self, type_name: str) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        if not self.answer_topic:
            raise ParameterError("parameter 'lockstep_topic' must name the answer topic")
        if self.answer_topic in self.publishers_by_topic:
            raise ParameterError(f"parameter 'lockstep_topic': '{self.answer_topic}' is also "
                                 'played; the answer must come from downstream')
        try:
            cls = message_class(type_name)
        except (UnknownMessageType, ValueError) as exc:
            raise ParameterError(f"parameter 'lockstep_type': {exc}") from None
        if not has_header(cls):
            raise ParameterError(f"parameter 'lockstep_type': '{type_name}' has no header "
                                 'stamp to match the answers with')
        self.answer_sub = self.create_subscription(
            cls, self.answer_topic, self._on_answer,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE), raw=True)

    def _on_answer(self, data: bytes) -> None:
        try:
            stamp = header_stamp_ns(data)
        except (ValueError, struct.error):
            return
        with self._answer_cond:
            if self._answer_ns is None or stamp > self._answer_ns:
                self._answer_ns = stamp
            self._answer_cond.notify_all()

    def _on_set(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'use_sim_time':
                continue
            return SetParametersResult(successful=False,
                                       reason=f"parameter '{p.name}' is read at start only")
        return SetParametersResult(successful=True)

    def _wait_for_subscribers(self) -> None:
        if self.wait_subscribers <= 0:
            return
        pubs = list(self.publishers_by_topic.values())
        if self.clock_pub is not None:
            pubs.append(self.clock_pub)
        deadline = time.monotonic() + 10.0
        while not self.stop.is_set() and time.monotonic() < deadline:
            total = sum(p.get_subscription_count() for p in pubs)
            if total >= self.wait_subscribers:
                return
            time.sleep(0.02)
        self.get_logger().warning(f'only {total} of {self.wait_subscribers} subscriptions '
                                  f'matched after 10 s; playing anyway')

    def _wait_for_downstream(self) -> None:
        """lockstep: until every state publisher has a subscription and the answer topic a
        publisher (max ``lockstep_match_timeout``); no answer publisher then: LockstepAbort."""
        deadline = time.monotonic() + self.match_timeout
        while not self.stop.is_set():
            unmatched = [t for t, p in self.publishers_by_topic.items()
                         if p.get_subscription_count() == 0]
            no_answer = self.answer_sub.get_publisher_count() == 0
            if no_answer:
                unmatched.append(f'{self.answer_topic} (no publisher)')
            if not unmatched:
                return
            if time.monotonic() > deadline:
                if no_answer:
                    raise LockstepAbort(
                        f'no node publishes {self.answer_topic} after {self.match_timeout} s '
                        f'(lockstep_match_timeout): nothing would answer the states; start '
                        f'the node to replay into (e.g. zmp_observer) first, or set '
                        f'lockstep_topic')
                self.get_logger().warning(f'lockstep: {unmatched} not matched after '
                                          f'{self.match_timeout} s; playing anyway')
                return
            time.sleep(0.02)

    def play_lockstep(self) -> None:
        """Play state after state, each when the previous one's answer has arrived."""
        start_ns = self.reader.start_time_ns
        if start_ns is None:
            return
        first_ns = start_ns + int(round(self.start_offset * 1e9))
        self._wait_for_downstream()
        topics = list(self.publishers_by_topic)
        counts = self.lockstep_counts
        pending: dict[int, dict[str, bytes]] = {}
        last_played = None
        for m in self.reader.raw_records(topics):
            if self.stop.is_set():
                return
            if m.log_time < first_ns:
                continue
            try:
                stamp = header_stamp_ns(m.data)
            except (ValueError, struct.error):
                counts['repeats'] += 1   # unreadable: never a state
                continue
            if last_played is not None and stamp <= last_played:
                counts['repeats'] += 1
                continue
            state = pending.setdefault(stamp, {})
            if m.topic in state:
                counts['repeats'] += 1
                continue
            state[m.topic] = m.data
            while pending:
                oldest = min(pending)
                if len(pending[oldest]) < len(topics) and len(pending) <= LOCKSTEP_WINDOW:
                    break
                if not self._play_state(oldest, pending.pop(oldest), topics):
                    return
                last_played = oldest
        for stamp in sorted(pending):
            if not self._play_state(stamp, pending[stamp], topics):
                return

    def _play_state(self, stamp: int, state: dict[str, bytes], topics: list[str]) -> bool:
        """Publish one state (and /clock = its stamp), wait for its answer; False: stopped."""
        counts = self.lockstep_counts
        counts['states'] += 1

        def publish():
            if self.clock_pub is not None:
                self.clock_pub.publish(self._clock_type(clock=ns_to_stamp(stamp)))
                self.clock_count += 1
            for topic in topics:
                if topic in state:
                    self.publishers_by_topic[topic].publish(state[topic])
                    self.counts[topic] += 1

        publish()
        if len(state) < len(topics):
            counts['incomplete'] += 1
            self.get_logger().warning(
                f'lockstep: the state stamped {stamp} ns lacks '
                f'{[t for t in topics if t not in state]}; published without waiting',
                throttle_duration_sec=2.0)
            return not self.stop.is_set()
        deadline = time.monotonic() + self.lockstep_timeout
        republish = time.monotonic() + LOCKSTEP_REPUBLISH
        with self._answer_cond:
            while not (self._answer_ns is not None and self._answer_ns >= stamp):
                if self.stop.is_set():
                    return False
                now = time.monotonic()
                if now >= deadline:
                    counts['unanswered'] += 1
                    self._unanswered_in_a_row += 1
                    if self._unanswered_in_a_row >= self.max_unanswered:
                        raise LockstepAbort(
                            f'{self._unanswered_in_a_row} states in a row without an answer on '
                            f'{self.answer_topic} ({self.lockstep_timeout} s each, the last '
                            f'stamped {stamp} ns; lockstep_max_unanswered '
                            f'{self.max_unanswered}): the downstream does not answer')
                    self.get_logger().warning(
                        f'lockstep: no {self.answer_topic} stamped {stamp} ns within '
                        f'{self.lockstep_timeout} s; going on', throttle_duration_sec=2.0)
                    return True
                if now >= republish:   # the downstream may have missed it (a late match)
                    publish()
                    republish = now + LOCKSTEP_REPUBLISH
                self._answer_cond.wait(min(0.1, deadline - now, max(republish - now, 0.0)))
        counts['answered'] += 1
        self._unanswered_in_a_row = 0
        return True

    def play_once(self) -> None:
        start_ns = self.reader.start_time_ns
        if start_ns is None:
            return
        first_ns = start_ns + int(round(self.start_offset * 1e9))
        wall_start = time.monotonic()
        last_clock = None
        topics = list(self.publishers_by_topic)
        for m in self.reader.raw_records(topics):
            if self.stop.is_set():
                return
            if m.log_time < first_ns:
                continue
            due = wall_start + schedule(m.log_time, first_ns, self.rate)
            while True:
                wait = due - time.monotonic()
                if wait <= 0 or self.stop.wait(min(wait, 0.1)):
                    break
            if self.stop.is_set():
                return
            if self.clock_pub is not None and (last_clock is None or m.log_time > last_clock):
                self.clock_pub.publish(self._clock_type(clock=ns_to_stamp(m.log_time)))
                self.clock_count += 1
                last_clock = m.log_time
            self.publishers_by_topic[m.topic].publish(m.data)
            self.counts[m.topic] += 1

    def run(self) -> None:
        """The playback thread: delay, wait for subscribers, play (again), linger, done."""
        try:
            if self.stop.wait(self.delay):
                return
            self._wait_for_subscribers()
            if self.lockstep:
                try:
                    self.play_lockstep()
                except LockstepAbort as exc:
                    self.failure = f'lockstep: giving up: {exc}'
                    self.get_logger().error(self.failure)
            while not self.lockstep and not self.stop.is_set():
                self.play_once()
                if not self.loop:
                    break
            for warning in self.reader.warnings:
                self.get_logger().warning(f'bag: {warning}')
            self.get_logger().info(f'published {sum(self.counts.values())} messages, '
                                   f'{self.clock_count} /clock')
            if self.lockstep:
                c = self.lockstep_counts
                self.get_logger().info(
                    f"lockstep: {c['states']} states, {c['answered']} answered, "
                    f"{c['unanswered']} unanswered, {c['incomplete']} incomplete, "
                    f"{c['repeats']} repeats skipped")
                if self.failure is None and c['unanswered']:
                    self.failure = (f"lockstep: {c['unanswered']} of {c['states']} states "
                                    f'unanswered: the replay is not the run')
            self.stop.wait(self.linger)
        finally:
            self.done.set()


def main(args=None) -> int:
    rclpy.init(args=args)  # rclpy's handlers: SIGINT and SIGTERM both end the spin
    try:
        player = Player()
    except (ParameterError, rclpy.exceptions.ParameterException, TypeError) as exc:
        print(f'[player] error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(player)
    thread = threading.Thread(target=player.run, name='playback', daemon=True)
    thread.start()
    try:
        while not player.done.is_set():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        player.stop.set()
        thread.join(timeout=2.0)
        executor.shutdown(timeout_sec=0.5)
        player.destroy_node()
        rclpy.try_shutdown()
    if player.failure is not None:
        print(f'[player] error: {player.failure}', file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
