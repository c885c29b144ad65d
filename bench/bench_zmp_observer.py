"""ZMP observer benchmark: the core step time and the node's per-message cost.

    .venv/bin/python bench/bench_zmp_observer.py [--steps N] [--dds]
    scripts/bench zmp_observer

Rows (median and p99 [us] over N steps of a smooth whole-body motion; shared machines: read
medians and ratios):
- ``ZmpCalculator.sums_centroidal`` / ``sums_multibody``: eqs. 9-10 alone, both forms.
- ``ZmpObserver.update``: one full sample (DOB, eqs. 9-19, both forms, frames).
- ``force_angle_from_zmp``: the stability measure on the 4-edge polygon.
- ``ZmpObserverNode (in-process)``: the node's work for one state (message conversion,
  observer, margins, the four per-state messages and the markers at 20 Hz of sim time),
  callbacks called directly: no DDS delivery.
- ``--dds``: the node as a separate process; the time from publishing a /joint_states + /odom
  pair to receiving its /zmp (one DDS round trip plus the node's work).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

HOME = [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]


def _stats(samples_s) -> tuple[float, float]:
    a = np.asarray(samples_s) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99))


def motion(steps: int, dt: float = 1e-3):
    """(q, v, tau_arm, wheel_rates) per step: the base accelerating and turning, the arm
    swinging slowly around the paper's home pose."""
    t = np.arange(steps) * dt
    out = []
    for ti in t:
        x = 0.25 * ti ** 2
        psi = 0.1 * np.sin(0.5 * ti)
        arm = np.array(HOME) + 0.2 * np.sin(1.3 * ti + np.arange(7))
        q = np.r_[x * np.cos(psi), x * np.sin(psi), psi, arm]
        v = np.r_[0.5 * ti * np.cos(psi), 0.5 * ti * np.sin(psi), 0.05 * np.cos(0.5 * ti),
                  0.26 * np.cos(1.3 * ti + np.arange(7))]
        out.append((q, v, np.full(7, 2.0), np.array([5.0 * ti, 5.0 * ti])))
    return out


def bench_core(steps: int) -> dict:
    from zmp_mm_control.core.model import RobotModel
    from zmp_mm_control.core.support_polygon import force_angle_from_zmp, support_polygon_from_urdf
    from zmp_mm_control.core.zmp import ZmpCalculator
    from zmp_mm_control.core.zmp_dob import ZmpObserver
    model = RobotModel.from_urdf()
    samples = motion(steps)
    calc = ZmpCalculator(model)
    obs = ZmpObserver(model)
    poly = support_polygon_from_urdf(model.urdf_text)
    rows = {}
    a = np.full(10, 0.3)
    for name, fn in (('ZmpCalculator.sums_centroidal', calc.sums_centroidal),
                     ('ZmpCalculator.sums_multibody', calc.sums_multibody)):
        times = []
        for q, v, _, _ in samples:
            t0 = time.perf_counter()
            fn(q, v, a)
            times.append(time.perf_counter() - t0)
        rows[name] = _stats(times)
    times, fa_times = [], []
    for q, v, tau, wheels in samples:
        t0 = time.perf_counter()
        est = obs.update(q, v, tau, 1e-3, wheels)
        t1 = time.perf_counter()
        force_angle_from_zmp(poly, est.com_base, est.zmp_selected_base, est.ground_force_base)
        t2 = time.perf_counter()
        times.append(t1 - t0)
        fa_times.append(t2 - t1)
    rows['ZmpObserver.update'] = _stats(times)
    rows['force_angle_from_zmp'] = _stats(fa_times)
    return rows


