"""zmp_observer: /joint_states + /odom (paired by exact stamp) -> the ZMP estimate, per state.

Publishes, stamped with the state's stamp (lockstep: the controller waits for them):
``/zmp`` (geometry_msgs/PointStamped, base_link: the DOB-corrected ZMP, the form chosen by
``zmp_form``), ``/zmp/classic`` (eqs. 9-10 only), ``/com`` (base_link, with its height),
``/stability`` (sensor_msgs/JointState: one named number per entry of ``position``, see
``STABILITY_FIELDS`` and docs/zmp.md), ``/markers`` (visualization_msgs/MarkerArray, at
``marker_rate`` of sim time), ``/support_polygon`` (PolygonStamped, base_link, latched) and
``/zmp_observer/status`` (DiagnosticArray: counts of what came in, what was dropped and why,
the per-message cost; every second of wall time and at once when something is dropped).
``/zmp/classic``, ``/stability`` and ``/markers`` are built and published only while they have
a subscriber (the recorder, a viewer): without one, a message goes nowhere anyway.

Input that is non-finite, has missing joints, wrong lengths, a non-unit quaternion, a stamp not
newer than the last processed one, or never finds its partner (a joint state and an odometry
message with the same stamp) is dropped, counted, and logged (throttled). The math is
``core.zmp_dob.ZmpObserver``; this node converts messages and publishes.
"""
from __future__ import annotations

import math
import struct
import time
from collections import deque

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point32, PointStamped, PolygonStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from ..core.input_sync import StampPairer
from ..core.model import ARM_JOINTS, WHEEL_JOINTS, RobotModel, yaw_from_quaternion
from ..core.parameter_tables import ZMP_OBSERVER
from ..core.support_polygon import force_angle_from_zmp, support_polygon_from_urdf
from ..core.zmp_dob import ZmpObserver, ZmpObserverParams
from ..ros import cdr
from ..ros.common import (
    LATCHED_QOS,
    STATE_QOS,
    ParameterError,
    ParameterSpec,
    dataclass_specs,
    dataclass_values,
    declare_parameters,
    input_qos,
    mode_spec,
    non_negative,
    ns_to_stamp,
    realtime_period_spec,
    run_node,
    stamp_to_ns,
)
from ..ros.diagnostics import Diagnostics

NODE_NAME = 'zmp_observer'
BASE_FRAME = 'base_link'

EDGES = 4   # the robot's support polygon: 2 wheels + 2 casters
STABILITY_FIELDS = (
    'margin',              # [m] signed distance of /zmp to the support polygon (> 0 inside)
    'least_stable_edge',   # [-] index of the edge of that distance (docs/zmp.md)
    'force_angle',         # [rad N m] Papadopoulos-Rey beta, minimum over the edges
    'force_angle_edge',    # [-] its edge
    'margin_classic',      # [m] the same distance for /zmp/classic
    'margin_com',          # [m] for the COM's ground projection
    'zmp_paper_x', 'zmp_paper_y',       # [m] base_link, eqs. 16-19 as in the paper
    'zmp_exact_x', 'zmp_exact_y',       # [m] base_link, single fraction
    'zmp_classic_x', 'zmp_classic_y',   # [m] base_link, eqs. 9-10
    'f_dis_x', 'f_dis_y', 'f_dis_z',    # [N] estimated wrench on the robot at the tool,
    'm_dis_x', 'm_dis_y', 'm_dis_z',    # [N m] base_link axes
    'ground_force_z',      # [N] total vertical ground reaction
    *(f'edge_margin_{i}' for i in range(EDGES)),   # [m] /zmp to each edge
    'dynamic',             # [-] 1: accelerations available, 0: first sample after a reset
)


def parameter_specs() -> list[ParameterSpec]:
    return dataclass_specs(ZmpObserverParams, ZMP_OBSERVER) + [
        mode_spec("lockstep: every state, in order; realtime: the newest state (older ones "
                  "skipped, counted as 'skipped') [-]"),
        realtime_period_spec(),
        ParameterSpec('marker_rate', 20.0, '/markers per second of sim time; 0 = off [Hz]',
                      non_negative),
        ParameterSpec('pairing_window', 200,
                      'unpaired messages kept per topic while waiting for a partner [-]',
                      lambda v: None if isinstance(v, int) and not isinstance(v, bool)
                      and 1 <= v <= 100000 else 'must be an integer in [1, 100000]'),
    ]


