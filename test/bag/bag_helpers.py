"""Helpers of the bag tests: exact CDR bytes, waiting for processes, reading their output."""
from __future__ import annotations

import json
import time

from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore

JAZZY = get_typestore(Stores.ROS2_JAZZY)


def exact_cdr(msg, type_name: str) -> bytes:
    """CDR of an rclpy message, cut to its true length.

    ``rclpy.serialization.serialize_message`` (rmw_fastrtps, these wheels) returns a buffer
    with up to 8 trailing uninitialised bytes; what goes over the wire (and what the recorder
    stores) has none. rosbags refuses such trailing bytes, so the tests cut them.
    """
    raw = serialize_message(msg)
    msgdef = JAZZY.get_msgdef(type_name)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    _, pos = func(raw[4:], 0, msgdef.cls, JAZZY)
    return bytes(raw[:4 + pos])


def wait_exit(node, timeout: float) -> int | None:
    """Wait (up to `timeout` [s]) for a NodeProcess to exit; its code, or None if alive."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        code = node.popen.poll()
        if code is not None:
            return code
        time.sleep(0.05)
    return None


def wait_traffic_done(node, timeout: float) -> dict:
    """Wait until the traffic node printed its counts (it lingers after that); the counts.

    The traffic node stays up (``linger``) so that reliable DDS can repair what a burst lost on
    the way (Fast DDS repairs on its heartbeat, every few seconds): the test stops it once the
    recorder has everything.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if 'TRAFFIC_DONE ' in node.log_text():
            return traffic_counts(node)
        if node.popen.poll() is not None:
            break
        time.sleep(0.05)
    return traffic_counts(node)


def traffic_counts(node) -> dict:
    """The counts the traffic node printed (``TRAFFIC_DONE {json}``)."""
    for line in node.log_text().splitlines():
        if line.startswith('TRAFFIC_DONE '):
            return json.loads(line[len('TRAFFIC_DONE '):])['counts']
    raise AssertionError(f'traffic printed no counts:\n{node.log_text()}')


def status_counts(msg) -> dict:
    """Per-topic counts of a /recorder/status DiagnosticArray."""
    values = {kv.key: kv.value for kv in msg.status[0].values}
    return {k[len('count '):]: int(v) for k, v in values.items() if k.startswith('count ')}


def stamp_ns(stamp) -> int:
    return stamp.sec * 10**9 + stamp.nanosec
