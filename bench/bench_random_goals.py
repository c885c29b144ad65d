"""Random-goal campaign: N seeded goals the generator accepts, in-process on every core; falls.

    scripts/bench random_goals -- --goals 200 --seed 1 [--ablation] [--workers 2]
        [--scheduler tcp://host:port] [--controller default|paper|no_stability]
        [--option KEY=VALUE ...] [--json PATH]
    .venv/bin/python bench/bench_random_goals.py --help

Goals come from ``zmp_mm_control.sim.campaign.draw_goal(seed, index)`` (limits up to 1 m/s and
3 m/s^2, 1-6 waypoints within 3 m of the start, orientations near the start's, random model
errors; every one accepted by the trajectory generator's own validation) and each runs in the
ClosedLoop: a 2 s hold, the goal, 2 s after its end, stopped once the plant reports tipped
(``run_goal``). Goals run on a dask.distributed cluster: by default a LocalCluster of
``--workers`` single-threaded worker processes (PyBullet and pinocchio hold the GIL, so threads
would not run in parallel); ``--scheduler`` sends them to a running scheduler instead (its
workers need this package installed).

Printed, per controller: falls (the plant's ``tipped``) and the goals that fell, outcomes
(``edge``: not tipped, but the true CoP reached the support polygon's edge; ``braked``: not
tipped, but the controller stopped tracking for its safe command), and
the distributions (median, p90, max) of the completion time over the unscaled plan duration and
of the tool position error (while accelerating, overall; against the reference the controller
tracked), and of the least true-CoP margin (min, p10, median). ``--ablation`` also runs the
paper's controller (eqs. 28-30 as published, no ZMP shaping, no speed scaling) and the
controller without stability on the same goals and prints the falls side by side.
docs/campaign.md has the figures. A whole campaign takes a while (a goal is its plan plus 4 s of
sim time at ~1.2-1.5x real time per core): use small ``--goals`` while developing.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from a checkout

#: sim.campaign.CONTROLLERS' names (not imported here: --help stays light)
ABLATION = ('default', 'paper', 'no_stability')


def parse_option(text: str) -> tuple[str, object]:
    """KEY=VALUE, the value read as YAML (numbers, true/false, lists)."""
    import yaml
    if '=' not in text:
        raise argparse.ArgumentTypeError(f'--option {text!r}: expected KEY=VALUE')
    key, value = text.split('=', 1)
    if not key.isidentifier():
        raise argparse.ArgumentTypeError(f'--option {text!r}: {key!r} is not a keyword name')
    return key, yaml.safe_load(value)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='bench_random_goals.py', description=__doc__.split('\n')[0],
        epilog='See docs/campaign.md.')
    p.add_argument('--goals', type=int, default=200, help='how many goals (default 200)')
    p.add_argument('--seed', type=int, default=1, help='campaign seed (default 1)')
    p.add_argument('--first', type=int, default=0,
                   help='index of the first goal (default 0): goals first .. first+N-1')
    p.add_argument('--controller', default='default', choices=ABLATION,
                   help='the controller preset (default: default; ignored with --ablation)')
    p.add_argument('--option', action='append', default=[], type=parse_option,
                   metavar='KEY=VALUE', help='an extra ClosedLoop keyword argument for every '
                   'controller run (repeatable; VALUE read as YAML)')
    p.add_argument('--ablation', action='store_true',
                   help=f'run {", ".join(ABLATION)} on the same goals')
    p.add_argument('--workers', type=int, default=2,
                   help='worker processes of the local cluster (default 2)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='a running dask scheduler (tcp://host:port) instead of a local cluster')
    p.add_argument('--anywhere', action='store_true',
                   help='waypoints anywhere within 3 m of the start (sides and behind too; '
                   'sim.campaign.ANYWHERE) instead of mostly ahead')
    p.add_argument('--disturbed', action='store_true',
                   help='half the goals pushed once (2-7.5 N s at the tool or 5-25 N s at the '
                   'base, any direction), a third handed 0.5-3 kg more at the tool, while they '
                   'run (sim.campaign.DISTURBED); the goals themselves stay the same')
    p.add_argument('--hold', type=float, default=2.0, help='hold before the goal [s] (2)')
    p.add_argument('--tail', type=float, default=2.0, help='run after the goal\'s end [s] (2)')
    p.add_argument('--json', type=Path, metavar='PATH',
                   help='also write every goal\'s result and the summaries here; each result '
                   'is also appended to PATH with the suffix .jsonl as it arrives')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


def _fmt(value: float, scale: float = 1.0, digits: int = 1) -> str:
    return 'n/a' if not math.isfinite(value) else f'{value * scale:.{digits}f}'


def print_summary(name: str, results: list, goals: dict) -> dict:
    from zmp_mm_control.sim.campaign import summarize
    s = summarize(results)
    fell = sorted((r for r in results if r.fell), key=lambda r: goals[r.goal].index)
    rtf = s['sim_time'] / max(s['wall_time'], 1e-9)
    print(f'\n--- controller {name}: {s["goals"]} goals, falls {s["falls"]}, outcomes '
          f'{dict(sorted(s["outcomes"].items()))}; {s["sim_time"]:.0f} s sim in '
          f'{s["wall_time"]:.0f} s of worker wall time (RTF {rtf:.2f})')
    rows = [('completion / unscaled plan [-]', s['completion_ratio'], 1.0, 3),
            ('tool error accelerating [mm]', s['max_error_accel'], 1e3, 1),
            ('tool error overall [mm]', s['max_error'], 1e3, 1)]
    print(f'{"":34}{"median":>10}{"p90":>10}{"max":>10}')
    for label, d, scale, digits in rows:
        print(f'{label:34}' + ''.join(f'{_fmt(d[k], scale, digits):>10}'
                                      for k in ('p50', 'p90', 'p100')))
    rf = s['retime_factor']
    print(f'{"re-timed (stability check): " + str(s["retimed"]) + " goals":34}'
          f'{"median":>10}{"p90":>10}{"max":>10}')
    print(f'{"  planned / asked acceleration [-]":34}' + ''.join(
        f'{_fmt(rf[k], 1.0, 3):>10}' for k in ('p50', 'p90', 'p100')))
    m = s['min_margin']
    print(f'{"":34}{"min":>10}{"p10":>10}{"median":>10}')
    print(f'{"least true-CoP margin [mm]":34}' + ''.join(
        f'{_fmt(m[k], 1e3, 1):>10}' for k in ('p0', 'p10', 'p50')))
    for r in fell:
        print(f'  fell at {r.tip_time:.2f} s (margin {_fmt(r.min_margin, 1e3)} mm): '
              f'{goals[r.goal].describe()}')
    for outcome, label in (('edge', 'on the edge (true CoP out, not tipped)'),
                           ('braked', 'braked (controller stopped tracking, not tipped)')):
        some = sorted((r for r in results if r.outcome == outcome),
                      key=lambda r: goals[r.goal].index)
        if some:
            print(f'  {label}: {", ".join(r.goal for r in some)}')
    for r in results:
        if r.outcome in ('error', 'rejected', 'aborted', 'unfinished'):
            print(f'  {r.outcome} {r.goal}: {r.detail}')
    return s


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.goals < 1 or args.workers < 1:
        print('--goals and --workers must be >= 1', file=sys.stderr)
        return 2
    from distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    from zmp_mm_control.sim.campaign import (
        ANYWHERE,
        DISTURBED,
        GoalRanges,
        RunOptions,
        controller_options,
        draw_goal,
        run_goal,
    )
    ranges = ANYWHERE if args.anywhere else GoalRanges()
    if args.disturbed:
        ranges = replace(ranges, **DISTURBED)
    controllers = ABLATION if args.ablation else (args.controller,)
    extra = dict(args.option)
    t0 = time.perf_counter()
    goals = {}
    for i in range(args.first, args.first + args.goals):
        g = draw_goal(args.seed, i, ranges)
        goals[g.name] = g
    redraws = sum(g.redraws for g in goals.values())
    durations = sorted(g.plan_duration for g in goals.values())
    print(f'{len(goals)} goals of seed {args.seed} drawn in {time.perf_counter() - t0:.1f} s; '
          f'{redraws} draws rejected by the generator\'s validation and drawn again; plan '
          f'durations {durations[0]:.1f} .. {durations[-1]:.1f} s (median '
          f'{durations[len(durations) // 2]:.1f} s)', flush=True)
    cluster = None
    if args.scheduler:
        client = Client(args.scheduler)
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    results = {c: [] for c in controllers}
    try:
        futures = []
        # the longest goals first: the last ones to finish are then short
        for g in sorted(goals.values(), key=lambda g: -g.plan_duration):
            for c in controllers:
                opts = RunOptions(hold=args.hold, tail=args.tail,
                                  controller_options={**controller_options(c), **extra})
                futures.append(client.submit(run_goal, g, opts, c, pure=False,
                                             key=f'{c}-{g.name}', priority=g.plan_duration))
        bar = tqdm(total=len(futures), unit='goal', disable=args.no_progress,
                   desc=f'{len(controllers)} controller(s)')
        falls = {c: 0 for c in controllers}
        stream = None
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            stream = args.json.with_suffix('.jsonl').open('w')
        for fut in as_completed(futures):
            r = fut.result()
            results[r.controller].append(r)
            falls[r.controller] += r.fell
            if stream is not None:     # a long run killed early keeps what it measured
                stream.write(json.dumps(r.as_dict(), default=float) + '\n')
                stream.flush()
            if r.outcome != 'ok':
                bar.write(f'{r.controller} {r.goal}: {r.outcome} (tip {_fmt(r.tip_time, 1, 2)} '
                          f's, margin {_fmt(r.min_margin, 1e3)} mm) {r.detail}'.rstrip())
            bar.set_postfix({f'falls {c}': n for c, n in falls.items()}, refresh=False)
            bar.update(1)
        bar.close()
        if stream is not None:
            stream.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    wall = time.perf_counter() - t0
    summaries = {c: print_summary(c, results[c], goals) for c in controllers}
    if args.ablation:
        print('\n--- ablation, same goals: falls')
        by_goal = {c: {r.goal: r for r in results[c]} for c in controllers}
        print(f'{"controller":14}{"falls":>7}{"braked":>8}{"edge":>6}{"aborted":>9}'
              f'{"unfinished":>12}{"ok":>5}{"margin min [mm]":>17}{"margin median [mm]":>20}')
        for c in controllers:
            s, out = summaries[c], summaries[c]['outcomes']
            print(f'{c:14}{s["falls"]:>7}{out.get("braked", 0):>8}{out.get("edge", 0):>6}'
                  f'{out.get("aborted", 0):>9}{out.get("unfinished", 0):>12}{out.get("ok", 0):>5}'
                  f'{_fmt(s["min_margin"]["p0"], 1e3):>17}{_fmt(s["min_margin"]["p50"], 1e3):>20}')
        fell_any = sorted({name for c in controllers for name, r in by_goal[c].items() if r.fell},
                          key=lambda n: goals[n].index)
        if fell_any:
            print('goals that fell with any controller (x: fell):')
            print(f'{"goal":>8}' + ''.join(f'{c:>14}' for c in controllers))
            for name in fell_any:
                print(f'{name:>8}' + ''.join(f'{"x" if by_goal[c][name].fell else ".":>14}'
                                             for c in controllers))
    print(f'\ncampaign wall time {wall:.0f} s ({args.workers if not args.scheduler else "remote"}'
          f' workers)')
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({
            'seed': args.seed, 'first': args.first, 'goals': args.goals, 'options': extra,
            'summaries': summaries,
            'results': {c: [r.as_dict() for r in results[c]] for c in controllers}},
            indent=1, default=float))
        print(f'results written to {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
