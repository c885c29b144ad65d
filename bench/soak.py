"""Soak: the recorded lockstep graph for minutes of sim time with goals back and forth.

    .venv/bin/python bench/soak.py                      # 10 min of sim time, composed process
    .venv/bin/python bench/soak.py --sim-minutes 3 --separate
    scripts/bench soak -- --sim-minutes 1               # the same through scripts/bench

What it runs: ``graph.py``'s graph for the paper scenario (plant, ZMP observer, trajectory
generator, controller, recorder) in lockstep on a ROS domain of its own, composed in one process
by default (``--separate``: one process per node), with the plant's ``duration`` set to the soak
length, so the run ends at exactly ``duration / dt`` steps. Goals move the tool back and forth
(``--distance`` along odom x, relative to where it is, built by ``cli/send_goal.py``'s
``build_goal_msg`` as ``scripts/send_goal --relative`` builds them), one after the other with
``--hold`` of sim time between them.

What it measures (sim time from the plant's /plant/status; memory from /proc; nothing timed
against the wall clock):
- every node process's RSS (``VmRSS`` of ``/proc/<pid>/status``) every ``--sample-period`` wall
  seconds: at the end of the warm-up, at the end, growth per sim minute (least-squares slope
  after the warm-up) and max;
- per-node step time over time: the plant's ``node_step_us`` (median of its last 1000 steps),
  the controller's ``step_time_us`` (one tick, every 0.1 s sim), the observer's
  ``step_time_us_median``: the median in the first and last window (``--window``, one minute by
  default) and the drift between them;
- the recorder: the bag's /joint_states against the plant's published states (``steps + 1``
  stamps, 0 .. steps ms): total messages, distinct stamps, stamps lost from the first recorded
  one to the end, gaps, order; the states published before the recorder had subscribed (it
  subscribes on discovery: the first few ms of a run) are counted apart (``startup``);
- goals: accepted, succeeded, anything else; the plant never tipped, never braked before the
  end (lockstep).

It prints progress every ``--progress-period`` wall seconds and a table at the end. Exit status
0 if nothing was lost, no goal failed and nothing tipped; 1 otherwise (the figures are printed
either way). ``run_soak()`` is what test/faults/test_soak_short.py calls.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import struct
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

DT_NS = 1_000_000


def rss_kb(pid: int) -> int | None:
    """VmRSS [kB] of `pid` from /proc/<pid>/status (None once it is gone)."""
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _values(arr) -> dict:
    return {kv.key: kv.value for kv in arr.status[0].values} if arr.status else {}


def _median(xs):
    return statistics.median(xs) if xs else float('nan')


def _slope(xs, ys) -> float:
    """Least-squares slope of ys over xs (nan with fewer than 2 points)."""
    n = len(xs)
    if n < 2:
        return float('nan')
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    if sxx == 0:
        return float('nan')
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx


@dataclass
class BagCheck:
    published_states: int = 0       # distinct /joint_states the plant published (steps + 1)
    messages: int = 0               # /joint_states messages in the bag (repeats included)
    distinct: int = 0               # distinct stamps in the bag
    missing: int = 0                # published stamps after the first recorded one, not in it
    startup: int = 0                # published stamps before the first recorded one
    gaps: int = 0                   # holes in the bag's stamp sequence
    out_of_order: int = 0           # a stamp older than the one before it (file order)
    first_ns: int | None = None
    last_ns: int | None = None
    missing_stamps: list = field(default_factory=list)   # [ns] the first few missing
    counts: dict = field(default_factory=dict)   # every topic's message count
    warnings: list = field(default_factory=list)

    @property
    def lost(self) -> int:
        return self.missing


def check_bag(bag: Path, steps: int) -> BagCheck:
    """The bag's /joint_states against the plant's states 0 .. steps (ms)."""
    from zmp_mm_control.bag.reader import BagReader
    reader = BagReader(bag)
    out = BagCheck(published_states=steps + 1)
    stamps = []
    unpack = struct.Struct('<iI').unpack_from
    for _, _, data, _ in reader.raw_messages(['/joint_states']):
        sec, nsec = unpack(data, 4)          # CDR: 4-byte header, then header.stamp
        stamps.append(sec * 1_000_000_000 + nsec)
    out.messages = len(stamps)
    out.out_of_order = sum(1 for a, b in zip(stamps, stamps[1:], strict=False) if b < a)
    distinct = sorted(set(stamps))
    out.distinct = len(distinct)
    if distinct:
        out.first_ns, out.last_ns = distinct[0], distinct[-1]
    expected = set(range(0, (steps + 1) * DT_NS, DT_NS))
    missing = sorted(expected - set(distinct))
    # The recorder subscribes to a topic once it has discovered its publisher: the states the
    # plant published before that are the start-up loss, counted apart from what the recorder
    # lost while it was recording.
    first = distinct[0] if distinct else 0
    out.startup = sum(1 for m in missing if m < first)
    missing = [m for m in missing if m >= first]
    out.missing = len(missing)
    out.missing_stamps = missing[:10]
    out.gaps = sum(1 for a, b in zip(distinct, distinct[1:], strict=False) if b - a != DT_NS)
    out.counts = reader.message_counts()
    out.warnings = list(reader.warnings)
    return out


@dataclass
class SoakResult:
    sim_seconds: float
    composed: bool
    wall_seconds: float = 0.0
    steps: int = 0
    goals_sent: int = 0
    goals_accepted: int = 0
    goals_succeeded: int = 0
    goals_other: list = field(default_factory=list)     # (goal_id, state, reason)
    tipped: bool = False
    braked: list = field(default_factory=list)          # braking reasons before the end
    max_tilt: float = 0.0
    rss: dict = field(default_factory=dict)             # process -> [(sim s, kB)]
    step_us: dict = field(default_factory=dict)         # node -> [(sim s, us)]
    bag: BagCheck | None = None
    dead: list = field(default_factory=list)
    warmup: float = 5.0
    window: float = 60.0

    # -- derived figures ---------------------------------------------------------------------
    def memory(self) -> dict:
        """process -> dict(start, end, growth, per_minute, max) [MB] after the warm-up."""
        out = {}
        for name, samples in self.rss.items():
            after = [(t, kb) for t, kb in samples if t >= self.warmup]
            if len(after) < 2:
                after = samples[-2:]
            if not after:
                continue
            t0, k0 = after[0]
            t1, k1 = after[-1]
            slope = _slope([t for t, _ in after], [kb for _, kb in after])   # kB per sim s
            out[name] = dict(first=samples[0][1] / 1024, start=k0 / 1024, end=k1 / 1024,
                             growth=(k1 - k0) / 1024, per_minute=slope * 60 / 1024,
                             max=max(kb for _, kb in samples) / 1024, t_start=t0, t_end=t1)
        return out

    def step_drift(self) -> dict:
        """node -> dict(first, last, drift) [us]: medians in the first / last window."""
        out = {}
        end = self.steps * DT_NS * 1e-9
        for name, samples in self.step_us.items():
            first = [us for t, us in samples if self.warmup <= t < self.warmup + self.window]
            last = [us for t, us in samples if t >= end - self.window]
            out[name] = dict(first=_median(first), last=_median(last),
                             drift=_median(last) - _median(first), n_first=len(first),
                             n_last=len(last))
        return out

    def ok(self) -> bool:
        return (self.bag is not None and self.bag.missing == 0 and self.bag.gaps == 0
                and self.bag.out_of_order == 0 and not self.tipped and not self.braked
                and not self.goals_other and self.goals_succeeded == self.goals_accepted
                and self.goals_accepted > 0 and not self.dead)

    def table(self) -> str:
        lines = [f'soak: {self.sim_seconds:.1f} s of sim time ({self.steps} steps) in '
                 f'{self.wall_seconds:.0f} s of wall time (real-time factor '
                 f'{self.sim_seconds / max(self.wall_seconds, 1e-9):.3f}), '
                 f"{'composed' if self.composed else 'separate processes'}, lockstep, "
                 f'warm-up {self.warmup:g} s, window {self.window:g} s',
                 '',
                 f"{'process':<22}{'RSS first':>10}{'warm':>9}{'end':>9}{'growth':>9}"
                 f"{'MB/min':>9}{'max':>9}   [MB; growth after the warm-up, slope per sim min]"]
        for name, m in self.memory().items():
            lines.append(f"{name:<22}{m['first']:>10.1f}{m['start']:>9.1f}{m['end']:>9.1f}"
                         f"{m['growth']:>+9.2f}{m['per_minute']:>+9.2f}{m['max']:>9.1f}")
        lines += ['', f"{'step time [us]':<22}{'first':>10}{'last':>9}{'drift':>9}"
                      f"{'samples':>12}   (medians in the first / last window)"]
        for name, d in self.step_drift().items():
            lines.append(f"{name:<22}{d['first']:>10.1f}{d['last']:>9.1f}{d['drift']:>+9.1f}"
                         f"{d['n_first']:>6}/{d['n_last']:<5}")
        b = self.bag
        if b is not None:
            lines += ['', f'/joint_states: plant published {b.published_states} states '
                          f'(0 .. {self.steps} ms); bag {b.messages} messages, {b.distinct} '
                          f'distinct stamps, lost {b.missing} '
                          f'{[m // DT_NS for m in b.missing_stamps]}, '
                          f'gaps {b.gaps}, out of order {b.out_of_order}; before the '
                          f'recorder subscribed (start-up): {b.startup}; bag total '
                          f'{sum(b.counts.values())} messages on {len(b.counts)} topics; '
                          f'warnings {len(b.warnings)}']
        lines += [f'goals: sent {self.goals_sent}, accepted {self.goals_accepted}, succeeded '
                  f'{self.goals_succeeded}, other {self.goals_other[:5]}',
                  f'plant: tipped {self.tipped}, braked before the end {self.braked[:3]}, max '
                  f'tilt {self.max_tilt:.5f} rad; dead processes {self.dead}',
                  f"verdict: {'OK' if self.ok() else 'NOT OK'}"]
        return '\n'.join(lines)

    def to_json(self) -> dict:
        d = asdict(self)
        d['memory'] = self.memory()
        d['step_drift'] = self.step_drift()
        d['ok'] = self.ok()
        return d


class _Soak:
    """The soak's own rclpy node: statuses, the current reference, goals."""

    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
        from trajectory_msgs.msg import MultiDOFJointTrajectory
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f'soak_{os.getpid()}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
                             durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
        self.plant: dict = {}
        self.controller: dict = {}
        self.observer: dict = {}
        self.recorder: dict = {}
        self.reference = None
        self.statuses: list[dict] = []
        self.on_plant = []
        self.on_controller = []
        sub = self.node.create_subscription
        sub(DiagnosticArray, '/plant/status', self._plant, reliable)
        sub(DiagnosticArray, '/controller/status', self._controller, reliable)
        sub(DiagnosticArray, '/zmp_observer/status', lambda m: self.observer.update(_values(m)),
            reliable)
        sub(DiagnosticArray, '/recorder/status', lambda m: self.recorder.update(_values(m)),
            QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
        sub(DiagnosticArray, '/trajectory_status', lambda m: self.statuses.append(_values(m)),
            latched)
        sub(MultiDOFJointTrajectory, '/reference', self._reference,
            QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
        self.goal_pub = self.node.create_publisher(MultiDOFJointTrajectory, '/goal_trajectory',
                                                   QoSProfile(depth=10, reliability=(
                                                       QoSReliabilityPolicy.RELIABLE)))

    def _plant(self, msg):
        v = _values(msg)
        self.plant = v
        for f in self.on_plant:
            f(v)

    def _controller(self, msg):
        v = _values(msg)
        v['_stamp_ns'] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.controller = v
        for f in self.on_controller:
            f(v)

    def _reference(self, msg):
        self.reference = msg

    def sim(self) -> float:
        return float(self.plant.get('sim_time') or 0.0)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(end - time.monotonic(), 0)))

    def spin_until(self, pred, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return pred()

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _goal(soak: _Soak, dx: float):
    """/goal_trajectory for the tool moved by dx [m] along odom x from the controller's
    /reference (scripts/send_goal --relative -w dx,0,0)."""
    from zmp_mm_control.cli.send_goal import GoalSpec, WaypointSpec, build_goal_msg
    tf = soak.reference.points[0].transforms[0]
    position = (tf.translation.x, tf.translation.y, tf.translation.z)
    orientation = (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w)
    spec = GoalSpec(waypoints=[WaypointSpec(position=(dx, 0.0, 0.0))], relative=True)
    return build_goal_msg(spec, position, orientation)


def run_soak(sim_seconds: float, composed: bool = True, distance: float = 0.2,
             hold: float = 0.3, sample_period: float = 1.0, warmup: float = 5.0,
             window: float = 60.0, progress_period: float = 30.0, bag_dir: Path | None = None,
             keep_bag: bool = False, scenario: str = 'paper', log=None,
             wall_timeout: float | None = None, settle: bool = False) -> SoakResult:
    """Run the soak (see the module docstring); returns the figures. `wall_timeout` [s]: give
    up (the result says so in ``dead``) if the run takes longer than that. `settle` False
    turns the controller's settle gate off: goals follow each other at once (with it each
    waits ~3-4 s of sim time for the base to come to rest)."""
    from zmp_mm_control.core.goal_validation import goal_digest
    from zmp_mm_control.graph import GraphOptions, start_graph
    from zmp_mm_control.launch import DomainLease, ProcessGraph
    from zmp_mm_control.nodes.trajectory_generator import goal_from_msg

    if log is None:
        def log(text):
            print(text, flush=True)

    steps_total = int(round(sim_seconds * 1e9)) // DT_NS
    result = SoakResult(sim_seconds=steps_total * DT_NS * 1e-9, composed=composed,
                        warmup=warmup, window=min(window, sim_seconds / 4))
    tmp = Path(tempfile.mkdtemp(prefix='soak_'))
    bag = Path(bag_dir) if bag_dir is not None else tmp / 'bag'
    t_wall0 = time.monotonic()
    with DomainLease() as lease:
        soak = _Soak(lease.domain_id)
        graph = ProcessGraph(lease.domain_id, tmp / 'logs')
        step_us = result.step_us
        for name in ('plant', 'controller', 'zmp_observer'):
            step_us[name] = []

        def on_controller(v):
            if v.get('step_time_us'):
                step_us['controller'].append((v['_stamp_ns'] * 1e-9, float(v['step_time_us'])))
        soak.on_controller.append(on_controller)

        def on_plant(v):
            if v.get('tipped') == 'true':
                result.tipped = True
            result.max_tilt = max(result.max_tilt, float(v.get('tilt') or 0.0))
            if v.get('braking') == 'true' and v.get('finished') != 'true':
                reason = v.get('braking_reason', '')
                if reason not in result.braked:
                    result.braked.append(reason)
        soak.on_plant.append(on_plant)
        try:
            options = GraphOptions(scenario=scenario, realtime=False, record=str(bag),
                                   composed=composed, duration=result.sim_seconds,
                                   extra={'recorder': {'status_period': 0.5},
                                          'controller': {} if settle else {
                                              'speed_scaling.settle_timeout': 0.0}})
            start_graph(graph, options)
            procs = dict(graph.nodes)
            for name in procs:
                result.rss[name] = []
            log(f'soak: {result.sim_seconds:g} s of sim time, '
                f"{'composed' if composed else 'separate'}; processes "
                + ', '.join(f'{n} (pid {p.pid})' for n, p in procs.items()) + f'; bag {bag}')
            if not soak.spin_until(lambda: soak.reference is not None and soak.plant, 120):
                raise RuntimeError('the graph did not come up (no /reference, /plant/status): '
                                   + '; '.join(p.log_text()[-500:] for p in procs.values()))

            next_sample = next_progress = time.monotonic()
            direction = 1.0
            goal = None          # (goal_id or None, digest, last_id)
            next_goal_sim = 0.0
            goal_est = 2.0       # [s sim] a goal's duration, from its accepted status
            finished_at = None

            def sample():
                t = soak.sim()
                for name, p in procs.items():
                    kb = rss_kb(p.pid)
                    if kb is not None:
                        result.rss[name].append((t, kb))
                if soak.plant.get('node_step_us'):
                    step_us['plant'].append((t, float(soak.plant['node_step_us'])))
                med = soak.observer.get('step_time_us_median')
                if med and med != 'nan':
                    step_us['zmp_observer'].append((t, float(med)))

            while True:
                soak.executor.spin_once(timeout_sec=0.05)
                now = time.monotonic()
                if now >= next_sample:
                    sample()
                    next_sample = now + sample_period
                dead = [n for n, p in procs.items() if not p.alive()]
                if dead:
                    result.dead = dead
                    log(f'soak: processes died: {dead}')
                    break
                if wall_timeout is not None and now - t_wall0 > wall_timeout:
                    result.dead = [f'wall timeout {wall_timeout:g} s at sim {soak.sim():.1f} s']
                    break
                t = soak.sim()
                if soak.plant.get('finished') == 'true':
                    if finished_at is None:
                        finished_at = now
                        sample()
                    if goal is None and now - finished_at > 2.0:
                        break
                if goal is not None:
                    goal_id, digest, last_id = goal
                    for s in soak.statuses:
                        gid = int(s.get('goal_id') or 0)
                        if goal_id is None and s.get('goal_digest') == digest and gid > last_id:
                            if s['state'] == 'rejected':
                                result.goals_other.append((gid, 'rejected', s.get('reason')))
                                goal = None
                                next_goal_sim = t + hold
                                break
                            goal_id = gid
                            result.goals_accepted += 1
                            if s.get('duration'):
                                goal_est = float(s['duration'])
                        if goal_id is not None and gid == goal_id and s['state'] in (
                                'succeeded', 'aborted', 'preempted'):
                            if s['state'] == 'succeeded':
                                result.goals_succeeded += 1
                            else:
                                result.goals_other.append((gid, s['state'], s.get('reason')))
                            goal = None
                            next_goal_sim = t + hold
                            direction = -direction
                            break
                    if goal is not None:
                        goal = (goal_id, digest, last_id)
                        if finished_at is not None and now - finished_at > 5.0:
                            result.goals_other.append((goal_id, 'unfinished at the end', ''))
                            break
                elif (finished_at is None and t >= next_goal_sim and not result.tipped
                      and len(result.goals_other) < 5
                      and t + goal_est + 0.5 < result.sim_seconds
                      and soak.goal_pub.get_subscription_count() > 0):
                    msg = _goal(soak, direction * distance)
                    last_id = max((int(s.get('goal_id') or 0) for s in soak.statuses), default=0)
                    goal = (None, goal_digest(goal_from_msg(msg)), last_id)
                    soak.goal_pub.publish(msg)
                    result.goals_sent += 1
                if now >= next_progress and progress_period > 0:
                    next_progress = now + progress_period
                    wall = now - t_wall0
                    rss = ', '.join(f'{n} {s[-1][1] / 1024:.0f}' for n, s in result.rss.items()
                                    if s)
                    log(f'  [{wall:6.0f} s wall] sim {t:7.1f} / {result.sim_seconds:g} s '
                        f'(rtf {float(soak.plant.get("real_time_factor") or 0):.2f}); goals '
                        f'{result.goals_succeeded} ok of {result.goals_sent}; RSS MB {rss}; '
                        f'recorder {soak.recorder.get("messages", "?")} msgs')
            result.steps = int(soak.plant.get('steps') or 0)
        finally:
            codes = graph.stop(timeout=20.0)
            soak.close()
        result.wall_seconds = time.monotonic() - t_wall0
        bad_exit = {n: c for n, c in codes.items() if c not in (0, -2)}
        if bad_exit:
            result.dead.append(f'exit codes {bad_exit}')
        if (bag / 'metadata.yaml').exists() or any(bag.glob('*.mcap')):
            log('soak: reading the bag ...')
            result.bag = check_bag(bag, result.steps)
    if not keep_bag:
        shutil.rmtree(bag, ignore_errors=True)
    shutil.rmtree(tmp, ignore_errors=True)
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog='bench/soak.py', description=__doc__.split('\n\n')[0],
        epilog='Figures in sim time; see the module docstring for what is measured.')
    p.add_argument('--sim-minutes', type=float, default=10.0,
                   help='sim time to run [min] (default: %(default)s)')
    p.add_argument('--separate', action='store_true',
                   help='one process per node (default: composed in one process)')
    p.add_argument('--distance', type=float, default=0.2,
                   help='tool move per goal, back and forth along odom x [m] (default: '
                        '%(default)s)')
    p.add_argument('--hold', type=float, default=0.3,
                   help='sim time between a goal ending and the next [s] (default: %(default)s)')
    p.add_argument('--warmup', type=float, default=5.0,
                   help='sim time left out of the memory growth and the first window [s] '
                        '(default: %(default)s)')
    p.add_argument('--window', type=float, default=60.0,
                   help='first / last window for the step time medians [s sim] (default: '
                        '%(default)s; at most a quarter of the run)')
    p.add_argument('--sample-period', type=float, default=2.0,
                   help='RSS and step time sampling period [s wall] (default: %(default)s)')
    p.add_argument('--progress-period', type=float, default=30.0,
                   help='progress line period [s wall], 0: none (default: %(default)s)')
    p.add_argument('--bag', type=Path, default=None,
                   help='record to this (new) bag folder and keep it (default: a temporary '
                        'folder, removed at the end)')
    p.add_argument('--scenario', default='paper', help='plant scenario (default: %(default)s)')
    p.add_argument('--settle', action='store_true',
                   help="keep the controller's settle gate (each goal then waits for the base "
                        'to come to rest; default: off, goals back to back)')
    p.add_argument('--json', type=Path, default=None, help='also write the figures as JSON')
    args = p.parse_args(argv)
    if args.sim_minutes <= 0:
        p.error('--sim-minutes must be > 0')
    result = run_soak(args.sim_minutes * 60.0, composed=not args.separate,
                      distance=args.distance, hold=args.hold, sample_period=args.sample_period,
                      warmup=args.warmup, window=args.window,
                      progress_period=args.progress_period, bag_dir=args.bag,
                      keep_bag=args.bag is not None, scenario=args.scenario,
                      settle=args.settle)
    print(result.table(), flush=True)
    if args.json:
        args.json.write_text(json.dumps(result.to_json(), indent=1, default=str))
    return 0 if result.ok() else 1


if __name__ == '__main__':
    sys.exit(main())
