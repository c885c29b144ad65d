"""demo: the paper's run end to end, through the real node graph, recorded and analysed.

    scripts/demo                          # the paper's 30 s run (lockstep), bag + report
    scripts/demo --no-stability           # the paper's ablation: base follows the feed-forward
    scripts/demo --scenario tipover --no-stability
    scripts/demo --duration 5 --output /tmp/run1
    scripts/demo --composed               # every node in one process (faster, same results)

Starts plant, ZMP observer, trajectory generator, controller and recorder as separate
processes (``--composed``: all in one process, one executor) on a ROS domain of its own
(leased, printed; localhost discovery), sends the scenario's goal (as scripts/send_goal
does), shows progress (sim time of the total, real-time factor), stops every process cleanly
once the goal has ended (plus one second) or ``--duration`` of sim time has passed, then
analyses the bag (scripts/analyse): the metric table beside the paper's numbers, the figures,
an HTML report. It prints where they are.
Exit status: 0 when the run completed and the robot stood; 1 if it tipped, the goal was not
accepted or a node failed; 2 on bad options; 130 when interrupted (Ctrl-C), after stopping
every process.
"""
from __future__ import annotations

import argparse
import math
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from zmp_mm_control.cli.watch import GraphWatcher
from zmp_mm_control.graph import COMPOSED, RT_PRIORITY, GraphOptions, start_graph
from zmp_mm_control.launch import DomainLease, ProcessGraph, ros_environment
from zmp_mm_control.view import view_url

TAIL = 1.0    # [s sim time] recorded after the goal ends


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='scripts/demo', description=__doc__.split('\n\n')[0],
                                 epilog=__doc__.split('\n\n', 2)[2],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--scenario', default='paper',
                    help='scenario: a name under config/scenarios/ or a path (default: paper)')
    ap.add_argument('--output', default=None, metavar='DIR',
                    help='where the bag, logs, figures and report go (default: '
                         'output/<date>_<scenario>)')
    ap.add_argument('--duration', type=float, default=None, metavar='S',
                    help='stop after this much sim time [s] (default: the goal plus 1 s)')
    ap.add_argument('--settle', type=float, default=0.0, metavar='S',
                    help='hold this long [s sim time] before the goal is sent (default: 0, '
                         'as soon as the graph is up: the controller starts a goal from rest '
                         'only once the ZMP has settled at ZMP_des, speed_scaling.settle_*)')
    ap.add_argument('--no-stability', action='store_true',
                    help="stability controller off: the base follows the reference's "
                         'feed-forward only (eqs. 28-30 without the ZMP terms)')
    ap.add_argument('--no-dob', action='store_true',
                    help='the stability controller is fed the classic ZMP (eqs. 9-10) instead '
                         'of the DOB-corrected one')
    ap.add_argument('--no-shaping', action='store_true',
                    help="the paper's eqs. 28-30 as published: the base follows eq. 30's "
                         'feed-forward acceleration instead of the accelerations that hold the '
                         'ZMP at ZMP_des (docs/zmp.md, "ZMP shaping")')
    ap.add_argument('--realtime', action='store_true',
                    help='the plant steps on the wall clock (default: lockstep, deterministic)')
    ap.add_argument('--composed', action='store_true',
                    help='every node in one process with one executor (same topics, same '
                         'results, faster; zmp_mm_control/nodes/composed.py)')
    ap.add_argument('--gui', action='store_true', help='PyBullet GUI (needs a display)')
    ap.add_argument('--no-analysis', action='store_true', help='record only')
    ap.add_argument('--respawn', action='store_true',
                    help='restart a controller, ZMP observer or trajectory generator that exits '
                         '(as scripts/start --respawn); without it such an exit ends the run')
    ap.add_argument('--view', action='store_true', help='live 3D view for the Foxglove app '
                    '(nodes/viewer.py, docs/view.md)')
    ap.add_argument('--view-port', type=int, default=8765, metavar='PORT',
                    help='WebSocket port of --view (default 8765)')
    return ap


