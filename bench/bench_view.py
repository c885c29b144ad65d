"""Live view cost: the lockstep graph with and without the viewer, side by side in one run.

    .venv/bin/python bench/bench_view.py [--duration 6] [--skip 2] [--pairs 2] [--composed]
        [--no-client]
    scripts/bench view [-- --pairs 3]

The paper scenario's plant conditions, lockstep at 1 kHz, separate processes (``--composed``:
the other nodes in one process; the viewer is always a process of its own), the end-effector
holding its start pose (every tick does the same work; no goal), ``--duration`` seconds of sim
time per run. The runs alternate, without the viewer then with it, ``--pairs`` times, so both
see the same load of this shared machine. "With" means ``GraphOptions(view=True)`` and a
Foxglove protocol client (``view/client.py``, what the Foxglove app does) connected and
subscribed to every channel (``--no-client``: the viewer runs but nobody watches).

Printed per run: the real-time factor (sim time / wall time from the plant's /plant/status,
over the window from ``--skip`` s of sim time to the end: by then the viewer is up and the
client receives frames), the viewer's CPU share [% of one core] and the frames per second the
client received on /view/robot; then the median real-time factor with and without and the
ratio of the medians (the brief's target: within 10 %).

These machines are shared and noisy: figures, not assertions; read medians and ratios.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_loop import _Status, cpu_seconds  # noqa: E402  (bench/bench_loop.py)


def wait_for_url(node, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and node.alive():
        found = re.search(r'live view at ws://\S+:(\d+)', node.log_text())
        if found:
            return f'ws://127.0.0.1:{found.group(1)}'
        time.sleep(0.05)
    raise RuntimeError(f'the viewer printed no URL:\n{node.log_text()[-2000:]}')


class GraphRun:
    """One lockstep graph on a domain of its own, with or without the viewer, and its window."""

    def __init__(self, view: bool, client: bool, composed: bool, duration: float, skip: float,
                 work: Path, name: str, policy: str | None = None):
        from zmp_mm_control.graph import GraphOptions, start_graph
        from zmp_mm_control.launch import DomainLease, ProcessGraph
        self.view, self.client, self.skip, self.name = view, client, skip, name
        self.fox = None
        self.first = self.last = self.cpu0 = self.cpu1 = None
        self.frames0 = 0
        self.lease = DomainLease()
        self.watcher = _Status(self.lease.domain_id)
        self.graph = ProcessGraph(self.lease.domain_id, work / f'logs_{name}')
        viewer = {'port': 0, **({} if policy is None else {'cpu_policy': policy})}
        start_graph(self.graph, GraphOptions(scenario='paper', duration=duration,
                                             composed=composed, view=view,
                                             extra={'viewer': viewer} if view else {}))

    def connect(self, timeout: float) -> None:
        from zmp_mm_control.view.client import FoxgloveClient
        if self.view and self.client:
            self.fox = FoxgloveClient(wait_for_url(self.graph.nodes['viewer'], timeout),
                                      decode=False).start()

    def _frames(self) -> int:
        return self.fox.counts.get('/view/robot', 0) if self.fox else 0

    def poll(self) -> bool:
        """Spin the status watcher once; True when the run is over (finished or a node died)."""
        if self.graph.dead():
            return True
        self.watcher.spin_once()
        if not self.watcher.samples:
            return False
        sample = self.watcher.samples[-1]
        receiving = self.fox is None or self._frames() > 0
        if self.first is None and sample[1] >= self.skip and receiving:
            self.first = sample
            self.cpu0 = {n: cpu_seconds(p.pid) for n, p in self.graph.nodes.items()}
            self.frames0 = self._frames()
        if sample[3] and self.last is None:
            self.last = sample
            self.cpu1 = {n: cpu_seconds(p.pid) for n, p in self.graph.nodes.items()}
        return self.last is not None

    def close(self) -> None:
        if self.fox is not None:
            self.fox.stop()
        self.graph.stop(timeout=10.0)
        self.watcher.close()
        self.lease.release()

    def result(self) -> dict:
        if self.last is None or self.first is None or self.last is self.first:
            dead = {n.name: n.log_text()[-1500:] for n in self.graph.dead()}
            raise RuntimeError(f'{self.name}: no measuring window (first {self.first}, last '
                               f'{self.last}); dead: {dead}')
        if self.fox is not None and self.fox.error is not None:
            raise RuntimeError(f'{self.name}: Foxglove client failed: {self.fox.error!r}')
        wall = self.last[0] - self.first[0]
        sim = self.last[1] - self.first[1]
        cpu = {n: self.cpu1[n] - self.cpu0[n] for n in self.cpu0}
        graph_cpu = sum(c for n, c in cpu.items() if n != 'viewer')
        return {'name': self.name, 'view': self.view, 'wall': wall, 'sim': sim,
                'rtf': sim / wall,
                'graph_cpu_tick': graph_cpu / sim * 1e3,           # [us CPU] per 1 ms tick
                'viewer_cpu': cpu['viewer'] / wall if self.view else float('nan'),
                'fps': ((self._frames() - self.frames0) / wall if self.fox is not None
                        else float('nan'))}


def run_pair(concurrent: bool, client: bool, composed: bool, duration: float, skip: float,
             work: Path, timeout: float, index: int, policy: str | None) -> list[dict]:
    """Without then with the viewer, one after the other, or (`concurrent`) both at once."""
    results = []
    order = [(False, True)] if concurrent else [(False,), (True,)]
    for views in order:
        runs = []
        try:
            for view in views:
                runs.append(GraphRun(view, client, composed, duration, skip, work,
                                     f'{"view" if view else "plain"}_{index}', policy))
            for r in runs:
                r.connect(timeout)
            deadline = time.monotonic() + timeout
            pending = list(runs)
            while pending and time.monotonic() < deadline:
                pending = [r for r in pending if not r.poll()]
        finally:
            for r in runs:
                r.close()
        results += [r.result() for r in runs]
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench/bench_view.py', description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=6.0, metavar='S',
                    help='sim time of each run [s] (default 6)')
    ap.add_argument('--skip', type=float, default=2.0, metavar='S',
                    help='sim time before the measuring window [s] (default 2)')
    ap.add_argument('--pairs', type=int, default=3, metavar='N',
                    help='runs without and with the viewer, alternating (default 3 of each)')
    ap.add_argument('--composed', action='store_true',
                    help='the other nodes composed in one process (default: separate)')
    ap.add_argument('--concurrent', action='store_true',
                    help='run each pair at the same time, on two domains (the same load for '
                         'both; the viewer\'s own CPU then weighs on both graphs)')
    ap.add_argument('--no-client', action='store_true',
                    help='no Foxglove client connected to the viewer')
    ap.add_argument('--cpu-policy', choices=('idle', 'normal'), default=None,
                    help="the viewer's cpu_policy parameter (default: the node's, idle)")
    ap.add_argument('--timeout', type=float, default=600.0, metavar='S',
                    help='wall-time limit of each run [s]')
    args = ap.parse_args(argv)
    if not 0 <= args.skip < args.duration or args.pairs < 1:
        ap.error('need 0 <= --skip < --duration and --pairs >= 1')
    work = Path(tempfile.mkdtemp(prefix='bench_view_'))
    print(f'live view cost: paper scenario, lockstep 1 kHz, '
          f'{"composed" if args.composed else "separate processes"}, {args.duration:g} s of sim '
          f'time per run (measured from {args.skip:g} s), {args.pairs} pair(s), client '
          f'{"off" if args.no_client else "on"}, viewer cpu_policy '
          f'{args.cpu_policy or "default"}, pairs '
          f'{"at the same time" if args.concurrent else "one run after the other"}; '
          f'{os.cpu_count()} cores, load average '
          f'{os.getloadavg()[0]:.2f}; work dir {work}', flush=True)
    results = []
    for i in range(args.pairs):
        for r in run_pair(args.concurrent, not args.no_client, args.composed, args.duration,
                          args.skip, work, args.timeout, i, args.cpu_policy):
            view = r['view']
            results.append(r)
            extra = (f'; viewer CPU {r["viewer_cpu"] * 100:.0f} % of a core, client received '
                     f'{r["fps"]:.1f} frames/s of /view/robot' if view else '')
            print(f'  {"with" if view else "without":<7} viewer, run {i + 1}: {r["sim"]:.2f} s '
                  f'sim in {r["wall"]:.2f} s wall: real-time factor {r["rtf"]:.3f}, graph CPU '
                  f'{r["graph_cpu_tick"]:.0f} us per tick{extra}', flush=True)
    plain = [r['rtf'] for r in results if not r['view']]
    viewed = [r['rtf'] for r in results if r['view']]
    med_plain, med_view = statistics.median(plain), statistics.median(viewed)
    tick = {v: statistics.median(r['graph_cpu_tick'] for r in results if r['view'] == v)
            for v in (False, True)}
    print('\n| run | real-time factor (median) | runs | graph CPU per tick (median) | viewer CPU '
          '(median) | frames/s received (median) |')
    print('|---|---|---|---|---|---|')
    print(f'| without viewer | {med_plain:.3f} | {", ".join(f"{x:.3f}" for x in plain)} | '
          f'{tick[False]:.0f} us | - | - |')
    cpu = statistics.median(r['viewer_cpu'] for r in results if r['view'])
    fps = statistics.median(r['fps'] for r in results if r['view'])
    print(f'| with viewer | {med_view:.3f} | {", ".join(f"{x:.3f}" for x in viewed)} | '
          f'{tick[True]:.0f} us | {cpu * 100:.0f} % of a core | {fps:.1f} |')
    ratio = med_view / med_plain
    pair_ratios = [v / p for p, v in zip(plain, viewed, strict=False)]
    print(f'\nper pair, with / without: {", ".join(f"{x:.3f}" for x in pair_ratios)} (median '
          f'{statistics.median(pair_ratios):.3f})')
    print(f'\nreal-time factor with / without: {ratio:.3f} ({(ratio - 1) * 100:+.1f} %; target: '
          f'within 10 %); graph CPU per tick with / without: {tick[True] / tick[False]:.3f}; '
          f'load average now {os.getloadavg()[0]:.2f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
