"""Synthetic runs for the analysis tests: a known reference and known injected errors, as a bag.

The reference is piecewise-constant acceleration (exact quadratic positions), so the phases are
known exactly: x accelerates at +1 m/s^2 over [0.5, 0.6) s, cruises at 0.1 m/s, brakes at
-1 m/s^2 over [2.1, 2.2); y accelerates at +0.5 m/s^2 over [2.5, 2.6), cruises at 0.05 m/s,
brakes over [3.3, 3.4). Every topic is stamped with the tick's sim time t_k = k dt.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    Point32,
    PointStamped,
    PolygonStamped,
    PoseStamped,
    Transform,
    Twist,
    TwistStamped,
)
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.bag.types import default_qos_dict
from zmp_mm_control.bag.writer import BagWriter

# (axis, start [s], end [s], acceleration [m/s^2])
SEGMENTS = [(0, 0.5, 0.6, 1.0), (0, 2.1, 2.2, -1.0), (1, 2.5, 2.6, 0.5), (1, 3.3, 3.4, -0.5)]
START = np.array([0.9, 0.0, 1.0])     # [m] end-effector start in odom
ARM_REACH_X = 0.6                     # [m] base origin this far behind the end-effector in x
BASE_Y = 0.1                          # [m]
POLYGON = [(-0.25, -0.25), (0.35, -0.25), (0.35, 0.25), (-0.25, 0.25)]   # [m] base_link

TYPES = {
    '/ground_truth/ee_pose': 'geometry_msgs/msg/PoseStamped',
    '/reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    '/controller/ee_pose': 'geometry_msgs/msg/PoseStamped',
    '/ground_truth/cop': 'geometry_msgs/msg/PointStamped',
    '/zmp': 'geometry_msgs/msg/PointStamped',
    '/zmp/classic': 'geometry_msgs/msg/PointStamped',
    '/com': 'geometry_msgs/msg/PointStamped',
    '/support_polygon': 'geometry_msgs/msg/PolygonStamped',
    '/stability': 'sensor_msgs/msg/JointState',
    '/odom': 'nav_msgs/msg/Odometry',
    '/controller/base_command': 'geometry_msgs/msg/TwistStamped',
    '/controller/status': 'diagnostic_msgs/msg/DiagnosticArray',
    '/plant/status': 'diagnostic_msgs/msg/DiagnosticArray',
    '/joint_states': 'sensor_msgs/msg/JointState',
}


@dataclass
class Injected:
    """The errors put into the run (what the metrics should recover)."""
    ee_offset_accel: tuple = (0.0, 0.0005, 0.0)   # [m] ground truth - reference, accelerating
    ee_drift: tuple = (0.0, 0.0, 0.0)             # [m/s] ground truth += drift * t
    zmp_x_error_accel: float = 0.003              # [m] true ZMP_x - 0.2 while accelerating
    zmp_x_error_const: float = 0.0                # [m] ... otherwise
    zmp_y: float = 0.002                          # [m] true ZMP_y
    dob_bias: tuple = (0.001, 0.0)                # [m] /zmp - true ZMP (xy)
    classic_bias: tuple = (0.005, -0.002)         # [m] /zmp/classic - true ZMP (xy)
    base_v_error_accel: float = 0.03              # [m/s] odom v - v0_cmd while accelerating
    base_yaw: float = 0.3                         # [rad] base heading (constant)
    margin_max: float = 0.12                      # [m] stability margin at rest
    margin_drop: float = 0.05                     # [m] margin - drop * |a|/max|a|
    stability_names: tuple = ('margin', 'least_stable_edge', 'force_angle')
    tipped_at: float | None = None                # [s] plant says tipped from then on
    cop_lost_at: float | None = None              # [s] no ground contact: the CoP is NaN
    zmp_des_x: float = 0.2                        # [m]
    ee_yaw_accel: float = 0.0                     # [rad] tool turned about z, accelerating
    startup_zmp_y: float = 0.0                    # [m] true ZMP_y += this at t = 0 only


@dataclass
class Truth:
    """The arrays the bag was made from (for the tests' expectations)."""
    t: np.ndarray
    accel: np.ndarray          # (N,3) reference acceleration
    accelerating: np.ndarray   # (N,) bool: |a| > 0
    ref_position: np.ndarray
    gt_position: np.ndarray
    zmp_true_base: np.ndarray  # (N,3)
    margin: np.ndarray
    path: Path = field(default=None)


def reference(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact position [m], velocity [m/s], acceleration [m/s^2] (N,3) at times t [s]."""
    p = np.tile(START, (t.size, 1)).astype(float)
    v = np.zeros((t.size, 3))
    a = np.zeros((t.size, 3))
    for axis, t0, t1, acc in SEGMENTS:
        # each segment adds a velocity change acc*(t1-t0) held afterwards
        inside = (t >= t0) & (t < t1)
        after = t >= t1
        a[inside, axis] += acc
        tau = np.clip(t - t0, 0.0, t1 - t0)
        v[:, axis] += acc * tau
        p[:, axis] += 0.5 * acc * tau ** 2 + acc * (t1 - t0) * np.where(after, t - t1, 0.0)
    return p, v, a


def _header(k_ns: int, frame: str) -> Header:
    return Header(stamp=Time(sec=k_ns // 10**9, nanosec=k_ns % 10**9), frame_id=frame)


def _yaw_quat(yaw: float):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _status(k_ns, name, values):
    return DiagnosticArray(header=_header(k_ns, ''), status=[DiagnosticStatus(
        name=name, level=DiagnosticStatus.OK,
        values=[KeyValue(key=k, value=v) for k, v in values.items()])])


def write_run(path: Path, injected: Injected | None = None, duration: float = 4.0,
              dt: float = 0.002, topics: set[str] | None = None,
              duplicate_at: float | None = 1.0, flush_interval_ns: int = 100_000_000,
              scenario: str | None = 'paper') -> Truth:
    """Write a synthetic run to the bag ``path`` (a new folder); the truth it was made from.
    ``scenario``: the recorder's custom_data (None: none, as a bag from elsewhere)."""
    injected = Injected() if injected is None else injected
    inj = injected
    n = int(round(duration / dt))
    k_ns = np.arange(n, dtype=np.int64) * int(round(dt * 1e9))
    t = k_ns * 1e-9
    p_ref, v_ref, a_ref = reference(t)
    acc_norm = np.linalg.norm(a_ref, axis=1)
    accelerating = acc_norm > 0
    gt = p_ref + np.outer(accelerating, inj.ee_offset_accel) + np.outer(t, inj.ee_drift)
    zmp = np.zeros((n, 3))
    zmp[:, 0] = inj.zmp_des_x + np.where(accelerating, inj.zmp_x_error_accel,
                                         inj.zmp_x_error_const)
    zmp[:, 1] = inj.zmp_y
    zmp[0, 1] += inj.startup_zmp_y
    yaw = inj.base_yaw
    c, s = math.cos(yaw), math.sin(yaw)
    base_pos = np.column_stack([p_ref[:, 0] - ARM_REACH_X, np.full(n, BASE_Y), np.zeros(n)])
    cop_odom = base_pos + np.column_stack([c * zmp[:, 0] - s * zmp[:, 1],
                                           s * zmp[:, 0] + c * zmp[:, 1], zmp[:, 2]])
    v_cmd = v_ref[:, 0]
    v_res = v_cmd + np.where(accelerating, inj.base_v_error_accel, 0.0)
    margin = inj.margin_max - inj.margin_drop * acc_norm / max(acc_norm.max(), 1e-12)
    q_base = _yaw_quat(yaw)
    wanted = set(TYPES) if topics is None else set(topics)
    qos = [default_qos_dict()]
    latched = [default_qos_dict(transient_local=True)]

    custom = {'recorder': 'zmp_mm_control', 'scenario': scenario} if scenario else None
    with BagWriter(path, flush_interval_ns=flush_interval_ns, custom_data=custom) as bag:
        for topic in TYPES:
            if topic in wanted:
                bag.add_topic(topic, TYPES[topic],
                              latched if topic == '/support_polygon' else qos)

        def put(topic, stamp_ns, msg):
            if topic in wanted:
                bag.write(topic, int(stamp_ns), serialize_message(msg))

        put('/support_polygon', 0, _polygon_msg())
        for i in range(n):
            ks = int(k_ns[i])
            pose = PoseStamped(header=_header(ks, 'odom'))
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, gt[i])
            turn = inj.ee_yaw_accel if accelerating[i] else 0.0
            pose.pose.orientation.z = math.sin(turn / 2)
            pose.pose.orientation.w = math.cos(turn / 2)
            put('/ground_truth/ee_pose', ks, pose)
            if duplicate_at is not None and i == int(round(duplicate_at / dt)):
                put('/ground_truth/ee_pose', ks, pose)      # lockstep re-publication
            odom = Odometry(header=_header(ks, 'odom'), child_frame_id='base_link')
            odom.pose.pose.position.x, odom.pose.pose.position.y = float(base_pos[i, 0]), BASE_Y
            (odom.pose.pose.orientation.x, odom.pose.pose.orientation.y,
             odom.pose.pose.orientation.z, odom.pose.pose.orientation.w) = q_base
            odom.twist.twist.linear.x = float(v_res[i])
            put('/odom', ks, odom)
            cop = PointStamped(header=_header(ks, 'odom'))
            cop.point.x, cop.point.y, cop.point.z = map(float, cop_odom[i])
            if injected.cop_lost_at is not None and t[i] >= injected.cop_lost_at:
                cop.point.x = cop.point.y = cop.point.z = math.nan
            put('/ground_truth/cop', ks, cop)
            js = JointState(header=_header(ks, ''),
                            name=[f'arm_joint_{j}' for j in range(1, 8)] +
                            ['left_wheel_joint', 'right_wheel_joint'],
                            position=[0.1 * j for j in range(9)], velocity=[0.0] * 9,
                            effort=[0.0] * 9)
            put('/joint_states', ks, js)
            ref = MultiDOFJointTrajectory(header=_header(ks, 'odom'), joint_names=['ee_link'])
            point = MultiDOFJointTrajectoryPoint(
                time_from_start=Duration(sec=ks // 10**9, nanosec=ks % 10**9))
            tf = Transform()
            tf.translation.x, tf.translation.y, tf.translation.z = map(float, p_ref[i])
            tf.rotation.w = 1.0
            vel, acc = Twist(), Twist()
            vel.linear.x, vel.linear.y, vel.linear.z = map(float, v_ref[i])
            acc.linear.x, acc.linear.y, acc.linear.z = map(float, a_ref[i])
            point.transforms, point.velocities, point.accelerations = [tf], [vel], [acc]
            ref.points = [point]
            put('/reference', ks, ref)
            for topic, bias in (('/zmp', inj.dob_bias), ('/zmp/classic', inj.classic_bias)):
                m = PointStamped(header=_header(ks, 'base_link'))
                m.point.x = float(zmp[i, 0] + bias[0])
                m.point.y = float(zmp[i, 1] + bias[1])
                put(topic, ks, m)
            com = PointStamped(header=_header(ks, 'base_link'))
            com.point.x, com.point.z = 0.15, 0.8
            put('/com', ks, com)
            values = {'margin': float(margin[i]), 'least_stable_edge': 1.0,
                      'force_angle': 0.5 - 0.1 * float(acc_norm[i])}
            names = [nm for nm in inj.stability_names if nm in values]
            put('/stability', ks, JointState(header=_header(ks, 'base_link'), name=names,
                                             position=[values[nm] for nm in names]))
            cpose = PoseStamped(header=_header(ks, 'odom'))
            cpose.pose.position.x, cpose.pose.position.y, cpose.pose.position.z = \
                map(float, p_ref[i])
            cpose.pose.orientation.w = 1.0
            put('/controller/ee_pose', ks, cpose)
            cmd = TwistStamped(header=_header(ks, 'base_link'))
            cmd.twist.linear.x = float(v_cmd[i])
            put('/controller/base_command', ks, cmd)
            if i % 50 == 0:
                tipped = inj.tipped_at is not None and t[i] >= inj.tipped_at
                put('/plant/status', ks, _status(ks, 'plant', {
                    'mode': 'lockstep', 'tipped': 'true' if tipped else 'false',
                    'braking': 'false'}))
                # a plan from t = 0 to the end, slowed to 0.8 in the middle third
                f = 0.8 if duration / 3 <= t[i] < 2 * duration / 3 else 1.0
                put('/controller/status', ks, _status(ks, 'controller', {
                    'mode': 'tracking', 'saturated': 'false', 'plan_state': 'executing',
                    'plan_start': '0', 'speed_scaling': f'{f:.4f}',
                    'scaling_reason': 'reach' if f < 1 else 'none',
                    'time_lost': f'{0.2 * min(max(t[i] - duration / 3, 0.0), duration / 3):.4f}'}))
    return Truth(t, a_ref, accelerating, p_ref, gt, zmp, margin, Path(path))


def _polygon_msg() -> PolygonStamped:
    msg = PolygonStamped(header=_header(0, 'base_link'))
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in POLYGON]
    return msg


_CACHE: dict[str, tuple[Path, Truth]] = {}


def cached_run(tmp_path_factory, key: str, **kwargs) -> tuple[Path, Truth]:
    """``write_run(**kwargs)`` once per test session and key (the bags are read-only after)."""
    if key not in _CACHE:
        path = tmp_path_factory.mktemp('analysis_bags') / key
        _CACHE[key] = (path, write_run(path, **kwargs))
    return _CACHE[key]


def truncated_copy(src: Path, dst: Path, fraction: float = 0.5) -> Path:
    """A bag folder holding the first ``fraction`` of ``src``'s .mcap bytes, no metadata.yaml
    (what a killed recorder leaves)."""
    dst.mkdir()
    data = (src / f'{src.name}_0.mcap').read_bytes()
    (dst / f'{dst.name}_0.mcap').write_bytes(data[:int(len(data) * fraction)])
    return dst
