"""Each node's status also on ``/diagnostics``, the convention diagnostic_aggregator and
rqt_robot_monitor read: a DiagnosticArray whose statuses are named ``<node name>: <what>``,
with a hardware_id and a level (OK / WARN / ERROR / STALE) that means what the node says.

A node keeps publishing its own status topic and hands each array to ``Diagnostics.publish``.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy

DIAGNOSTICS_TOPIC = '/diagnostics'
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)


class Diagnostics:
    """Mirrors a node's DiagnosticArray on /diagnostics.

    At most one array per `period` of wall time, except that a change of level goes out at
    once; the last array is repeated every `period` so that an aggregator does not mark a
    node whose status changes rarely (the trajectory generator) as stale.
    """

    def __init__(self, node: Node, what: str, hardware_id: str, period: float = 1.0):
        self.prefix = f'{node.get_name()}: '
        self.name = self.prefix + what
        self.hardware_id = hardware_id
        self.period = period
        self.published = 0
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._last: DiagnosticArray | None = None
        self._last_wall = -float('inf')
        self._levels: tuple = ()
        node.create_timer(period, self._repeat, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def convert(self, array: DiagnosticArray) -> DiagnosticArray:
        """`array` with its statuses named and given a hardware_id (the node's own array is
        left as it is: some nodes reuse theirs)."""
        out = DiagnosticArray(header=array.header)
        for i, st in enumerate(array.status):
            name = st.name if st.name.startswith(self.prefix) else \
                self.name if len(array.status) == 1 else f'{self.name} {i}'
            out.status.append(DiagnosticStatus(
                level=st.level, name=name, message=st.message,
                hardware_id=st.hardware_id or self.hardware_id, values=list(st.values)))
        return out

    def publish(self, array: DiagnosticArray) -> None:
        """Hand over the node's status array (published if due, else kept for the repeat)."""
        levels = tuple(st.level for st in array.status)
        now = time.monotonic()
        due = now - self._last_wall >= self.period or levels != self._levels
        self._last = self.convert(array)
        if due:
            self._send(now)
        self._levels = levels

    def _repeat(self) -> None:
        now = time.monotonic()
        if self._last is not None and now - self._last_wall >= 0.5 * self.period:
            self._send(now)

    def _send(self, now: float) -> None:
        self._pub.publish(self._last)
        self._last_wall = now
        self.published += 1
