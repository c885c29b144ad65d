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

Each topic is published with the QoS its recorded publishers offered (reliability and
durability from the bag's ``offered_qos_profiles``; keep_last 1000, or 1 when latched).
Messages go out as recorded bytes (raw publishers): nothing is deserialized.
Message ``i`` is published at wall time ``start + (t_i - t_first) / rate``
(:func:`schedule`); a late message goes out at once, so the order is always the bag's.
"""
from __future__ import annotations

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


class ParameterError(ValueError):
    """A parameter value the player refuses; the message names the parameter."""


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
        selected = requested or sorted(channels)
        if self.publish_clock and not requested:
            selected = [t for t in selected if t != '/clock']
        self.publishers_by_topic = {}
        for topic in selected:
            channel = channels[topic]
            try:
                cls = message_class(channel.type)
            except (UnknownMessageType, ValueError) as exc:
                self.get_logger().warning(f"not playing '{topic}': {exc}")
                continue
            self.publishers_by_topic[topic] = self.create_publisher(
                cls, topic, qos_from_dicts(channel.offered_qos_profiles(), depth=1000))
        self.clock_pub = None
        if self.publish_clock:
            from rosgraph_msgs.msg import Clock
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            self._clock_type = Clock
            self.clock_pub = self.create_publisher(
                Clock, '/clock', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.counts = {t: 0 for t in self.publishers_by_topic}
        self.clock_count = 0
        self.done = threading.Event()
        self.stop = threading.Event()
        self.add_on_set_parameters_callback(self._on_set)
        self.get_logger().info(
            f"playing '{bag}' at rate {self.rate}"
            f"{', looping' if self.loop else ''}, from +{self.start_offset} s: "
            f'{len(self.publishers_by_topic)} topics'
            f"{', /clock from log times' if self.publish_clock else ''}")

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
                self.clock_pub.publish(self._clock_type(clock=_time_msg(m.log_time)))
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
            while not self.stop.is_set():
                self.play_once()
                if not self.loop:
                    break
            for warning in self.reader.warnings:
                self.get_logger().warning(f'bag: {warning}')
            self.get_logger().info(f'published {sum(self.counts.values())} messages, '
                                   f'{self.clock_count} /clock')
            self.stop.wait(self.linger)
        finally:
            self.done.set()


def _time_msg(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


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
    return 0


if __name__ == '__main__':
    sys.exit(main())