def _progress(sim_s: float, total: float | None, rtf: float, tty: bool) -> None:
    of = f' / {total:.1f}' if total else ''
    line = f'  sim time {sim_s:6.2f}{of} s   real-time factor {rtf:.2f}'
    print(('\r' + line) if tty else line, end='' if tty else '\n', flush=True)


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    from zmp_mm_control.paths import scenario_path
    try:
        scenario = scenario_path(args.scenario)
    except FileNotFoundError as exc:
        print(f'scripts/demo: {exc}', file=sys.stderr)
        return 2
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        print('scripts/demo: --duration must be > 0 [s]', file=sys.stderr)
        return 2
    if not (math.isfinite(args.settle) and args.settle >= 0):
        print('scripts/demo: --settle must be >= 0 [s]', file=sys.stderr)
        return 2
    stamp = datetime.now().strftime('%Y-%m-%d_%H-%M-%S')
    tags = ''.join(t for t, on in (('_nostab', args.no_stability), ('_nodob', args.no_dob),
                                   ('_noshaping', args.no_shaping)) if on)
    out = Path(args.output) if args.output else Path('output') / f'{stamp}_{scenario.stem}{tags}'
    bag = out / 'bag'
    if bag.exists():
        print(f'scripts/demo: {bag} exists; choose another --output', file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    interrupted = {'sig': None}

    def on_signal(signum, _frame):
        interrupted['sig'] = signum
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    tty = sys.stdout.isatty()
    options = GraphOptions(scenario=str(scenario), realtime=args.realtime, gui=args.gui,
                           stability=not args.no_stability, dob=not args.no_dob,
                           zmp_shaping=not args.no_shaping,
                           record=str(bag), composed=args.composed, view=args.view,
                           view_port=args.view_port, rt_priority=RT_PRIORITY)
    failure, total, goal_end = None, args.duration, None
    with DomainLease() as lease:
        print(f'demo: scenario {scenario.stem}, stability {"off" if args.no_stability else "on"}'
              f', ZMP {"classic" if args.no_dob else "DOB-corrected"}, '
              f'base {"eqs. 28-30" if args.no_shaping else "ZMP shaping"}, '
              f'{"realtime" if args.realtime else "lockstep"}'
              f'{", composed in one process" if args.composed else ""}; '
              f'ROS_DOMAIN_ID={lease.domain_id}; output {out}', flush=True)
        graph = ProcessGraph(lease.domain_id, out / 'logs')
        watcher = GraphWatcher(lease.domain_id)
        sender = None
        wall_start = time.monotonic()
        last_print = 0.0
        try:
            from zmp_mm_control.cli.start import Supervisor
            specs = start_graph(graph, options)
            supervisor = Supervisor(graph, specs, args.respawn, args.realtime)
            for name, node in graph.nodes.items():
                supervisor.started(COMPOSED if args.composed else name, node)
            if args.view:
                print(f'demo: live view: Foxglove app -> Open connection -> '
                      f'{view_url(args.view_port)}', flush=True)
            while failure is None:
                watcher.spin(0.1)
                now = time.monotonic()
                if interrupted['sig'] is not None:
                    failure = 'interrupted'
                elif supervisor.check():      # the plant (or the composed process) exited
                    failure = 'the plant exited (its log above)'
                elif supervisor.exited and not args.respawn:
                    # the run cannot complete: lockstep waits for the node, realtime brakes
                    failure = 'a node exited (its log above); --respawn restarts it'
                elif (sender is None and watcher.references > 200 and watcher.sim_ns is not None
                      and watcher.sim_ns >= args.settle * 1e9):
                    sender = subprocess.Popen(
                        [sys.executable, '-m', 'zmp_mm_control.cli.send_goal', str(scenario)],
                        env=ros_environment(lease.domain_id), stdout=subprocess.PIPE,
                        stderr=subprocess.STDOUT, text=True)
                elif sender is None and now - wall_start > 120:
                    failure = 'the trajectory generator published no reference in 120 s'
                if sender is not None and sender.poll() is not None and total is None:
                    text = sender.stdout.read()
                    print('  ' + text.strip().replace('\n', '\n  '), flush=True)
                    if sender.returncode != 0:
                        failure = f'the goal was not accepted (send_goal exit {sender.returncode})'
                    total = -1.0      # known once the status says when it ends
                traj = watcher.trajectory or {}
                if goal_end is None and traj.get('state') in ('succeeded', 'aborted'):
                    goal_end = watcher.sim_ns * 1e-9
                sim = watcher.sim_ns * 1e-9 if watcher.sim_ns is not None else 0.0
                limit = args.duration if args.duration else (
                    goal_end + TAIL if goal_end is not None else None)
                if limit is not None and sim >= limit:
                    break
                if (watcher.status or {}).get('tipped') == 'true' and goal_end is None:
                    goal_end = sim          # record a moment of the fall, then stop
                if watcher.sim_ns is not None and now - last_print >= (0.2 if tty else 2.0):
                    _progress(sim, args.duration, watcher.real_time_factor(), tty)
                    last_print = now
            watcher.spin(0.3)
        finally:
            if sender is not None and sender.poll() is None:
                sender.kill()
            codes = graph.stop(timeout=10.0)
            watcher.close()
        if tty:
            print()
    st = watcher.status or {}
    bad_exit = {n: c for n, c in codes.items() if c not in (0, None)}
    if failure == 'interrupted':
        print(f'demo: interrupted; every process stopped ({bad_exit or "clean"}); partial bag '
              f'in {bag}', file=sys.stderr)
        return 130
    if failure is not None:
        print(f'demo: FAILED: {failure}', file=sys.stderr)
        return 1
    tipped = st.get('tipped') == 'true'
    traj = watcher.trajectory or {}
    print(f"demo: goal {traj.get('state', '?')}; robot {'TIPPED' if tipped else 'upright'}; "
          f"{float(st.get('sim_time', 'nan')):.2f} s of sim time at real-time factor "
          f"{watcher.real_time_factor():.2f}; processes stopped "
          f"{'cleanly' if not bad_exit else bad_exit}", flush=True)
    if not args.no_analysis:
        from zmp_mm_control.cli import analyse
        code = analyse.main([str(bag), '--output', str(out / 'analysis')]
                            + (['--no-shaping'] if args.no_shaping else []))
        if code != 0:
            print(f'demo: analysis failed (exit {code})', file=sys.stderr)
            return 1
    print(f'demo: bag {bag} (opens in Foxglove); logs {out / "logs"}; analysis '
          f'{out / "analysis"}', flush=True)
    print('demo: Foxglove layout config/foxglove/zmp_mm_control.json (Layouts > Import)')
    return 1 if tipped else 0


if __name__ == '__main__':
    sys.exit(main())
