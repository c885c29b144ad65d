"""Removing rclpy's default QoS event handlers from a node, and putting them back.

Written against rclpy 7.1.6 (``RCLPY_VERSION``, pinned by test/ros/test_rclpy_private.py): it
relies on ``Node.waitables`` holding each endpoint's ``EventHandler`` objects and on
``destroy_node()`` removing them one by one.
"""
from __future__ import annotations

from rclpy.event_handler import EventHandler
from rclpy.node import Node

RCLPY_VERSION = '7.1.6'


def drop_qos_event_handlers(node: Node) -> int:
    """Remove the default QoS event handlers rclpy gives every publisher and subscription
    (incompatible QoS / type warnings): the SingleThreadedExecutor rebuilds its wait set from
    every waitable on every wait, two per endpoint, the largest single cost of the
    lockstep loop (docs/speed.md). Returns how many were removed. Only EventHandlers are
    touched; other waitables stay. The composed process and ``run_node`` (one node a process)
    call it unless ZMP_QOS_EVENTS=1 (keep rclpy's incompatible-QoS warnings, e.g. to debug a
    QoS mismatch)."""
    removed = [w for w in node.waitables if isinstance(w, EventHandler)]
    for waitable in removed:
        node.remove_waitable(waitable)    # its endpoint still owns and destroys it
    node._zmp_dropped_event_handlers = removed
    return len(removed)


def restore_qos_event_handlers(node: Node) -> None:
    """Put back what drop_qos_event_handlers took (before ``destroy_node()``, which removes
    every endpoint's handlers from the node's waitables and fails on a missing one)."""
    for waitable in getattr(node, '_zmp_dropped_event_handlers', ()):
        node.add_waitable(waitable)
    node._zmp_dropped_event_handlers = []
