"""Closed-loop speed: the floor (no ROS) vs all nodes composed vs separate processes, side by side.

    .venv/bin/python bench/bench_loop.py [--duration 5] [--only floor,composed,separate]
        [--executor lean|single|events] [--profile DIR]
    scripts/bench loop [-- --duration 10]

The paper scenario's plant conditions (initial arm pose, default model errors), lockstep at
1 kHz physics and control, the end-effector holding its start pose with the stability
controller and the ZMP observer on (every tick does the same work as during the paper's motion:
the plant steps, the observer, the controller and the stability controller all run; no goal is
sent, so the three runs do exactly the same ticks), for ``--duration`` seconds of sim time:

- (a) floor: ``sim.closed_loop.ClosedLoop`` (core + PyBullet in one plain Python loop);
- (b) composed: ``nodes/composed.py``, every node in one process, one executor;
- (c) separate: one process per node (what ``scripts/start`` runs).

Printed: real-time factor (sim time / wall time between the plant's first step and its last)
of each, the ratios of wall time per tick (b)/(a) and (c)/(a), the CPU time per tick of all the
run's processes and its ratio to the floor's (the figure to read when other jobs load the
machine: it does not count time spent waiting for a core), per-node step times (median,
p99 over ticks of the node's whole callback time for a tick, from ``ZMP_TIMING_DIR``
instrumentation: ``ros/profiling.CallbackTiming``) and the CPU share of each process (utime +
stime from /proc/<pid>/stat over the same wall interval, in % of one core), and the wall time of
one ``publish()`` of each per-tick topic (median, mean; the same instrumentation: across
processes Fast DDS delivers inside the call, so this is what a hop costs). ``--profile DIR``
also writes a cProfile of every node process (``ZMP_PROFILE``) and prints the top entries
(profiling slows everything: do not read RTFs from a profiled run).

These machines are shared and noisy: figures, not assertions; read medians and ratios.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from a checkout

CLK_TCK = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float:
    """utime + stime of `pid` [s] (its threads included), nan if it is gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def run_floor(duration: float) -> dict:
    from zmp_mm_control.core.stability import StabilityGains
    from zmp_mm_control.core.trajectory import hold
    from zmp_mm_control.sim.closed_loop import ClosedLoop
    from zmp_mm_control.sim.scenario import load_scenario
    scenario = load_scenario('paper')
    loop = ClosedLoop(scenario.initial_arm_positions, scenario.model_errors,
                      stability=StabilityGains(), base_xy_yaw=scenario.initial_base_pose)
    try:
        start = loop.start_sample()
        held = hold(start.position, start.quaternion)
        loop.run(held, 0.05)                         # warm-up (first-call costs)
        steps = int(round(duration / loop.dt))
        cpu0, t0 = time.process_time(), time.perf_counter()
        loop.run(held, duration)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - cpu0
    finally:
        loop.close()
    return {'name': 'floor', 'wall': wall, 'sim': steps * 1e-3, 'rtf': steps * 1e-3 / wall,
            'cpu': {'floor (this process)': cpu / wall}, 'steps': {}}


