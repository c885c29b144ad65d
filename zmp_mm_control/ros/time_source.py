"""One /clock subscription for all the sim-time nodes of a process (the composed process).

Written against rclpy 7.1.6 (test/ros/test_rclpy_private.py): it uses ``Node._time_source`` and
``TimeSource._clock_sub``, which rclpy does not expose.
"""
from __future__ import annotations


def share_time_source(built: list) -> int:
    """One /clock subscription for every sim-time node of the process instead of one each.

    rclpy gives every node with ``use_sim_time`` its own TimeSource and /clock subscription;
    in one process they would all take and convert every /clock message. The first sim-time
    node's TimeSource keeps its subscription and drives the other nodes' clocks too (the same
    messages, so the same times); the others' subscriptions are destroyed. Returns how many.
    """
    shared = None
    removed = 0
    for node in built:
        source = getattr(node, '_time_source', None)
        if source is None or not source.ros_time_is_active or source._clock_sub is None:
            continue
        if shared is None:
            shared = source
            continue
        node.destroy_subscription(source._clock_sub)
        source._clock_sub = None
        shared.attach_clock(node.get_clock())
        removed += 1
    return removed
