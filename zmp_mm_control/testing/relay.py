"""A test relay for /joint_commands: forwards with a delay and/or drops a fraction.

    python -m zmp_mm_control.testing.relay --ros-args -p delay:=0.05 -p drop:=0.1 -p seed:=1

Start the controller with ``-r joint_commands:=joint_commands_raw``: the relay subscribes
``input`` (``/joint_commands_raw``) and publishes ``output`` (``/joint_commands``), both with the
state QoS. ``delay`` [s of SIM time, from /clock] holds each message until the clock has passed
its arrival time + delay (realtime: the plant's clock runs on); ``wall_delay`` [s wall] holds
it that long on the wall clock instead (lockstep: the sim clock waits for the command, so a
sim-time delay would never end); both 0: forward at once; ``drop`` in [0, 1) drops that fraction
of the messages, chosen by a seeded random generator (reproducible). Counts go to the log every
second and at exit (``RELAY_DONE forwarded=N dropped=M``). A test helper, not part of the graph.
"""
from __future__ import annotations

import random
import time
from collections import deque

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from ..ros.common import (
    CLOCK_QOS,
    STATE_QOS,
    ParameterSpec,
    declare_parameters,
    non_negative,
    run_node,
    stamp_to_ns,
)


def _fraction(v):
    return None if isinstance(v, float) and 0.0 <= v < 1.0 else 'must be a number in [0, 1)'


class CommandRelay(Node):
    def __init__(self, **kwargs):
        super().__init__('command_relay', **kwargs)
        v = declare_parameters(self, [
            ParameterSpec('input', 'joint_commands_raw', 'topic read [-]', None, True),
            ParameterSpec('output', 'joint_commands', 'topic written [-]', None, True),
            ParameterSpec('delay', 0.0, '[s sim time] hold each message this long',
                          non_negative, True),
            ParameterSpec('wall_delay', 0.0, '[s wall] hold each message this long',
                          non_negative, True),
            ParameterSpec('drop', 0.0, '[-] fraction of messages dropped', _fraction, True),
            ParameterSpec('seed', 1, '[-] random seed of the drops', None, True),
        ])
        self.delay_ns = int(round(v['delay'] * 1e9))
        self.wall_delay = float(v['wall_delay'])
        self.wall_queue: deque = deque()
        self.drop = float(v['drop'])
        self.rng = random.Random(int(v['seed']))
        self.now_ns = None
        self.queue: deque = deque()
        self.forwarded = self.dropped = 0
        self.pub = self.create_publisher(JointState, v['output'], STATE_QOS)
        self.create_subscription(JointState, v['input'], self._on_msg, STATE_QOS)
        self.create_subscription(ClockMsg, 'clock', self._on_clock, CLOCK_QOS)
        wall = Clock(clock_type=ClockType.STEADY_TIME)   # not sim time: lockstep waits on us
        self.create_timer(1.0, self._report, clock=wall)
        if self.wall_delay > 0:
            self.create_timer(0.001, self._release_wall, clock=wall)

    def _on_msg(self, msg: JointState) -> None:
        if self.drop and self.rng.random() < self.drop:
            self.dropped += 1
            return
        if self.wall_delay > 0:
            self.wall_queue.append((time.monotonic() + self.wall_delay, msg))
            return
        if self.delay_ns == 0:
            self.forwarded += 1
            self.pub.publish(msg)
            return
        self.queue.append(((self.now_ns or 0) + self.delay_ns, msg))
        self._release()

    def _on_clock(self, msg: ClockMsg) -> None:
        self.now_ns = stamp_to_ns(msg.clock)
        self._release()

    def _release(self) -> None:
        while self.queue and self.now_ns is not None and self.queue[0][0] <= self.now_ns:
            self.forwarded += 1
            self.pub.publish(self.queue.popleft()[1])

    def _release_wall(self) -> None:
        now = time.monotonic()
        while self.wall_queue and self.wall_queue[0][0] <= now:
            self.forwarded += 1
            self.pub.publish(self.wall_queue.popleft()[1])

    def _report(self) -> None:
        self.get_logger().info(f'forwarded {self.forwarded}, dropped {self.dropped}, '
                               f'held {len(self.queue)}')

    def close(self) -> None:
        print(f'RELAY_DONE forwarded={self.forwarded} dropped={self.dropped}', flush=True)


def main(args=None) -> int:
    return run_node(CommandRelay, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