class _Status:
    """/plant/status watcher in this process: (wall, sim time, steps, finished) samples."""

    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id, args=[])
        self.node = rclpy.create_node('bench_loop_watcher', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.samples = []
        self.last: dict = {}            # the newest status's key/values
        self.brakes = 0                 # watchdog brakes begun
        self._braking = None
        self.node.create_subscription(DiagnosticArray, 'plant/status', self._on_status, 10)

    def _on_status(self, msg) -> None:
        v = {kv.key: kv.value for kv in msg.status[0].values}
        self.samples.append((time.monotonic(), float(v['sim_time']), int(v['steps']),
                             v['finished'] == 'true'))
        self.last = v
        if v['braking'] == 'true' and self._braking == 'false' and 'watchdog' in \
                v['braking_reason']:
            self.brakes += 1
        self._braking = v['braking']

    def spin_once(self) -> None:
        self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def run_graph(composed: bool, duration: float, work: Path, profile: Path | None,
              timeout: float, realtime: bool = False) -> dict:
    from zmp_mm_control.graph import RT_PRIORITY, GraphOptions, start_graph
    from zmp_mm_control.launch import DomainLease, ProcessGraph
    name = ('realtime_' if realtime else '') + ('composed' if composed else 'separate')
    timing_dir = work / f'timing_{name}'
    os.environ['ZMP_TIMING_DIR'] = str(timing_dir)
    if profile is not None:
        profile.mkdir(parents=True, exist_ok=True)
        os.environ['ZMP_PROFILE'] = str(profile / f'{name}_{{pid}}.prof')
    try:
        with DomainLease() as lease:
            watcher = _Status(lease.domain_id)
            graph = ProcessGraph(lease.domain_id, work / f'logs_{name}')
            try:
                start_graph(graph, GraphOptions(scenario='paper', duration=duration,
                                                composed=composed, realtime=realtime,
                                                rt_priority=RT_PRIORITY))
                pids = {n: p.pid for n, p in graph.nodes.items()}
                first = last = None
                cpu0 = cpu1 = None
                deadline = time.monotonic() + timeout
                while time.monotonic() < deadline and not graph.dead():
                    watcher.spin_once()
                    if not watcher.samples:
                        continue
                    wall, sim, steps, finished = watcher.samples[-1]
                    if first is None and steps > 0:
                        first = watcher.samples[-1]
                        cpu0 = {n: cpu_seconds(p) for n, p in pids.items()}
                    if finished:
                        last = watcher.samples[-1]
                        cpu1 = {n: cpu_seconds(p) for n, p in pids.items()}
                        break
                if last is None:
                    dead = {n.name: n.log_text()[-1500:] for n in graph.dead()}
                    raise RuntimeError(f'{name}: the plant did not finish {duration} s of sim '
                                       f'time in {timeout} s; dead: {dead}')
            finally:
                graph.stop(timeout=10.0)
                watcher.close()
    finally:
        os.environ.pop('ZMP_TIMING_DIR', None)
        os.environ.pop('ZMP_PROFILE', None)
    wall = last[0] - first[0]
    sim = last[1] - first[1]
    steps, publishes = {}, {}
    for path in sorted(timing_dir.glob('*.npz')):
        data = np.load(path)
        us = data['us']
        if len(us):
            steps[path.stem] = (float(np.median(us)), float(np.percentile(us, 99)), len(us))
        for topic, n, med, mean in zip(data['publish_topics'], data['publish_count'],
                                       data['publish_median_us'], data['publish_mean_us'],
                                       strict=True):
            if n >= steps.get(path.stem, (0, 0, 0))[2] // 2:      # the per-tick topics
                publishes[(path.stem, str(topic))] = (float(med), float(mean), int(n))
    status = watcher.last
    realtime_figures = ({'brakes': watcher.brakes,
                         'late': int(status.get('late_commands', 0)),
                         'accepted': int(status.get('commands_accepted', 0)),
                         'overruns': int(status.get('overruns', 0)),
                         'age': tuple(float(status.get(f'command_age_ms_{k}', 'nan'))
                                      for k in ('median', 'p99', 'max'))}
                        if realtime else None)
    return {'name': name, 'wall': wall, 'sim': sim, 'rtf': sim / wall,
            'cpu': {n: (cpu1[n] - cpu0[n]) / wall for n in pids}, 'steps': steps,
            'publishes': publishes, 'realtime': realtime_figures}


def print_profiles(profile: Path, top: int = 25) -> None:
    import io
    import pstats
    for path in sorted(profile.glob('*.prof')):
        out = io.StringIO()
        stats = pstats.Stats(str(path), stream=out)
        stats.sort_stats('tottime').print_stats(top)
        print(f'--- profile {path.name} (top {top} by own time) ---')
        text = out.getvalue()
        print(text[text.find('ncalls'):] if 'ncalls' in text else text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench/bench_loop.py', description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=5.0, metavar='S',
                    help='sim time of each run [s] (default 5)')
    ap.add_argument('--only', default='floor,composed,separate,realtime,realtime_composed',
                    help='comma-separated subset of floor,composed,separate,realtime '
                         '(separate processes, the plant on the wall clock at factor 1.0),'
                         'realtime_composed')
    ap.add_argument('--executor', choices=('lean', 'single', 'events'), default=None,
                    help='executor of the node processes (env ZMP_EXECUTOR / '
                         'ZMP_COMPOSED_EXECUTOR; default: the nodes\' own)')
    ap.add_argument('--profile', default=None, metavar='DIR',
                    help='cProfile every node process into DIR and print the top entries')
    ap.add_argument('--timeout', type=float, default=600.0, metavar='S',
                    help='wall-time limit of each ROS run [s]')
    args = ap.parse_args(argv)
    which = [w.strip() for w in args.only.split(',') if w.strip()]
    if args.executor:
        os.environ['ZMP_EXECUTOR'] = os.environ['ZMP_COMPOSED_EXECUTOR'] = args.executor
    work = Path(tempfile.mkdtemp(prefix='bench_loop_'))
    profile = Path(args.profile) if args.profile else None
    print(f'closed loop, paper scenario, lockstep 1 kHz, {args.duration:g} s of sim time; '
          f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; work dir {work}',
          flush=True)
    results = {}
    for w in which:
        if w == 'floor':
            results[w] = run_floor(args.duration)
        elif w in ('composed', 'separate', 'realtime', 'realtime_composed'):
            results[w] = run_graph(w.endswith('composed'), args.duration, work, profile,
                                   args.timeout, realtime=w.startswith('realtime'))
        else:
            print(f'unknown run {w!r}', file=sys.stderr)
            return 2
        r = results[w]
        print(f'  {w:<9} {r["sim"]:.2f} s sim in {r["wall"]:.2f} s wall: real-time factor '
              f'{r["rtf"]:.3f}', flush=True)

    print('\n| run | real-time factor | wall per tick [us] | vs floor (wall) | CPU per tick [us] '
          '| vs floor (CPU) |')
    print('|---|---|---|---|---|---|')
    floor = results.get('floor')
    labels = {'floor': '(a) floor: core + PyBullet, no ROS', 'composed': '(b) composed, one '
              'process', 'separate': '(c) separate processes',
              'realtime': '(d) realtime at 1.0, separate', 'realtime_composed':
              '(e) realtime at 1.0, composed'}
    for w, r in results.items():
        per_tick = r['wall'] / r['sim'] * 1e3   # [us] per 1 ms tick
        ratio = f'{(1 / r["rtf"]) / (1 / floor["rtf"]):.2f}x' if floor else '-'
        cpu_tick = sum(r['cpu'].values()) * per_tick     # [us CPU] per tick, all processes
        cpu_ratio = (f'{cpu_tick / (sum(floor["cpu"].values()) / floor["rtf"] * 1e3):.2f}x'
                     if floor else '-')
        print(f'| {labels[w]} | {r["rtf"]:.3f} | {per_tick:.0f} | {ratio} | {cpu_tick:.0f} | '
              f'{cpu_ratio} |')
    rt = {w: r['realtime'] for w, r in results.items() if r.get('realtime')}
    if rt:
        print('\nrealtime (the plant steps at 1 kHz, publishes the state every 4 ms; a tick '
              'below is one controller answer): watchdog brakes, commands late (after the next '
              'state), command age at the plant [ms]')
        print('| run | watchdog brakes | late / accepted | age median | p99 | max | overruns |')
        print('|---|---|---|---|---|---|---|')
        for w, f in rt.items():
            share = f['late'] / f['accepted'] * 100 if f['accepted'] else float('nan')
            print(f"| {w} | {f['brakes']} | {f['late']} / {f['accepted']} ({share:.1f} %) | "
                  f"{f['age'][0]:.1f} | {f['age'][1]:.1f} | {f['age'][2]:.1f} | "
                  f"{f['overruns']} |")
    print('\nper-node step time: the node\'s callbacks for one tick, summed [us]')
    print('| run | node | median | p99 | ticks |')
    print('|---|---|---|---|---|')
    for w, r in results.items():
        for node, (med, p99, n) in r['steps'].items():
            print(f'| {w} | {node} | {med:.0f} | {p99:.0f} | {n} |')
    print('\nwall time of one publish() of the per-tick topics [us] (Fast DDS delivers to '
          'the readers inside it)')
    print('| run | node | topic | median | mean |')
    print('|---|---|---|---|---|')
    for w, r in results.items():
        for (node, topic), (med, mean, _) in r.get('publishes', {}).items():
            print(f'| {w} | {node} | {topic} | {med:.0f} | {mean:.0f} |')
        if r.get('publishes'):
            total = sum(mean for med, mean, _ in r['publishes'].values())
            print(f'| {w} | all | per tick, summed | | {total:.0f} |')
    print('\nCPU share over the run [% of one core]')
    print('| run | process | CPU |')
    print('|---|---|---|')
    for w, r in results.items():
        for proc, share in r['cpu'].items():
            print(f'| {w} | {proc} | {share * 100:.0f} % |')
        if len(r['cpu']) > 1:
            print(f'| {w} | total | {sum(r["cpu"].values()) * 100:.0f} % |')
    if profile is not None:
        print_profiles(profile)
    return 0


if __name__ == '__main__':
    sys.exit(main())
