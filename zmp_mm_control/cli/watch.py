"""A probe node for scripts/demo and scripts/start: sim time, real-time factor, the plant's and
the trajectory generator's statuses, read in the script's own process."""
from __future__ import annotations

import time


class GraphWatcher:
    """A probe node in this process: newest /plant/status and /trajectory_status; with
    `streams`, also every /clock, the first and newest /ground_truth/ee_pose and how many
    /reference (1 kHz each: without them the sim time and real-time factor come from the
    plant's status, 10 Hz, and the plant publishes no ground truth for this node)."""

    def __init__(self, domain_id: int, name: str = 'demo_watcher', streams: bool = True):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from zmp_mm_control.ros.common import CLOCK_QOS, STATE_QOS
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id, args=[])
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_ns = None
        self.first = self.last = None     # (sim ns, wall s) of the first / newest tick
        self.status: dict | None = None
        self.ee_first = self.ee_last = None
        self.streams = streams
        self.node.create_subscription(DiagnosticArray, 'plant/status', self._on_status, 10)
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        from zmp_mm_control.ros.common import LATCHED_QOS
        self.trajectory: dict | None = None
        self.references = 0
        self.node.create_subscription(DiagnosticArray, 'trajectory_status',
                                      self._on_trajectory, LATCHED_QOS)
        if streams:
            self.node.create_subscription(Clock, 'clock', self._on_clock, CLOCK_QOS)
            self.node.create_subscription(PoseStamped, 'ground_truth/ee_pose', self._on_ee,
                                          STATE_QOS)
            self.node.create_subscription(MultiDOFJointTrajectory, 'reference',
                                          self._on_reference, STATE_QOS)

    def _on_clock(self, msg) -> None:
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if self.sim_ns is None or ns > self.sim_ns:
            now = time.monotonic()
            if self.first is None:
                self.first = (ns, now)
            self.last = (ns, now)
        self.sim_ns = ns

    def real_time_factor(self) -> float:
        """Sim time / wall time between the first and the newest /clock seen [-] (without
        `streams`: the plant's own figure over its last status period)."""
        if not self.streams:
            return float((self.status or {}).get('real_time_factor') or 'nan')
        if self.first is None or self.last[1] <= self.first[1]:
            return float('nan')
        return (self.last[0] - self.first[0]) * 1e-9 / (self.last[1] - self.first[1])

    def _on_status(self, msg) -> None:
        if msg.status:
            self.status = {kv.key: kv.value for kv in msg.status[0].values}
            if not self.streams and self.status.get('sim_time'):
                self.sim_ns = int(round(float(self.status['sim_time']) * 1e9))

    def _on_trajectory(self, msg) -> None:
        if msg.status:
            self.trajectory = {kv.key: kv.value for kv in msg.status[0].values}

    def _on_reference(self, _msg) -> None:
        self.references += 1

    def _on_ee(self, msg) -> None:
        p = msg.pose.position
        self.ee_last = (p.x, p.y, p.z)
        if self.ee_first is None:
            self.ee_first = self.ee_last

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, deadline - time.monotonic())))

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
