"""Helpers for tests that talk to real node processes over DDS (used by test/conftest.py)."""
from __future__ import annotations

import time
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy


class RosProbe:
    """An rclpy node of the test process, in its own context on the test's domain.

    ``probe.subscribe('/joint_states', JointState)`` keeps every message received in
    ``probe.messages['/joint_states']``; ``probe.spin_until(pred, timeout)`` spins until
    ``pred()`` is true and says whether it became true.
    """

    def __init__(self, domain_id: int, name: str = 'test_probe'):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node: Node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list] = {}

    def subscribe(self, topic: str, msg_type, depth: int = 1000, latched: bool = False,
                  reliable: bool = True):
        self.messages.setdefault(topic, [])
        qos = QoSProfile(
            depth=depth,
            reliability=(QoSReliabilityPolicy.RELIABLE if reliable
                         else QoSReliabilityPolicy.BEST_EFFORT),
            durability=(QoSDurabilityPolicy.TRANSIENT_LOCAL if latched
                        else QoSDurabilityPolicy.VOLATILE))
        return self.node.create_subscription(
            msg_type, topic, lambda msg, t=topic: self.messages[t].append(msg), qos)

    def publisher(self, topic: str, msg_type, depth: int = 10, latched: bool = False):
        qos = QoSProfile(depth=depth, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=(QoSDurabilityPolicy.TRANSIENT_LOCAL if latched
                                     else QoSDurabilityPolicy.VOLATILE))
        return self.node.create_publisher(msg_type, topic, qos)

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def wait_matched(self, pub, readers: int = 1, timeout: float = 60.0,
                     settle: float = 1.0) -> bool:
        """Spin until `pub` has matched `readers` subscriptions, then `settle` s more: a
        volatile sample reaches a reader only once the reader has matched the writer too, and
        that side of discovery can come later on a loaded machine."""
        if not self.spin_until(lambda: pub.get_subscription_count() >= readers, timeout):
            return False
        self.spin_for(settle)
        return True

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
