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
options below as parameter overrides. The domain is ``ROS_DOMAIN_ID`` (0 when unset, like ROS
itself) unless ``--lease-domain``; discovery is localhost-only unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise. Node output goes to ``LOG_DIR/<node>.log``
and is echoed here with the node's name; every ``--progress`` seconds a line gives the sim
time, the real-time factor and the goal's state.

A node that exits is reported with its status and the tail of its log, and the others run on
(as with ``ros2 launch``): the plant brakes on its watchdog (realtime) or waits (lockstep), the
recorder keeps recording. ``--respawn`` starts a controller, ZMP observer or trajectory
generator that exited again with the same parameters (at most 5 times each); a respawned
controller takes over from hold (it does not resume a plan that started before it came up; the
generator reports that goal aborted). The
graph stops on Ctrl-C (SIGINT, SIGTERM), when the plant reaches ``--duration`` or when the
plant (``--composed``: the one process) exits; the exit status is non-zero if any node exited
on its own. With ``--composed`` the same nodes, parameters and topics run in one process (log
``composed.log``).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import yaml

from zmp_mm_control.graph import (
    COMPOSED,
    GRAPH_NODES,
    RESPAWNABLE,
    RT_PRIORITY,
    GraphOptions,
    NodeSpec,
    node_specs,
    start_composed,
    start_spec,
)
from zmp_mm_control.launch import DomainLease, NodeProcess, ProcessGraph
from zmp_mm_control.view import view_url

RESPAWN_LIMIT = 5       # respawns per node: a node that cannot start is not retried forever
TAIL_LINES = 12         # lines of a dead node's log shown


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
    ap.add_argument('--rt-priority', type=int, default=RT_PRIORITY, metavar='P',
                    help='realtime: the SCHED_FIFO priority (1-99) of the plant, the ZMP '
                         'observer and the controller, as ros2_control runs its loop; 0: '
                         'normal scheduling. Refused without an rtprio limit or CAP_SYS_NICE '
                         '(the nodes say so and run on) (default: %(default)s)')
    ap.add_argument('--gui', action='store_true', help='PyBullet GUI (needs a display)')
    ap.add_argument('--duration', type=float, default=None, metavar='S',
                    help='the plant stops stepping at this sim time [s] (braked) and the run '
                         'ends; default: until Ctrl-C')
    ap.add_argument('--realtime-factor', type=float, default=None, metavar='F',
                    help="realtime: sim time per wall time the plant aims at (the plant's "
                         'realtime_factor, default 1.0); its watchdog counts sim time')
    ap.add_argument('--param', action='append', default=[], metavar='NODE.NAME=VALUE',
                    type=_node_parameter,
                    help="a parameter of one node on top of its config/<node>.yaml, e.g. "
                         "plant.realtime_publish_period=0.001 (VALUE as YAML); repeatable")
    ap.add_argument('--respawn', action='store_true',
                    help='start a controller, ZMP observer or trajectory generator that exits '
                         'again (see below)')
    ap.add_argument('--progress', type=float, default=5.0, metavar='S',
                    help='a progress line every S seconds of wall time (sim time, real-time '
                         'factor, goal state); 0: none (default: 5)')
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


def _node_parameter(text: str) -> tuple[str, str, object]:
    """'NODE.NAME=VALUE' -> (node, name, value parsed as YAML)."""
    key, sep, value = text.partition('=')
    node, dot, name = key.partition('.')
    if not (sep and dot and node and name):
        raise argparse.ArgumentTypeError(f'{text!r}: expected NODE.NAME=VALUE, e.g. '
                                         'plant.realtime_publish_period=0.001')
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise argparse.ArgumentTypeError(f'{text!r}: VALUE is not YAML: {exc}') from None
    return node, name, parsed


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


class Supervisor:
    """Watches the graph's processes: reports one that exits, respawns it if asked, and says
    when the graph must stop (the plant, or the composed process, exited)."""

    def __init__(self, graph: ProcessGraph, specs: list[NodeSpec], respawn: bool,
                 realtime: bool):
        self.graph = graph
        self.specs = {s.executable: s for s in specs}
        self.respawn = respawn
        self.realtime = realtime
        self.current: dict[str, NodeProcess] = {}     # executable -> its running process
        self.respawns: dict[str, int] = {}
        self.exited = 0                               # processes that exited on their own

    def started(self, executable: str, node: NodeProcess) -> None:
        self.current[executable] = node

    def check(self) -> str | None:
        """Handle every process that exited since the last call; the reason to stop, or None."""
        for executable, node in list(self.current.items()):
            if node.alive():
                continue
            del self.current[executable]
            self.exited += 1
            code = node.popen.returncode
            tail = node.log_text().splitlines()[-TAIL_LINES:]
            print(f'[start] {node.name} (pid {node.pid}) exited with status {code}; the last '
                  f'lines of {node.log_path}:', file=sys.stderr, flush=True)
            for line in tail:
                print(f'[start]   | {line}', file=sys.stderr, flush=True)
            if executable in ('plant', COMPOSED):
                return f'{node.name} exited with status {code}'
            if executable == 'recorder':
                print('[start] the graph runs on without a recorder; the bag holds what was '
                      'flushed (scripts/bag repair closes it)', file=sys.stderr, flush=True)
            elif self.respawn and executable in RESPAWNABLE:
                self._respawn(executable)
            else:
                print(f'[start] the graph runs on without {executable}'
                      + (' (the plant brakes on its watchdog)' if self.realtime
                         and executable == 'controller' else '')
                      + ('' if self.respawn else '; --respawn restarts it'),
                      file=sys.stderr, flush=True)
        return None

    def _respawn(self, executable: str) -> None:
        n = self.respawns.get(executable, 0)
        if n >= RESPAWN_LIMIT:
            print(f'[start] {executable} exited {n + 1} times: not respawned again',
                  file=sys.stderr, flush=True)
            return
        restart = [executable]
        for name in restart:
            count = self.respawns[name] = self.respawns.get(name, 0) + 1
            spec = self.specs[name]
            node = self.graph.start(spec.executable, params=spec.params,
                                    params_files=spec.params_files,
                                    name=f'{name}_{count + 1}')
            self.current[name] = node
            print(f'[start] respawned {name} as {node.name} (pid {node.pid}, log '
                  f'{node.log_path})', file=sys.stderr, flush=True)


