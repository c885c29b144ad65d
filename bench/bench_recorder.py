"""Recorder throughput and loss: prints figures, asserts nothing (machines are shared and noisy).

    .venv/bin/python bench/bench_recorder.py [--ticks 3000] [--repeat 3]

1. burst: the traffic node publishes TICKS ticks of 9 topics as fast as it can (publisher depth =
   TICKS, so DDS drops nothing); throughput = messages / (wall time until the recorder's
   /recorder/status counts them all), for drain=64 (default) and drain=0.
2. 1 kHz: 9 topics at 1 kHz (publishers depth 100, as the plant): messages lost.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402

from zmp_mm_control.launch import DomainLease, ProcessGraph  # noqa: E402
from zmp_mm_control.testing import RosProbe  # noqa: E402


def _counts(probe):
    msgs = probe.messages.get('/recorder/status', [])
    if not msgs:
        return {}
    return {kv.key[6:]: int(kv.value) for kv in msgs[-1].status[0].values
            if kv.key.startswith('count ')}


def run(ticks: int, rate: float, depth: int, drain: int, tmp: Path) -> dict:
    with DomainLease() as lease:
        probe = RosProbe(lease.domain_id, 'bench_probe')
        probe.subscribe('/recorder/status', DiagnosticArray)
        graph = ProcessGraph(lease.domain_id, tmp / 'logs')
        try:
            graph.start('recorder', params={
                'output': str(tmp / f'bag_{drain}_{rate}_{time.monotonic_ns()}'),
                'status_period': 0.02, 'discovery_period': 0.1, 'drain': drain,
                'use_sim_time': True})
            traffic = graph.start('zmp_mm_control.testing.traffic', params={
                'count': ticks, 'rate': rate, 'depth': depth, 'linger': 60.0})
            while 'TRAFFIC_DONE' not in traffic.log_text():
                probe.spin_for(0.01)
            line = [x for x in traffic.log_text().splitlines() if x.startswith('TRAFFIC_DONE')][0]
            done = json.loads(line.split(' ', 1)[1])
            published = done['counts']
            t_pub_end = time.monotonic()
            start = t_pub_end - done['elapsed']
            probe.spin_until(lambda: all(_counts(probe).get(t, 0) >= n
                                         for t, n in published.items()), 20)
            t_rec = time.monotonic()
            probe.spin_for(1.0)
            got = _counts(probe)
        finally:
            graph.stop()
            probe.close()
    total = sum(published.values())
    lost = sum(max(0, n - got.get(t, 0)) for t, n in published.items())
    return {'published': total, 'lost': lost, 'publish_s': done['elapsed'],
            'record_s': t_rec - start, 'throughput': total / (t_rec - start)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--ticks', type=int, default=3000)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for drain in (64, 0):
            runs = [run(args.ticks, 0.0, args.ticks, drain, tmp) for _ in range(args.repeat)]
            print(f'burst drain={drain}: {runs[0]["published"]} msgs, median throughput '
                  f'{statistics.median(r["throughput"] for r in runs):.0f} msg/s '
                  '(publisher '
                  f'{statistics.median(r["published"] / r["publish_s"] for r in runs):.0f}'
                  f' msg/s), lost {[r["lost"] for r in runs]}')
        runs = [run(2000, 1000.0, 100, 64, tmp) for _ in range(args.repeat)]
        print(f'1 kHz x 9 topics + /clock, publisher depth 100: {runs[0]["published"]} msgs per '
              f'run, lost {[r["lost"] for r in runs]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
