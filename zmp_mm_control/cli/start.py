"""start: the node graph in the foreground, one process per node, until SIGINT (or SIGTERM).

    scripts/start                          # lockstep, the paper scenario's plant conditions
    scripts/send_goal paper                # (in another shell, same ROS_DOMAIN_ID)
    scripts/start --record bags/run1 --no-stability
    scripts/start --realtime --duration 10
    ROS_DOMAIN_ID=7 scripts/start --scenario tipover --log-dir /tmp/run1
    scripts/start --lease-domain           # a ROS domain no other graph on this machine holds
    scripts/start --composed               # every node in one process, one executor (faster)

Plant, ZMP observer, trajectory generator and controller (and the recorder with --record), as
``zmp_mm_control/graph.py`` defines them: every node gets its ``config/<node>.yaml`` and the
options below as parameter overrides. The domain is ``ROS_DOMAIN_ID`` (0 when unset, like ROS itself) unless
``--lease-domain``; discovery is localhost-only unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says
otherwise. Node output goes to ``LOG_DIR/<node>.log`` and is echoed here with the node's name.
If a node exits on its own, everything is stopped and the exit status is non-zero. With
``--composed`` the same nodes, parameters and topics run in one process (log ``composed.log``).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

from zmp_mm_control.graph import GraphOptions, node_specs, start_composed, start_spec
from zmp_mm_control.launch import DomainLease, ProcessGraph
from zmp_mm_control.view import view_url


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='scripts/start', description=__doc__.split('\n')[0],
                                 epilog=__doc__.split('\n\n', 2)[2],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--scenario', default='paper',
                    help="scenario for the plant conditions: a name under config/scenarios/ or "
                         "a path; 'none' for none (default: paper)")
    ap.add_argument('--no-stability', action='store_true',
                    help="stability controller off: the base follows the reference's "
                         'feed-forward only')
    ap.add_argument('--no-dob', action='store_true',
                    help='the stability controller is fed the classic ZMP (eqs. 9-10)')
    ap.add_argument('--no-shaping', action='store_true',
                    help="the paper's eqs. 28-30 as published instead of the ZMP shaping "
                         '(docs/zmp.md)')
    ap.add_argument('--record', default=None, metavar='DIR',
                    help='record every topic to a rosbag2 MCAP bag in DIR (must not exist)')
    ap.add_argument('--realtime', action='store_true',
                    help='the plant steps on the wall clock (default: lockstep)')
    ap.add_argument('--gui', action='store_true', help='PyBullet GUI (needs a display)')
    ap.add_argument('--duration', type=float, default=None, metavar='S',
                    help='the plant stops stepping at this sim time [s] (braked); '
                         'default: forever')
    ap.add_argument('--composed', action='store_true',
                    help='every node in one process with one executor (same topics, same '
                         'results, faster; zmp_mm_control/nodes/composed.py)')
    ap.add_argument('--log-dir', default=None, metavar='DIR',
                    help='where node logs go (default: a new directory under the temp dir)')
    ap.add_argument('--lease-domain', action='store_true',
                    help='use a ROS domain id no other graph on this machine holds (printed)')
    ap.add_argument('--quiet', action='store_true', help="do not echo the nodes' output")
    ap.add_argument('--view', action='store_true', help='live 3D view for the Foxglove app '
                    '(nodes/viewer.py, docs/view.md)')
    ap.add_argument('--view-port', type=int, default=8765, metavar='PORT',
                    help='WebSocket port of --view (default 8765)')
    return ap


class _LogFollower:
    """Echoes what the nodes write to their log files, each line prefixed with the node."""

    def __init__(self, graph: ProcessGraph):
        self.graph = graph
        self.offsets: dict[str, int] = {}

    def poll(self) -> None:
        for name, node in self.graph.nodes.items():
            try:
                with open(node.log_path, 'rb') as f:
                    f.seek(self.offsets.get(name, 0))
                    data = f.read()
            except OSError:
                continue
            end = data.rfind(b'\n') + 1      # whole lines only
            if end:
                self.offsets[name] = self.offsets.get(name, 0) + end
                for line in data[:end].decode(errors='replace').splitlines():
                    print(f'[{name}] {line}', flush=True)


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if args.scenario.lower() in ('none', ''):
        args.scenario = ''
    else:
        from zmp_mm_control.paths import scenario_path
        try:
            args.scenario = str(scenario_path(args.scenario))
        except FileNotFoundError as exc:
            print(f'scripts/start: {exc}', file=sys.stderr)
            return 2
    if args.duration is not None and not args.duration >= 0:
        print('scripts/start: --duration must be >= 0 [s]', file=sys.stderr)
        return 2

    lease = None
    if args.lease_domain:
        lease = DomainLease()
        domain_id = lease.domain_id
    else:
        raw = os.environ.get('ROS_DOMAIN_ID', '') or '0'
        try:
            domain_id = int(raw)
        except ValueError:
            print(f'scripts/start: ROS_DOMAIN_ID={raw!r} is not an integer', file=sys.stderr)
            return 2
    log_dir = Path(args.log_dir) if args.log_dir else Path(
        tempfile.mkdtemp(prefix='zmp_start_'))
    discovery = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    stop = {'signal': None}

    def on_signal(signum, _frame):
        stop['signal'] = signum
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    graph = ProcessGraph(domain_id, log_dir)
    follower = None if args.quiet else _LogFollower(graph)
    code = 0
    try:
        options = GraphOptions(scenario=args.scenario, realtime=args.realtime, gui=args.gui,
                               stability=not args.no_stability, dob=not args.no_dob,
                               zmp_shaping=not args.no_shaping, duration=args.duration, record=args.record,
                               composed=args.composed, view=args.view, view_port=args.view_port)
        specs = node_specs(options)
        if options.composed:
            node = start_composed(graph, specs)
            print(f'started {", ".join(s.executable for s in specs)} composed in one process '
                  f'(pid {node.pid})', flush=True)
        for spec in specs:
            shown = ' '.join(f'{k}:={v}' for k, v in spec.params.items())
            if options.composed:
                print(f'  {spec.executable}: {shown}', flush=True)
                continue
            node = start_spec(graph, spec)
            print(f'started {spec.executable} (pid {node.pid}) {shown}', flush=True)
        if args.view:
            print(f'live view: Foxglove app -> Open connection -> {view_url(args.view_port)}',
                  flush=True)
        print(f'ROS_DOMAIN_ID={domain_id} (discovery {discovery}); logs in {log_dir}; '
              'Ctrl-C stops everything', flush=True)
        while stop['signal'] is None:
            if follower:
                follower.poll()
            dead = graph.dead()
            if dead:
                for node in dead:
                    print(f'{node.name} exited with status {node.popen.returncode}; stopping '
                          f'the graph (log: {node.log_path})', file=sys.stderr, flush=True)
                code = 1
                break
            time.sleep(0.2)
    finally:
        codes = graph.stop(timeout=5.0)
        if follower:
            follower.poll()
        if lease is not None:
            lease.release()
    print('stopped: ' + ', '.join(f'{n} (exit {c})' for n, c in codes.items()), flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
