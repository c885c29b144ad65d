"""Plant benchmark: World step time, the node's per-step overhead, and its real-time factor.

    .venv/bin/python bench/bench_plant.py [--steps N] [--seconds S]
    scripts/bench plant [-- --steps N]

Rows (medians and p99 over the steps; these machines are shared and noisy, read ratios):
- ``World.step``: the bare PyBullet world (zero torques), in this process.
- ``PlantNode step (in-process)``: the node's command callback (validation, World.step, the
  five state messages) called directly, same process, no DDS delivery: the overhead of the
  node over the bare World is the difference of the medians.
- ``realtime, target 1``: the plant as a separate process, no commands (braked); RTF = sim time
  advanced / wall time, read from ``/clock``.
- ``realtime, target 50``: as fast as its wall timer allows.
- ``lockstep + responder``: the plant as a separate process answered by a minimal in-process
  responder (zero torques stamped with each state's stamp): one DDS round trip per step.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time

import numpy as np

DT = 1e-3   # [s] the plant's default step
WARM_UP = 1.0   # [s wall] of each process row before timing starts


def _stats(samples_s) -> tuple[float, float]:
    a = np.asarray(samples_s) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99))


def bench_world(steps: int) -> dict:
    from zmp_mm_control.paths import urdf_path
    from zmp_mm_control.sim.model_errors import ModelErrors, apply_model_errors
    from zmp_mm_control.sim.world import PlantConfig, World
    world = World(apply_model_errors(urdf_path().read_text(), ModelErrors.default()),
                  PlantConfig())
    world.reset()
    zero = np.zeros(9)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        world.step(zero)
        times.append(time.perf_counter() - t0)
    world.close()
    return dict(zip(('median_us', 'p99_us'), _stats(times), strict=True))


def bench_node_in_process(steps: int, domain_id: int) -> dict:
    import rclpy
    from rclpy.context import Context
    from rclpy.logging import LoggingSeverity
    from sensor_msgs.msg import JointState

    from zmp_mm_control.core.model import JOINT_NAMES
    from zmp_mm_control.nodes.plant import PlantNode
    from zmp_mm_control.ros.common import ns_to_stamp
    context = Context()
    rclpy.init(context=context, domain_id=domain_id, args=[])
    try:
        node = PlantNode('bench_plant', context=context)
        node.get_logger().set_level(LoggingSeverity.ERROR)   # e.g. 'tipped': zero torques
        cmd = JointState(name=list(JOINT_NAMES), effort=[0.0] * 9)
        times = []
        for _ in range(steps):
            cmd.header.stamp = ns_to_stamp(node.sim_time_ns)
            t0 = time.perf_counter()
            node._on_command(cmd)
            times.append(time.perf_counter() - t0)
        assert node.steps == steps, node.steps
        world_med = float(np.median(node._world_us[:node._timing_n]))
        node.close()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    med, p99 = _stats(times)
    return dict(median_us=med, p99_us=p99, world_median_us=world_med)


class _Probe:
    """A minimal rclpy node in this process: /clock reader and, optionally, a lockstep responder."""

    def __init__(self, domain_id: int, respond: bool):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        from zmp_mm_control.core.model import JOINT_NAMES
        from zmp_mm_control.ros.common import CLOCK_QOS, STATE_QOS, stamp_to_ns
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id, args=[])
        self.node = rclpy.create_node('bench_responder', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_ns = -1
        self.first: tuple[int, float] | None = None   # (sim ns, wall s) of the first new tick
        self._stamp_to_ns = stamp_to_ns
        self.status: dict = {}
        self.node.create_subscription(Clock, 'clock', self._on_clock, CLOCK_QOS)
        self.node.create_subscription(DiagnosticArray, 'plant/status', self._on_status, 10)
        if respond:
            self.pub = self.node.create_publisher(JointState, 'joint_commands', STATE_QOS)
            self.cmd = JointState(name=list(JOINT_NAMES), effort=[0.0] * 9)
            self._answered = -1
            self.node.create_subscription(JointState, 'joint_states', self._on_state,
                                          STATE_QOS)

    def _on_clock(self, msg) -> None:
        ns = self._stamp_to_ns(msg.clock)
        if ns > self.sim_ns:
            self.sim_ns = ns
            if self.first is None:
                self.first = (ns, time.monotonic())

    def _on_status(self, msg) -> None:
        if msg.status:
            self.status = {kv.key: kv.value for kv in msg.status[0].values}

    def _on_state(self, msg) -> None:
        ns = self._stamp_to_ns(msg.header.stamp)
        if ns == self._answered:          # a re-published state: answered already
            return
        self._answered = ns
        self.cmd.header.stamp = msg.header.stamp
        self.pub.publish(self.cmd)

    def spin_until_sim(self, sim_s: float, wall_timeout: float) -> tuple[float, float]:
        """Spin until the sim time passed `sim_s` [s] beyond the first tick; (sim, wall) [s]."""
        deadline = time.monotonic() + wall_timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if self.first is not None and (self.sim_ns - self.first[0]) * 1e-9 >= sim_s:
                break
        if self.first is None:
            return 0.0, 0.0
        return (self.sim_ns - self.first[0]) * 1e-9, time.monotonic() - self.first[1]

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def bench_process(mode: str, seconds: float, realtime_factor: float = 1.0) -> dict:
    """The plant as its own process; RTF over `seconds` [s] of wall time at most."""
    from zmp_mm_control.launch import DomainLease, ProcessGraph
    with DomainLease() as lease, tempfile.TemporaryDirectory(prefix='bench_plant_') as logs:
        probe = _Probe(lease.domain_id, respond=(mode == 'lockstep'))
        graph = ProcessGraph(lease.domain_id, logs)
        try:
            graph.start('plant', params={'mode': mode, 'realtime_factor': realtime_factor})
            # Wait for the plant to come up (first /clock), then measure.
            probe.spin_until_sim(0.0, 30.0)
            probe.spin_until_sim(1e9, WARM_UP)     # discovery and first-call costs: not timed
            probe.first = None
            overruns0 = int(probe.status.get('overruns', 0))
            sim, wall = probe.spin_until_sim(seconds * realtime_factor * 10, seconds)
            overruns = int(probe.status.get('overruns', 0)) - overruns0
            log = graph.nodes['plant'].log_text()
        finally:
            graph.stop(timeout=5.0)
            probe.close()
    if wall <= 0:
        raise RuntimeError(f'plant did not run; its log:\n{log}')
    return dict(sim_s=sim, wall_s=wall, rtf=sim / wall, step_us=wall / max(sim / DT, 1) * 1e6,
                overruns=overruns)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='bench_plant', description=__doc__.split('\n')[0])
    parser.add_argument('--steps', type=int, default=3000,
                        help='steps for the World and in-process rows (default 3000)')
    parser.add_argument('--seconds', type=float, default=3.0,
                        help='wall time [s] of each process row (default 3)')
    args = parser.parse_args(argv)
    from zmp_mm_control.launch import DomainLease

    print(f'plant benchmark: {args.steps} steps in-process, {args.seconds:g} s per process row '
          f'(dt = {DT * 1e3:g} ms)', flush=True)
    world = bench_world(args.steps)
    with DomainLease() as lease:
        node = bench_node_in_process(args.steps, lease.domain_id)
    rows = [
        ('World.step (bare, zero torque)', f"{world['median_us']:8.1f}", f"{world['p99_us']:8.1f}",
         f"{DT * 1e6 / world['median_us']:7.2f}", 'upper bound on RTF'),
        ('PlantNode step (in-process)', f"{node['median_us']:8.1f}", f"{node['p99_us']:8.1f}",
         f"{DT * 1e6 / node['median_us']:7.2f}",
         f"overhead {node['median_us'] - node['world_median_us']:.1f} us over its World.step "
         f"({node['world_median_us']:.1f} us)"),
    ]
    for label, mode, factor in (('realtime, target 1 (braked)', 'realtime', 1.0),
                                ('realtime, target 50 (braked)', 'realtime', 50.0),
                                ('lockstep + in-process responder', 'lockstep', 1.0)):
        r = bench_process(mode, args.seconds, factor)
        rows.append((label, f"{r['step_us']:8.1f}", '       -', f"{r['rtf']:7.2f}",
                     f"{r['sim_s']:.2f} s sim in {r['wall_s']:.2f} s wall"
                     + (f", {r['overruns']} overruns" if mode == 'realtime' else '')))
    header = ('case', 'med [us]', 'p99 [us]', '    RTF', 'notes')
    width = max(len(r[0]) for r in rows + [header])
    print()
    print(f'{header[0]:<{width}}  {header[1]:>8}  {header[2]:>8}  {header[3]}  {header[4]}')
    print('-' * (width + 40))
    for r in rows:
        print(f'{r[0]:<{width}}  {r[1]}  {r[2]}  {r[3]}  {r[4]}')
    print('\nmed for the process rows = wall time per step (1 / rate); RTF = sim time / wall time.')
    return 0


if __name__ == '__main__':
    sys.exit(main())