def _progress_line(watcher) -> str:
    if watcher.status is None:
        return '[start] waiting for the plant (no /plant/status yet)'
    sim = watcher.sim_ns * 1e-9 if watcher.sim_ns is not None else float('nan')
    status = watcher.status
    plant = ('tipped' if status.get('tipped') == 'true' else
             'braking' if status.get('braking') == 'true' else 'running')
    traj = watcher.trajectory or {}
    goal = (f"goal {traj.get('goal_id') or '-'} {traj.get('state')}" if traj.get('state')
            else 'no goal yet')
    return (f'[start] sim time {sim:.2f} s, real-time factor {watcher.real_time_factor():.2f}, '
            f'plant {plant}, {goal}')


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
    if not 0 <= args.rt_priority <= 99:
        print('scripts/start: --rt-priority must be in 0..99', file=sys.stderr)
        return 2
    if args.realtime_factor is not None and not (args.realtime_factor > 0
                                                 and args.realtime_factor < float('inf')):
        print('scripts/start: --realtime-factor must be a finite number > 0', file=sys.stderr)
        return 2
    if not args.progress >= 0:
        print('scripts/start: --progress must be >= 0 [s]', file=sys.stderr)
        return 2
    known = set(GRAPH_NODES)
    unknown = sorted({node for node, _, _ in args.param} - known)
    if unknown:
        print(f"scripts/start: --param names no node of the graph: {', '.join(unknown)} "
              f"(nodes: {', '.join(sorted(known))})", file=sys.stderr)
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
    watcher = None
    code = 0
    why = 'interrupted'
    try:
        extra: dict = {}
        for node, name, value in args.param:
            extra.setdefault(node, {})[name] = value
        if args.realtime_factor is not None:
            extra.setdefault('plant', {})['realtime_factor'] = float(args.realtime_factor)
        options = GraphOptions(scenario=args.scenario, realtime=args.realtime, gui=args.gui,
                               stability=not args.no_stability, dob=not args.no_dob,
                               zmp_shaping=not args.no_shaping, duration=args.duration,
                               record=args.record, composed=args.composed, extra=extra,
                               view=args.view, view_port=args.view_port,
                               rt_priority=args.rt_priority)
        specs = node_specs(options)
        supervisor = Supervisor(graph, specs, args.respawn, args.realtime)
        if options.composed:
            node = start_composed(graph, specs)
            supervisor.started(COMPOSED, node)
            print(f'started {", ".join(s.executable for s in specs)} composed in one process '
                  f'(pid {node.pid})', flush=True)
        for spec in specs:
            shown = ' '.join(f'{k}:={v}' for k, v in spec.params.items())
            if options.composed:
                print(f'  {spec.executable}: {shown}', flush=True)
                continue
            node = start_spec(graph, spec)
            supervisor.started(spec.executable, node)
            print(f'started {spec.executable} (pid {node.pid}) {shown}', flush=True)
        if args.view:
            print(f'live view: Foxglove app -> Open connection -> {view_url(args.view_port)}',
                  flush=True)
        print(f'ROS_DOMAIN_ID={domain_id} (discovery {discovery}); logs in {log_dir}; '
              'Ctrl-C stops everything', flush=True)
        from zmp_mm_control.cli.watch import GraphWatcher
        watcher = GraphWatcher(domain_id, name=f'start_watcher_{os.getpid()}', streams=False)
        last_progress = time.monotonic()
        while stop['signal'] is None:
            watcher.spin(0.2)
            if follower:
                follower.poll()
            reason = supervisor.check()
            if reason:
                why, code = reason, 1
                break
            if (watcher.status or {}).get('finished') == 'true':
                why = f'the plant reached --duration {args.duration:g} s'
                break
            now = time.monotonic()
            if args.progress and now - last_progress >= args.progress:
                print(_progress_line(watcher), flush=True)
                last_progress = now
        if supervisor.exited and code == 0:
            code = 1
    finally:
        if watcher is not None:
            watcher.close()
        codes = graph.stop(timeout=5.0)
        if follower:
            follower.poll()
        if lease is not None:
            lease.release()
    print(f'stopped ({why}): ' + ', '.join(f'{n} (exit {c})' for n, c in codes.items()),
          flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