def _messages(sample, t_ns):
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    from zmp_mm_control.core.model import JOINT_NAMES
    from zmp_mm_control.ros.common import ns_to_stamp
    q, v, tau, wheels = sample
    js = JointState()
    js.header.stamp = ns_to_stamp(t_ns)
    js.name = list(JOINT_NAMES)
    js.position = [float(x) for x in q[3:]] + [0.0, 0.0]
    js.velocity = [float(x) for x in v[3:]] + [float(w) for w in wheels]
    js.effort = [float(x) for x in tau] + [0.0, 0.0]
    od = Odometry()
    od.header.stamp = ns_to_stamp(t_ns)
    od.header.frame_id = 'odom'
    od.child_frame_id = 'base_link'
    od.pose.pose.position.x, od.pose.pose.position.y = float(q[0]), float(q[1])
    od.pose.pose.orientation.z, od.pose.pose.orientation.w = np.sin(q[2] / 2), np.cos(q[2] / 2)
    c, s = np.cos(q[2]), np.sin(q[2])
    od.twist.twist.linear.x = float(c * v[0] + s * v[1])
    od.twist.twist.linear.y = float(-s * v[0] + c * v[1])
    od.twist.twist.angular.z = float(v[2])
    return js, od


def bench_node_in_process(steps: int, domain_id: int) -> tuple[float, float]:
    import rclpy
    from rclpy.context import Context

    from zmp_mm_control.nodes.zmp_observer import ZmpObserverNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = ZmpObserverNode(context=ctx)
    samples = motion(steps)
    msgs = [_messages(s, (k + 1) * 1_000_000) for k, s in enumerate(samples)]
    times = []
    try:
        for js, od in msgs:
            t0 = time.perf_counter()
            node._on_joint_states(js)
            node._on_odom(od)
            times.append(time.perf_counter() - t0)
        assert node.counts['processed'] == steps, node.counts
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return _stats(times)


def bench_dds(steps: int, domain_id: int, log_dir: str) -> tuple[float, float]:
    from geometry_msgs.msg import PointStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    from zmp_mm_control.launch import ProcessGraph
    from zmp_mm_control.ros.common import stamp_to_ns
    from zmp_mm_control.testing import RosProbe
    samples = motion(steps)
    with ProcessGraph(domain_id, log_dir) as graph:
        graph.start('zmp_observer', params={'use_sim_time': True})
        probe = RosProbe(domain_id, 'bench_zmp_probe')
        try:
            got = {}
            probe.node.create_subscription(
                PointStamped, '/zmp', lambda m: got.__setitem__(stamp_to_ns(m.header.stamp),
                                                                time.perf_counter()), 100)
            js_pub = probe.publisher('/joint_states', JointState, depth=100)
            od_pub = probe.publisher('/odom', Odometry, depth=100)
            ok = probe.spin_until(lambda: js_pub.get_subscription_count() > 0
                                  and probe.node.count_publishers('/zmp') > 0, 30.0)
            if not ok:
                raise RuntimeError('zmp_observer did not come up')
            times = []
            for k, s in enumerate(samples):
                t_ns = (k + 1) * 1_000_000
                js, od = _messages(s, t_ns)
                t0 = time.perf_counter()
                js_pub.publish(js)
                od_pub.publish(od)
                if not probe.spin_until(lambda t_ns=t_ns: t_ns in got, 5.0):
                    raise RuntimeError(f'no /zmp for {t_ns} ns')
                times.append(got[t_ns] - t0)
        finally:
            probe.close()
    return _stats(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='bench_zmp_observer',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--steps', type=int, default=3000, help='samples per row (default 3000)')
    parser.add_argument('--dds', action='store_true',
                        help='also time the node as a separate process over DDS')
    args = parser.parse_args(argv)
    import tempfile

    from zmp_mm_control.launch import DomainLease
    print(f'zmp_observer benchmark: {args.steps} samples per row', flush=True)
    rows = bench_core(args.steps)
    with DomainLease() as lease:
        rows['ZmpObserverNode (in-process, per state)'] = bench_node_in_process(
            args.steps, lease.domain_id)
        if args.dds:
            with tempfile.TemporaryDirectory() as tmp:
                rows['ZmpObserverNode over DDS (state -> /zmp)'] = bench_dds(
                    min(args.steps, 2000), lease.domain_id, tmp)
    width = max(len(k) for k in rows)
    print(f"{'row':<{width}}  median [us]  p99 [us]")
    for name, (median, p99) in rows.items():
        print(f'{name:<{width}}  {median:11.1f}  {p99:8.1f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
