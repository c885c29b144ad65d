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


def run(view: bool, client: bool, composed: bool, duration: float, skip: float, work: Path,
        timeout: float, index: int) -> dict:
    from zmp_mm_control.graph import GraphOptions, start_graph
    from zmp_mm_control.launch import DomainLease, ProcessGraph
    from zmp_mm_control.view.client import FoxgloveClient
    name = f'{"view" if view else "plain"}_{index}'
    watcher = fox = None
    with DomainLease() as lease:
        watcher = _Status(lease.domain_id)
        graph = ProcessGraph(lease.domain_id, work / f'logs_{name}')
        try:
            start_graph(graph, GraphOptions(scenario='paper', duration=duration,
                                            composed=composed, view=view,
                                            extra={'viewer': {'port': 0}} if view else {}))
            if view and client:
                fox = FoxgloveClient(wait_for_url(graph.nodes['viewer'], timeout),
                                     decode=False).start()
            first = last = None
            cpu0 = cpu1 = None
            frames0 = 0
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and not graph.dead():
                watcher.spin_once()
                if not watcher.samples:
                    continue
                sample = watcher.samples[-1]
                receiving = fox is None or fox.counts.get('/view/robot', 0) > 0
                if first is None and sample[1] >= skip and receiving:
                    first = sample
                    cpu0 = {n: cpu_seconds(p.pid) for n, p in graph.nodes.items()}
                    frames0 = fox.counts.get('/view/robot', 0) if fox else 0
                if sample[3]:
                    last = sample
                    cpu1 = {n: cpu_seconds(p.pid) for n, p in graph.nodes.items()}
                    break
            if last is None or first is None or last is first:
                dead = {n.name: n.log_text()[-1500:] for n in graph.dead()}
                raise RuntimeError(f'{name}: no measuring window (first {first}, last {last}) '
                                   f'in {timeout} s; dead: {dead}')
            frames = (fox.counts.get('/view/robot', 0) - frames0) if fox else 0
            if fox is not None and fox.error is not None:
                raise RuntimeError(f'{name}: Foxglove client failed: {fox.error!r}')
        finally:
            if fox is not None:
                fox.stop()
            graph.stop(timeout=10.0)
            watcher.close()
    wall = last[0] - first[0]
    sim = last[1] - first[1]
    cpu = {n: cpu1[n] - cpu0[n] for n in cpu0}
    graph_cpu = sum(c for n, c in cpu.items() if n != 'viewer')
    return {'name': name, 'view': view, 'wall': wall, 'sim': sim, 'rtf': sim / wall,
            'graph_cpu_tick': graph_cpu / sim * 1e3,           # [us CPU] per 1 ms tick
            'viewer_cpu': cpu['viewer'] / wall if view else float('nan'),
            'fps': frames / wall if fox is not None else float('nan')}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench/bench_view.py', description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=6.0, metavar='S',
                    help='sim time of each run [s] (default 6)')
    ap.add_argument('--skip', type=float, default=2.0, metavar='S',
                    help='sim time before the measuring window [s] (default 2)')
    ap.add_argument('--pairs', type=int, default=2, metavar='N',
                    help='runs without and with the viewer, alternating (default 2 of each)')
    ap.add_argument('--composed', action='store_true',
                    help='the other nodes composed in one process (default: separate)')
    ap.add_argument('--no-client', action='store_true',
                    help='no Foxglove client connected to the viewer')
    ap.add_argument('--timeout', type=float, default=600.0, metavar='S',
                    help='wall-time limit of each run [s]')
    args = ap.parse_args(argv)
    if not 0 <= args.skip < args.duration or args.pairs < 1:
        ap.error('need 0 <= --skip < --duration and --pairs >= 1')
    work = Path(tempfile.mkdtemp(prefix='bench_view_'))
    print(f'live view cost: paper scenario, lockstep 1 kHz, '
          f'{"composed" if args.composed else "separate processes"}, {args.duration:g} s of sim '
          f'time per run (measured from {args.skip:g} s), {args.pairs} pair(s), client '
          f'{"off" if args.no_client else "on"}; {os.cpu_count()} cores, load average '
          f'{os.getloadavg()[0]:.2f}; work dir {work}', flush=True)
    results = []
    for i in range(args.pairs):
        for view in (False, True):
            r = run(view, not args.no_client, args.composed, args.duration, args.skip, work,
                    args.timeout, i)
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
    print(f'\nreal-time factor with / without: {ratio:.3f} ({(ratio - 1) * 100:+.1f} %; target: '
          f'within 10 %); graph CPU per tick with / without: {tick[True] / tick[False]:.3f}; '
          f'load average now {os.getloadavg()[0]:.2f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