def observer_params(p: dict) -> ZmpObserverParams:
    return dataclass_values(ZmpObserverParams, p, ZMP_OBSERVER)


class BadInput(ValueError):
    """A message that is dropped; `kind` is the counter it goes to."""

    def __init__(self, kind: str, reason: str):
        super().__init__(reason)
        self.kind = kind


DROP_KINDS = ('non_finite', 'inconsistent', 'unpaired', 'out_of_order')


class ZmpObserverNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.model = RobotModel.from_urdf()
        self.polygon = support_polygon_from_urdf(self.model.urdf_text)
        if len(self.polygon.vertices) != EDGES:
            raise RuntimeError(f'expected a {EDGES}-sided support polygon')
        self._params = declare_parameters(self, parameter_specs(), self._on_params)
        try:
            self.observer = ZmpObserver(self.model, observer_params(self._params))
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self._marker_period_ns = self._marker_period(self._params['marker_rate'])
        realtime = self._params['mode'] == 'realtime'
        self.pairer = StampPairer(int(self._params['pairing_window']), realtime=realtime,
                                  period_ns=int(round(self._params['realtime_period'] * 1e9)))
        self._last_outputs = None   # the answer to the last state, re-sent if it repeats
        self._last_marker_ns: int | None = None
        self._index_cache: tuple | None = None
        self.counts = {'joint_states': 0, 'odom': 0, 'processed': 0, 'skipped': 0,
                       **{k: 0 for k in DROP_KINDS}}
        self.last_drop_reason = ''
        self._cost_us = deque(maxlen=2000)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_status_wall = 0.0

        self.pub_zmp = self.create_publisher(PointStamped, 'zmp', STATE_QOS)
        self.pub_classic = self.create_publisher(PointStamped, 'zmp/classic', STATE_QOS)
        self.pub_com = self.create_publisher(PointStamped, 'com', STATE_QOS)
        self.pub_stability = self.create_publisher(JointState, 'stability', STATE_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, 'markers', STATE_QOS)
        self.pub_polygon = self.create_publisher(PolygonStamped, 'support_polygon', LATCHED_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, '~/status', STATE_QOS)
        self.diagnostics = Diagnostics(self, 'input', 'zmp_observer')
        self._zmp_msg, self._classic_msg, self._com_msg = (self._point(TimeMsg(), (0, 0, 0))
                                                           for _ in range(3))
        self._stability_out = self.stability_msg(TimeMsg(), None)
        self._js_reader = cdr.JointStateReader()
        inputs = input_qos(self._params['mode'])   # realtime: the newest samples, no backlog
        self.create_subscription(JointState, 'joint_states', self._on_joint_states_raw,
                                 inputs, raw=True)
        self.create_subscription(Odometry, 'odom', self._on_odom_raw, inputs, raw=True)
        self.create_timer(1.0, self.publish_status, clock=self._steady)
        self._publish_polygon()
        self.get_logger().info(
            f'ready: /zmp is the {self.observer.params.zmp_form} form, DOB cut-off '
            f'{self.observer.params.dob_cutoff} rad/s, support polygon '
            f'{[tuple(np.round(v, 3)) for v in self.polygon.vertices]} m')

    # -- parameters -----------------------------------------------------------------------
    @staticmethod
    def _marker_period(rate: float) -> int | None:
        return None if rate <= 0 else int(round(1e9 / rate))

    def _on_params(self, changed: dict) -> None:
        merged = dict(self._params)
        merged.update(changed)
        try:
            params = observer_params(merged)
            params.validate()
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self.observer.set_params(params)
        self._params = merged
        self._marker_period_ns = self._marker_period(merged['marker_rate'])
        self.pairer.window = int(merged['pairing_window'])

    # -- input ----------------------------------------------------------------------------
    # The subscriptions take the serialized messages and read the numbers with ros/cdr.py
    # (no Python message objects every tick); _on_joint_states / _on_odom take message objects
    # (the fallback for a buffer cdr.py does not read, and bench/bench_zmp_observer.py).
    def _on_joint_states_raw(self, data: bytes) -> None:
        try:
            stamp, names, position, velocity, effort = self._js_reader.read(data)
        except (cdr.CdrError, struct.error, ValueError):
            self._from_serialized(data, JointState, self._on_joint_states)
            return
        self.counts['joint_states'] += 1
        self._arrived(stamp, (names, position, velocity, effort), 'joint')

    def _on_odom_raw(self, data: bytes) -> None:
        try:
            stamp, *odom = cdr.read_odometry(data)
        except (cdr.CdrError, struct.error, ValueError):
            self._from_serialized(data, Odometry, self._on_odom)
            return
        self.counts['odom'] += 1
        self._arrived(stamp, tuple(odom), 'odom')

    def _from_serialized(self, data: bytes, msg_type, callback) -> None:
        try:
            msg = deserialize_message(data, msg_type)
        except Exception as exc:  # noqa: BLE001 -- a message that cannot be read is dropped
            self._drop('inconsistent', f'undecodable {msg_type.__name__}: {exc}')
            return
        callback(msg)

    def _on_joint_states(self, msg: JointState) -> None:
        self.counts['joint_states'] += 1
        self._arrived(stamp_to_ns(msg.header.stamp),
                      (tuple(msg.name), msg.position, msg.velocity, msg.effort), 'joint')

    def _on_odom(self, msg: Odometry) -> None:
        self.counts['odom'] += 1
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        tw = msg.twist.twist
        self._arrived(stamp_to_ns(msg.header.stamp),
                      ((p.x, p.y, p.z), (o.x, o.y, o.z, o.w),
                       (tw.linear.x, tw.linear.y, tw.linear.z),
                       (tw.angular.x, tw.angular.y, tw.angular.z)), 'odom')

    def _arrived(self, t_ns: int, msg, what: str) -> None:
        """Pairing in core/input_sync.py (StampPairer); here: drop counts and the answer."""
        action, pair, drops = self.pairer.arrive(t_ns, what, msg)
        for kind, reason in drops:
            if kind == 'skipped':
                self.counts['skipped'] += 1    # realtime: overtaken by a newer state
            else:
                self._drop(kind, reason)
        if action == 'repeat':
            if self._last_outputs is not None:
                # the lockstep plant re-publishes a state it is still waiting on (a late
                # joiner may have missed our answer): answer again, the same
                self._publish_answer(*self._last_outputs)
            return
        if action != 'pair':
            return
        joints, odom = pair
        start = time.perf_counter()
        try:
            self.process(t_ns, joints, odom)
        except BadInput as exc:
            self._drop(exc.kind, str(exc))
            return
        self._cost_us.append((time.perf_counter() - start) * 1e6)

    def _drop(self, kind: str, reason: str) -> None:
        self.counts[kind] += 1
        self.last_drop_reason = f'{kind}: {reason}'
        self.get_logger().warning(
            f'dropped input ({kind}): {reason} [totals: '
            + ', '.join(f'{k} {self.counts[k]}' for k in DROP_KINDS) + ']',
            throttle_duration_sec=2.0)
        now = time.monotonic()
        if now - self._last_status_wall > 0.1:
            self.publish_status()

    def state_from_messages(self, joints: tuple, odom: tuple):
        """(q, v, tau_arm, wheel_rates) of the core model; raises BadInput.

        `joints`: (names, position, velocity, effort) of a /joint_states; `odom`: (position
        (3), orientation (x, y, z, w), twist linear (3), twist angular (3)) of an /odom."""
        names, position, velocity, effort = joints
        if self._index_cache is None or self._index_cache[0] != names:
            index = {n: i for i, n in enumerate(names)}
            missing = [n for n in ARM_JOINTS if n not in index]
            if missing or len(index) != len(names):
                raise BadInput('inconsistent', f'joint_states lacks {missing} or repeats '
                               f'names: {list(names)}')
            arm = [index[n] for n in ARM_JOINTS]
            wheels = [index[n] for n in WHEEL_JOINTS] if all(
                n in index for n in WHEEL_JOINTS) else None
            self._index_cache = (names, arm, wheels)
        _, arm, wheels = self._index_cache
        n = len(names)
        if len(position) != n or len(velocity) != n or len(effort) != n:
            raise BadInput('inconsistent', f'joint_states has {n} names but '
                           f'{len(position)} positions, {len(velocity)} '
                           f'velocities, {len(effort)} efforts')
        pos = np.asarray(position, float)
        vel = np.asarray(velocity, float)
        eff = np.asarray(effort, float)
        (px, py, _), (ox, oy, oz, ow), lin, ang = odom
        base = (px, py, ox, oy, oz, ow, lin[0], lin[1], ang[2])
        if not (np.isfinite(pos).all() and np.isfinite(vel).all()
                and np.isfinite(eff).all() and all(map(math.isfinite, base))):
            raise BadInput('non_finite', 'non-finite value in joint_states or odom')
        if abs(math.sqrt(ox * ox + oy * oy + oz * oz + ow * ow) - 1.0) > 1e-3:
            raise BadInput('inconsistent', 'odom orientation is not a unit quaternion')
        psi = yaw_from_quaternion(ox, oy, oz, ow)
        c, s = math.cos(psi), math.sin(psi)
        q = np.empty(10)
        v = np.empty(10)
        q[0], q[1], q[2] = px, py, psi
        q[3:] = pos[arm]
        # twist in base_link (REP 105) -> odom axes
        v[0] = c * lin[0] - s * lin[1]
        v[1] = s * lin[0] + c * lin[1]
        v[2] = ang[2]
        v[3:] = vel[arm]
        return q, v, eff[arm], (None if wheels is None else vel[wheels])

    # -- output ---------------------------------------------------------------------------
    def process(self, t_ns: int, joints: JointState, odom: Odometry):
        q, v, tau, wheel_rates = self.state_from_messages(joints, odom)
        last = self.pairer.last_ns
        dt = 0.0 if last is None else (t_ns - last) * 1e-9
        try:
            est = self.observer.update(q, v, tau, dt, wheel_rates)
        except ValueError as exc:
            raise BadInput('inconsistent', str(exc)) from exc
        self.pairer.processed(t_ns)
        self.counts['processed'] += 1
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        # /zmp and /com every state (the controller waits for them); /zmp/classic, /stability
        # and /markers only when someone listens (a publisher without readers delivers to
        # nobody: skipping it changes nothing but the cost). The messages are reused: what
        # was published stays as it was until the next state (the re-send cache).
        self._last_outputs = (sec, nanosec, est)
        self._publish_answer(sec, nanosec, est)
        if self._marker_period_ns is not None and (
                self._last_marker_ns is None
                or t_ns - self._last_marker_ns >= self._marker_period_ns) and \
                self.pub_markers.get_subscription_count():
            self._last_marker_ns = t_ns
            self.pub_markers.publish(self.markers_msg(ns_to_stamp(t_ns), est))
        return est

    def _publish_answer(self, sec: int, nanosec: int, est) -> None:
        """The answer to one state; a re-sent answer asks again who listens (a recorder that
        joined after the first answer gets /zmp/classic and /stability too)."""
        self.pub_zmp.publish(_fill_point(self._zmp_msg, sec, nanosec, est.zmp_selected_base))
        if self.pub_classic.get_subscription_count():
            self.pub_classic.publish(_fill_point(self._classic_msg, sec, nanosec,
                                                 est.zmp_classic_base))
        self.pub_com.publish(_fill_point(self._com_msg, sec, nanosec, est.com_base))
        if self.pub_stability.get_subscription_count():
            msg = self._stability_out
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            msg.position = [float(x) for x in self.stability_values(est)]
            self.pub_stability.publish(msg)

    @staticmethod
    def _point(stamp, p) -> PointStamped:
        msg = PointStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = BASE_FRAME
        msg.point.x, msg.point.y, msg.point.z = float(p[0]), float(p[1]), float(p[2])
        return msg

    def stability_values(self, est) -> list[float]:
        poly = self.polygon
        zmp_b = est.zmp_selected_base
        edges = poly.edge_distances(zmp_b)
        k = int(np.argmin(edges))
        ground_b = est.ground_force_base
        fa = force_angle_from_zmp(poly, est.com_base, zmp_b, ground_b)
        psi = est.base_pose[2]
        c, s = math.cos(psi), math.sin(psi)
        w = est.wrench
        f_b = (c * w[0] + s * w[1], -s * w[0] + c * w[1], w[2])
        m_b = (c * w[3] + s * w[4], -s * w[3] + c * w[4], w[5])
        return [float(edges[k]), float(k), fa.minimum, float(fa.edge),
                poly.margin(est.zmp_classic_base)[0], poly.margin(est.com_base)[0],
                est.zmp_base[0], est.zmp_base[1], est.zmp_exact_base[0], est.zmp_exact_base[1],
                est.zmp_classic_base[0], est.zmp_classic_base[1], *f_b, *m_b,
                float(ground_b[2]), *(float(e) for e in edges), 1.0 if est.dynamic else 0.0]

    def stability_msg(self, stamp, est) -> JointState:
        """/stability for `est` (None: the names only, no values)."""
        msg = JointState()
        msg.header.stamp = stamp
        msg.header.frame_id = BASE_FRAME
        msg.name = list(STABILITY_FIELDS)
        if est is not None:
            msg.position = [float(x) for x in self.stability_values(est)]
        return msg

    def markers_msg(self, stamp, est) -> MarkerArray:
        def marker(mid, kind, rgba, scale):
            m = Marker()
            m.header.stamp = stamp
            m.header.frame_id = BASE_FRAME
            m.ns = 'zmp_observer'
            m.id = mid
            m.type = kind
            m.action = Marker.ADD
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = scale
            m.color.r, m.color.g, m.color.b, m.color.a = rgba
            return m
        out = MarkerArray()
        for mid, p, rgba in ((0, est.zmp_selected_base, (1.0, 0.1, 0.1, 1.0)),
                             (1, est.zmp_classic_base, (0.6, 0.6, 0.6, 0.8)),
                             (2, est.com_base, (0.1, 0.3, 1.0, 1.0))):
            m = marker(mid, Marker.SPHERE, rgba, 0.03)
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(c) for c in p)
            out.markers.append(m)
        poly = marker(3, Marker.LINE_STRIP, (0.1, 0.8, 0.2, 1.0), 0.01)
        for x, y in list(self.polygon.vertices) + [self.polygon.vertices[0]]:
            pt = PointStamped().point
            pt.x, pt.y = float(x), float(y)
            poly.points.append(pt)
        out.markers.append(poly)
        drop = marker(4, Marker.LINE_LIST, (0.1, 0.3, 1.0, 0.6), 0.005)
        top, bottom = PointStamped().point, PointStamped().point
        top.x, top.y, top.z = (float(c) for c in est.com_base)
        bottom.x, bottom.y = float(est.com_base[0]), float(est.com_base[1])
        drop.points = [top, bottom]
        out.markers.append(drop)
        return out

    def _publish_polygon(self) -> None:
        msg = PolygonStamped()
        msg.header.frame_id = BASE_FRAME
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0)
                              for x, y in self.polygon.vertices]
        self.pub_polygon.publish(msg)

    def cost_stats(self) -> tuple[float, float]:
        if not self._cost_us:
            return math.nan, math.nan
        arr = np.fromiter(self._cost_us, float)
        return float(np.median(arr)), float(np.percentile(arr, 99))

    def publish_status(self) -> None:
        self._last_status_wall = time.monotonic()
        dropped = sum(self.counts[k] for k in DROP_KINDS)
        median, p99 = self.cost_stats()
        st = DiagnosticStatus()
        st.name = f'{self.get_name()}: input'
        st.hardware_id = 'zmp_observer'
        st.level = DiagnosticStatus.WARN if dropped else DiagnosticStatus.OK
        st.message = (f'{dropped} messages dropped' if dropped else 'ok')
        values = {**{k: str(v) for k, v in self.counts.items()},
                  'dropped': str(dropped), 'last_drop_reason': self.last_drop_reason,
                  'zmp_form': self.observer.params.zmp_form,
                  'step_time_us_median': f'{median:.1f}', 'step_time_us_p99': f'{p99:.1f}',
                  'edges': '; '.join(f'{i}: {n}' for i, n in enumerate(self.polygon.edge_names))}
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [st]
        self.pub_status.publish(msg)
        self.diagnostics.publish(msg)


def _fill_point(msg: PointStamped, sec: int, nanosec: int, p) -> PointStamped:
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    pt = msg.point
    pt.x, pt.y, pt.z = float(p[0]), float(p[1]), float(p[2])
    return msg


def main(args=None) -> None:
    raise SystemExit(run_node(ZmpObserverNode, args=args))


if __name__ == '__main__':
    main()
