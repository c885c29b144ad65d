"""demo: the paper's run end to end. For now: the plant in realtime mode holding the robot
still (braked, no controller yet) for a few seconds of sim time, with progress and a clean stop.

    scripts/demo                  # 5 s of sim time
    scripts/demo --duration 2 --scenario none

Runs on a ROS domain of its own (leased, printed), localhost discovery; the node logs go to
``--log-dir`` (default: a new temp directory). Progress (sim time of the total, real-time
factor) comes from ``/clock`` and ``/plant/status`` read by a probe node in this process.
Exit status: 0 when the run completed and the robot stood; 1 if it tipped or a node failed;
2 on bad options; 130 when interrupted (Ctrl-C), after stopping every process.
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import tempfile
import time
from pathlib import Path

from zmp_mm_control.launch import DomainLease, ProcessGraph


class _Watcher:
    """A probe node in this process: newest /clock, newest /plant/status, first and newest
    /ground_truth/ee_pose (how still the robot was held)."""

    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from zmp_mm_control.nodes._common import CLOCK_QOS, STATE_QOS
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id, args=[])
        self.node = rclpy.create_node('demo_watcher', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_ns = None
        self.first = self.last = None     # (sim ns, wall s) of the first / newest tick
        self.status: dict | None = None
        self.ee_first = self.ee_last = None
        self.node.create_subscription(Clock, 'clock', self._on_clock, CLOCK_QOS)
        self.node.create_subscription(DiagnosticArray, 'plant/status', self._on_status, 10)
        self.node.create_subscription(PoseStamped, 'ground_truth/ee_pose', self._on_ee,
                                      STATE_QOS)

    def _on_clock(self, msg) -> None:
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if self.sim_ns is None or ns > self.sim_ns:
            now = time.monotonic()
            if self.first is None:
                self.first = (ns, now)
            self.last = (ns, now)
        self.sim_ns = ns

    def real_time_factor(self) -> float:
        """Sim time / wall time between the first and the newest /clock seen [-]."""
        if self.first is None or self.last[1] <= self.first[1]:
            return float('nan')
        return (self.last[0] - self.first[0]) * 1e-9 / (self.last[1] - self.first[1])

    def _on_status(self, msg) -> None:
        if msg.status:
            self.status = {kv.key: kv.value for kv in msg.status[0].values}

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


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='scripts/demo', description=__doc__.split('\n\n')[0],
                                 epilog=__doc__.split('\n\n', 2)[2],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--duration', type=float, default=5.0, metavar='S',
                    help='sim time to run [s] (default 5)')
    ap.add_argument('--scenario', default='paper',
                    help="scenario for the plant conditions (name or path; 'none'); "
                         'default: paper')
    ap.add_argument('--log-dir', default=None, metavar='DIR',
                    help='where node logs go (default: a new temp directory)')
    ap.add_argument('--gui', action='store_true', help='PyBullet GUI (needs a display)')
    return ap


def _progress(sim_s: float, total: float, rtf: str, tty: bool) -> None:
    line = f'  sim time {sim_s:6.2f} / {total:.2f} s   real-time factor {rtf}'
    if tty:
        print('\r' + line, end='', flush=True)
    else:
        print(line, flush=True)


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration > 0):
        print('scripts/demo: --duration must be > 0 [s]', file=sys.stderr)
        return 2
    scenario = ''
    if args.scenario.lower() not in ('none', ''):
        from zmp_mm_control.paths import scenario_path
        try:
            scenario = str(scenario_path(args.scenario))
        except FileNotFoundError as exc:
            print(f'scripts/demo: {exc}', file=sys.stderr)
            return 2
    log_dir = Path(args.log_dir) if args.log_dir else Path(tempfile.mkdtemp(prefix='zmp_demo_'))
    interrupted = {'sig': None}

    def on_signal(signum, _frame):
        interrupted['sig'] = signum
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    tty = sys.stdout.isatty()
    wall_limit = 60.0 + 10.0 * args.duration     # [s] never hang, even on a loaded machine
    with DomainLease() as lease:
        print(f'demo: plant in realtime mode holding the robot still (braked) for '
              f'{args.duration:g} s of sim time; scenario {args.scenario}; '
              f'ROS_DOMAIN_ID={lease.domain_id}; logs in {log_dir}', flush=True)
        graph = ProcessGraph(lease.domain_id, log_dir)
        watcher = _Watcher(lease.domain_id)
        failure = None
        t_start = time.monotonic()
        last_print = 0.0
        try:
            graph.start('plant', params={'mode': 'realtime', 'duration': args.duration,
                                         'scenario': scenario, 'gui': args.gui})
            while True:
                watcher.spin(0.1)
                st = watcher.status
                if interrupted['sig'] is not None:
                    failure = 'interrupted'
                    break
                if graph.dead():
                    node = graph.dead()[0]
                    failure = (f'{node.name} exited with status {node.popen.returncode}; its '
                               f'log:\n{node.log_text()[-2000:]}')
                    break
                if time.monotonic() - t_start > wall_limit:
                    failure = f'no end after {wall_limit:.0f} s of wall time'
                    break
                now = time.monotonic()
                if watcher.sim_ns is not None and (now - last_print >= (0.2 if tty else 1.0)):
                    _progress(watcher.sim_ns * 1e-9, args.duration,
                              st['real_time_factor'] if st else '-', tty)
                    last_print = now
                if st and st.get('finished') == 'true':
                    break
            if failure is None:
                watcher.spin(0.3)        # the final status and pose
        finally:
            codes = graph.stop(timeout=5.0)
            watcher.close()
        if tty:
            print()
    st = watcher.status or {}
    bad_exit = {n: c for n, c in codes.items() if c not in (0, None)}
    if failure is None and bad_exit:
        failure = f'unclean stop: {bad_exit}'
    if failure == 'interrupted':
        sim = watcher.sim_ns * 1e-9 if watcher.sim_ns is not None else 0.0
        print(f'demo: interrupted at {sim:.2f} s of sim time; every process stopped '
              f'({", ".join(f"{n} exit {c}" for n, c in codes.items())})', file=sys.stderr)
        return 130
    if failure is not None:
        print(f'demo: FAILED: {failure}', file=sys.stderr)
        return 1
    drift = (math.dist(watcher.ee_first, watcher.ee_last) * 1e3
             if watcher.ee_first and watcher.ee_last else float('nan'))
    tipped = st.get('tipped') == 'true'
    print(f"demo: {'TIPPED' if tipped else 'not tipped'}; {st.get('steps', '?')} steps, "
          f"{float(st.get('sim_time', 'nan')):.3f} s of sim time; real-time factor "
          f"{watcher.real_time_factor():.2f}; end-effector moved "
          f"{drift:.2f} mm; tilt {float(st.get('tilt', 'nan')):.4f} rad; commands "
          f"{st.get('commands_accepted', '?')} (robot braked); stopped cleanly", flush=True)
    return 1 if tipped else 0


if __name__ == '__main__':
    sys.exit(main())
