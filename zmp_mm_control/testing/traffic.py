"""A node that publishes plant-like traffic with known counts: for recorder tests and benchmarks.

    python -m zmp_mm_control.testing.traffic --ros-args -p count:=1000 -p rate:=1000.0

Each tick k publishes ``/clock`` = k * dt (if ``clock``), then one message on each of the
``topics`` parameter's topics (``/joint_states`` JointState of the 9 joints, ``/odom``
Odometry, ``/ground_truth/ee_pose`` PoseStamped, point topics PointStamped ...), all stamped
k * dt, RELIABLE, VOLATILE, depth ``depth``; once, first, the latched ``/robot_description``
(RELIABLE, TRANSIENT_LOCAL, depth 1). ``rate`` [Hz] 0 publishes as fast as it can.

It waits until every publisher has ``wait_subscribers`` subscriptions, publishes ``count``
ticks, and prints one line ``TRAFFIC_DONE {json counts}``; with ``linger`` [s] it stays up that
long afterwards (so that a reliable subscriber gets the last samples) and exits 0.
"""
from __future__ import annotations

import json
import sys
import time

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

JOINTS = [f'arm_joint_{i}' for i in range(1, 8)] + ['left_wheel_joint', 'right_wheel_joint']
DEFAULT_TOPICS = ['/joint_states', '/odom', '/ground_truth/ee_pose', '/ground_truth/cop',
                  '/zmp', '/zmp/classic', '/com', '/joint_commands']


def _message_for(topic: str):
    """(type, factory(stamp_msg, k)) for a topic of the default set."""
    from geometry_msgs.msg import PointStamped, PoseStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    if topic in ('/joint_states', '/joint_commands'):
        def make(stamp, k):
            m = JointState(name=JOINTS, position=[0.001 * k] * 9, velocity=[0.1] * 9,
                           effort=[float(k % 7)] * 9)
            m.header.stamp = stamp
            return m
        return JointState, make
    if topic == '/odom':
        def make(stamp, k):
            m = Odometry()
            m.header.stamp, m.header.frame_id, m.child_frame_id = stamp, 'odom', 'base_link'
            m.pose.pose.position.x = 0.001 * k
            m.pose.pose.orientation.w = 1.0
            return m
        return Odometry, make
    if 'pose' in topic:
        def make(stamp, k):
            m = PoseStamped()
            m.header.stamp, m.header.frame_id = stamp, 'odom'
            m.pose.position.x, m.pose.orientation.w = 0.5 + 1e-4 * k, 1.0
            return m
        return PoseStamped, make

    def make(stamp, k):
        m = PointStamped()
        m.header.stamp, m.header.frame_id = stamp, 'base_link'
        m.point.x = 1e-4 * k
        return m
    return PointStamped, make


class Traffic(Node):
    def __init__(self):
        super().__init__('traffic')
        desc = lambda text: ParameterDescriptor(description=text)  # noqa: E731
        self.declare_parameter('count', 1000, desc('ticks to publish'))
        self.declare_parameter('rate', 1000.0, desc('[Hz] ticks per second; 0: as fast as it can'))
        self.declare_parameter('dt', 0.001, desc('[s] sim time per tick (stamps, /clock)'))
        self.declare_parameter('topics', DEFAULT_TOPICS, desc('topics published every tick'))
        self.declare_parameter('clock', True, desc('publish /clock every tick'))
        self.declare_parameter('latched', True, desc('publish a latched /robot_description'))
        self.declare_parameter('depth', 1000, desc('publisher queue depth [messages] (1000: '
                                                          'as the plant, STATE_QOS)'))
        self.declare_parameter('wait_subscribers', 1, desc('subscriptions each publisher waits '
                                                           'for before publishing'))
        self.declare_parameter('wait_timeout', 30.0, desc('[s] give up waiting after this'))
        self.declare_parameter('linger', 2.0, desc('[s] stay up after the last tick'))
        g = lambda name: self.get_parameter(name).value  # noqa: E731
        self.count, self.rate, self.dt = int(g('count')), float(g('rate')), float(g('dt'))
        self.linger, self.wait_timeout = float(g('linger')), float(g('wait_timeout'))
        self.wait_subscribers = int(g('wait_subscribers'))
        if self.count < 0 or self.rate < 0 or self.dt <= 0:
            raise ValueError("parameters 'count', 'rate' must be >= 0 and 'dt' > 0")
        qos = QoSProfile(depth=int(g('depth')), reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.pubs = []
        for topic in g('topics'):
            msg_type, make = _message_for(topic)
            self.pubs.append((topic, self.create_publisher(msg_type, topic, qos), make))
        self.clock_pub = None
        if g('clock'):
            from rosgraph_msgs.msg import Clock
            self.clock_type = Clock
            self.clock_pub = self.create_publisher(Clock, '/clock', qos)
        self.latched_pub = None
        if g('latched'):
            from std_msgs.msg import String
            self.latched_pub = self.create_publisher(
                String, '/robot_description',
                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL))
            self.latched_pub.publish(String(data='<robot name="traffic"/>'))
        self.counts = {topic: 0 for topic, _, _ in self.pubs}
        if self.clock_pub is not None:
            self.counts['/clock'] = 0
        if self.latched_pub is not None:
            self.counts['/robot_description'] = 1

    def all_publishers(self):
        pubs = [p for _, p, _ in self.pubs]
        if self.clock_pub is not None:
            pubs.append(self.clock_pub)
        return pubs

    def wait_for_subscribers(self) -> bool:
        deadline = time.monotonic() + self.wait_timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= self.wait_subscribers
                   for p in self.all_publishers()):
                return True
            time.sleep(0.02)
        return False

    def run(self) -> dict:
        from builtin_interfaces.msg import Time
        period = 1.0 / self.rate if self.rate > 0 else 0.0
        start = time.monotonic()
        for k in range(1, self.count + 1):
            t_ns = int(round(k * self.dt * 1e9))
            stamp = Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
            if self.clock_pub is not None:
                self.clock_pub.publish(self.clock_type(clock=stamp))
                self.counts['/clock'] += 1
            for topic, pub, make in self.pubs:
                pub.publish(make(stamp, k))
                self.counts[topic] += 1
            if period:
                delay = start + k * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
        self.elapsed = time.monotonic() - start
        return dict(self.counts)


def main(args=None) -> int:
    rclpy.init(args=args)
    try:
        node = Traffic()
    except (ValueError, rclpy.exceptions.ParameterException) as exc:
        print(f'[traffic] error: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        if not node.wait_for_subscribers():
            print('[traffic] error: no subscriber came', file=sys.stderr, flush=True)
            return 1
        counts = node.run()
        print('TRAFFIC_DONE ' + json.dumps({'counts': counts, 'elapsed': node.elapsed}),
              flush=True)
        time.sleep(node.linger)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
