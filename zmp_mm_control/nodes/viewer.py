"""viewer: a live 3D view of the running graph for the Foxglove app (foxglove-sdk WebSocket server).

    scripts/start --view          # or scripts/demo --view; then in Foxglove: Open connection ->
                                  # Foxglove WebSocket -> ws://localhost:8765

Draws the robot (each link's URDF shape placed by the nominal model's forward kinematics of
``/joint_states``, the base by ``/odom``: frames ``odom`` -> ``base_link`` per REP 105), the ZMP
estimate ``/zmp``, the true centre of pressure ``/ground_truth/cop``, the COM ``/com``, the
support polygon ``/support_polygon`` and the planned path ``/planned_path``; what each Foxglove
topic holds is in ``view/foxglove_scene.py`` and docs/view.md.

It never slows the loop: the subscriptions are best-effort, depth 1 (the writers never wait for
this reader, and DDS keeps only the newest sample), and they belong to a node that is never
spun, so no Python runs per message: a ``rate`` Hz wall-clock timer takes the newest sample of
each topic and renders from those. Nothing is built for a Foxglove topic no client subscribes to.

Parameters: ``host`` (default 127.0.0.1: this machine only), ``port`` (8765; 0 = any free port,
the log says which), ``rate`` [Hz] (30), ``urdf`` (default: the package's robot),
``cpu_policy`` (``idle``: SCHED_IDLE, the loop's processes preempt it at once; docs/view.md).
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import foxglove
import numpy as np
import pinocchio as pin
import rclpy
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from geometry_msgs.msg import PointStamped, PolygonStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import JointState

from ..core.model import ARM_JOINTS, WHEEL_JOINTS
from ..paths import urdf_path
from ..ros.common import (
    LATCHED_QOS,
    ParameterError,
    ParameterSpec,
    declare_parameters,
    one_of,
    run_node,
    stamp_to_ns,
)
from ..view import foxglove_scene as scene
from ..view.robot_shapes import RobotPoser

NODE_NAME = 'viewer'
# Newest sample only, never a reason for a writer to wait or resend.
NEWEST_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.BEST_EFFORT,
                        durability=QoSDurabilityPolicy.VOLATILE,
                        history=QoSHistoryPolicy.KEEP_LAST)
RESEND_PERIOD = 1.0      # [s wall] unchanged content is sent again (clients that joined later)


def _port_check(v) -> str | None:
    ok = isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 65535
    return None if ok else 'must be an integer port in [0, 65535] (0: any free port)'


def _rate_check(v) -> str | None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 200
    return None if ok else 'must be a number in (0, 200] [Hz]'


def yield_cpu() -> None:
    """Put every thread of this process (later ones inherit it) under SCHED_IDLE (Linux): a
    thread of any normal process that wakes takes the CPU from it at once, so the loop's
    processes never wait for the viewer; its share of a busy machine stays a fair one
    (niceness and the session's autogroup are left as they are)."""
    if not hasattr(os, 'SCHED_IDLE'):
        return
    for tid in os.listdir('/proc/self/task'):
        try:
            os.sched_setscheduler(int(tid), os.SCHED_IDLE, os.sched_param(0))
        except (OSError, ValueError):
            pass


def _host_check(v) -> str | None:
    return None if isinstance(v, str) and v.strip() else 'must be a host name or address'


PARAMETERS = [
    ParameterSpec('host', '127.0.0.1', 'address the WebSocket server listens on '
                  '(0.0.0.0: every interface)', _host_check, read_only=True),
    ParameterSpec('port', 8765, 'WebSocket port (0: any free port) [-]', _port_check,
                  read_only=True),
    ParameterSpec('rate', 30.0, 'frames per second of wall time [Hz]', _rate_check,
                  read_only=True),
    ParameterSpec('urdf', '', "robot description file; '' = the package's robot", None,
                  read_only=True),
    ParameterSpec('cpu_policy', 'idle', "'idle': SCHED_IDLE, every other process's thread "
                  "preempts the viewer (it never delays the loop); 'normal': as any process",
                  one_of('idle', 'normal'), read_only=True),
]

# ROS topic -> (message type, QoS)
INPUTS = {
    'joint_states': (JointState, NEWEST_QOS),
    'odom': (Odometry, NEWEST_QOS),
    'zmp': (PointStamped, NEWEST_QOS),
    'ground_truth/cop': (PointStamped, NEWEST_QOS),
    'com': (PointStamped, NEWEST_QOS),
    'support_polygon': (PolygonStamped, LATCHED_QOS),
    'planned_path': (PathMsg, LATCHED_QOS),
}


def take_newest(subscription):
    """The newest message the subscription holds (None if none), without a callback."""
    newest = None
    with subscription.handle:
        while True:
            got = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if got is None:
                return newest
            newest = got[0]


def odom_transform(msg: Odometry) -> np.ndarray:
    """odom_T_base_link (4 x 4) of an Odometry message (its full 3-D pose)."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    q = pin.Quaternion(o.w, o.x, o.y, o.z)
    if q.norm() < 1e-9:
        raise ValueError('/odom: zero quaternion')
    q.normalize()
    T = np.eye(4)
    T[:3, :3] = q.toRotationMatrix()
    T[:3, 3] = (p.x, p.y, p.z)
    return T


def joint_angles(msg: JointState) -> tuple[np.ndarray, np.ndarray]:
    """(arm angles in ARM_JOINTS order, wheel angles in WHEEL_JOINTS order, 0 where absent);
    raises ValueError naming the arm joints /joint_states lacks."""
    position = dict(zip(msg.name, msg.position, strict=False))
    missing = [n for n in ARM_JOINTS if n not in position]
    if missing:
        raise ValueError(f'/joint_states lacks positions of {missing}')
    arm = np.array([position[n] for n in ARM_JOINTS], float)
    wheels = np.array([position.get(n, 0.0) for n in WHEEL_JOINTS], float)
    return arm, wheels


class ViewerNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        self._params = declare_parameters(self, PARAMETERS)
        path = self._params['urdf'] or str(urdf_path())
        try:
            self.poser = RobotPoser(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise ParameterError(f"parameter 'urdf' = {path!r} refused: {exc}") from None
        # The subscriptions' node is never added to an executor: no wake-up per message.
        self.inputs = rclpy.create_node(f'{NODE_NAME}_inputs', context=self.context,
                                        start_parameter_services=False)
        self.subs = {topic: self.inputs.create_subscription(kind, topic, lambda _m: None, qos)
                     for topic, (kind, qos) in INPUTS.items()}
        self.latest: dict[str, object] = {}
        self.fox = foxglove.Context()
        self.tf_channel = FrameTransformsChannel(scene.TF_TOPIC, context=self.fox)
        self.robot_channel = SceneUpdateChannel(scene.ROBOT_TOPIC, context=self.fox)
        self.marker_channels = {t: SceneUpdateChannel(t, context=self.fox)
                                for t in scene.MARKER_TOPICS}
        host, port = self._params['host'], self._params['port']
        try:
            self.server = foxglove.start_server(name='zmp_mm_control', host=host, port=port,
                                                context=self.fox)
        except Exception as exc:    # the SDK raises its own error types for bind failures
            raise ParameterError(f"parameter 'port' = {port} refused: cannot listen on "
                                 f'{host}:{port} ({exc})') from None
        if self._params['cpu_policy'] == 'idle':
            yield_cpu()                         # after the DDS and server threads exist
        shown = 'localhost' if host in ('127.0.0.1', '::1', 'localhost') else host
        self.url = f'ws://{shown}:{self.server.port}'
        self.get_logger().info(f'live view at {self.url} (Foxglove app: Open connection -> '
                               f'Foxglove WebSocket -> {self.url})')
        self._changed: set[str] = set()
        self._sent_at: dict[str, float] = {}
        self._last_ns = None
        self._bad_input: dict[str, str] = {}
        self.create_timer(1.0 / float(self._params['rate']), self.render)

    # --- input ------------------------------------------------------------------------
    def take_inputs(self) -> None:
        for topic, sub in self.subs.items():
            msg = take_newest(sub)
            if msg is not None:
                self.latest[topic] = msg
                self._changed.add(topic)

    def _warn_once(self, topic: str, reason: str) -> None:
        if self._bad_input.get(topic) != reason:
            self._bad_input[topic] = reason
            self.get_logger().warning(f'not drawn: {reason}')

    def _due(self, key: str, changed: bool, now: float) -> bool:
        if changed or now - self._sent_at.get(key, -np.inf) >= RESEND_PERIOD:
            self._sent_at[key] = now
            return True
        return False

    # --- output -----------------------------------------------------------------------
    def render(self) -> None:
        self.take_inputs()
        changed, self._changed = self._changed, set()
        now = time.monotonic()
        stamps = [stamp_to_ns(self.latest[t].header.stamp)
                  for t in ('odom', 'joint_states') if t in self.latest]
        if not stamps:
            return
        ns = max(stamps)
        if self._last_ns is not None and ns < self._last_ns - 1_000_000_000:
            self.server.clear_session()       # sim time went back: a new run
        self._last_ns = ns
        robot_changed = bool(changed & {'joint_states', 'odom'})
        if self._due('robot', robot_changed, now):
            self.render_robot(ns)
        for topic, key, rgba, drop in (('zmp', '/view/zmp', scene.ZMP_COLOR, False),
                                       ('ground_truth/cop', '/view/cop', scene.COP_COLOR, False),
                                       ('com', '/view/com', scene.COM_COLOR, True)):
            msg = self.latest.get(topic)
            channel = self.marker_channels[key]
            if msg is not None and channel.has_sinks() and self._due(key, topic in changed, now):
                p = msg.point
                channel.log(scene.sphere_update(ns, key.rsplit('/', 1)[-1], msg.header.frame_id,
                                                (p.x, p.y, p.z), rgba, drop), log_time=ns)
        polygon = self.latest.get('support_polygon')
        channel = self.marker_channels['/view/support_polygon']
        if polygon is not None and channel.has_sinks() and \
                self._due('polygon', 'support_polygon' in changed, now):
            points = [(p.x, p.y, p.z) for p in polygon.polygon.points]
            channel.log(scene.line_update(ns, 'support_polygon', polygon.header.frame_id,
                                          points, scene.POLYGON_COLOR, closed=True), log_time=ns)
        path = self.latest.get('planned_path')
        channel = self.marker_channels['/view/planned_path']
        if path is not None and channel.has_sinks() and \
                self._due('path', 'planned_path' in changed, now):
            points = [(p.pose.position.x, p.pose.position.y, p.pose.position.z)
                      for p in path.poses]
            channel.log(scene.line_update(ns, 'planned_path', path.header.frame_id or 'odom',
                                          points, scene.PATH_COLOR), log_time=ns)

    def render_robot(self, ns: int) -> None:
        if not (self.tf_channel.has_sinks() or self.robot_channel.has_sinks()):
            return
        odom_T_base = None
        if 'odom' in self.latest:
            try:
                odom_T_base = odom_transform(self.latest['odom'])
            except ValueError as exc:
                self._warn_once('odom', str(exc))
        link_poses = shapes = None
        if 'joint_states' in self.latest:
            try:
                arm, wheels = joint_angles(self.latest['joint_states'])
                link_poses = self.poser.link_poses(arm, wheels)
                shapes = [(s, link_poses[s.link] @ s.origin) for s in self.poser.shapes]
            except ValueError as exc:
                self._warn_once('joint_states', str(exc))
        if self.tf_channel.has_sinks():
            self.tf_channel.log(scene.transforms(ns, odom_T_base, link_poses), log_time=ns)
        if shapes is not None and self.robot_channel.has_sinks():
            self.robot_channel.log(scene.robot_update(ns, shapes), log_time=ns)

    def close(self) -> None:
        self.server.stop()
        self.inputs.destroy_node()


def main(args=None) -> None:
    raise SystemExit(run_node(ViewerNode, args=args))


if __name__ == '__main__':
    main()
