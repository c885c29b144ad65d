"""Push recovery: the largest push survived at the tool and the base, per controller; a payload.

    scripts/bench pushes -- [--controller default|paper|no_stability ...] [--point tool|base]
        [--direction forward|backward|left|right] [--phase holding|moving] [--step 5]
        [--cap 60] [--first N] [--criterion tipped|over] [--no-payload] [--json PATH]
    .venv/bin/python bench/bench_pushes.py --help

For each controller (``sim.campaign.CONTROLLERS``: this package's default, the paper's
controller, no stability control), each point (tool: the ee_link origin; base: the base_link
origin), each direction (forward +x, backward -x, left +y, right -y, odom = the robot's start
frame) and each phase (holding: the paper's start pose at rest, the push at 3 s; moving: the
tool on a 0.6 m line forward at 0.2 m/s, pushed halfway through it), pushes of 0.1 s and
impulse step, 2 step, ... [N s] run one after the other (``sim.push_recovery.run_push``) until
the first whose run falls within 3 s of the push (a run stops once fallen), or up to --cap.
A fall (``--criterion``): ``tipped`` (default), the plant's ``state.tipped``, latched when the
base tilts past 0.1 rad or a wheel is off the ground for 0.1 s; ``over``, only a tilt past
0.1 rad, so a robot that rocked on a wheel and came back down survived. Every run records both.

A case's figure is the largest impulse survived (``>=cap``: none fell), with the least true-CoP
margin to the support polygon after the push in that run (negative: the CoP reached the edge
and the robot rocked on it), and, moving, whether the line was still completed (``braked``: the
controller gave up tracking for its safe command at some tick). Then a 5 kg payload, 5 cm
beyond the tool, is picked up at 2 s with the arm reached out forward (tool about 0.8 m ahead
of the base) and held 5 s: survived or not and the least margin, per controller. All judged on
the plant's ground truth, never the controller's belief. One process (the runs are sequential;
a run is 3-7 s of sim time at about 2x real time): the whole benchmark takes 15-30 minutes.
docs/disturbances.md, "Push recovery", has the figures.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from a checkout

#: sim.campaign.CONTROLLERS and sim.push_recovery's cases (not imported here: --help stays
#: light; test/sim/test_push_recovery.py checks they agree)
CONTROLLERS = ('default', 'paper', 'no_stability')
POINTS = ('tool', 'base')
DIRECTIONS = ('forward', 'backward', 'left', 'right')
PHASES = ('holding', 'moving')
CRITERIA = ('tipped', 'over')


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='bench_pushes.py', description=__doc__.split('\n')[0],
        epilog='See docs/disturbances.md, "Push recovery".')
    p.add_argument('--controller', action='append', choices=CONTROLLERS,
                   help='a controller preset (repeatable; default: all three)')
    p.add_argument('--point', action='append', choices=POINTS,
                   help='where the push acts (repeatable; default: both)')
    p.add_argument('--direction', action='append', choices=DIRECTIONS,
                   help='the push\'s direction, odom (repeatable; default: all four)')
    p.add_argument('--phase', action='append', choices=PHASES,
                   help='holding or moving (repeatable; default: both)')
    p.add_argument('--step', type=float, default=5.0, help='impulse step [N s] (default 5)')
    p.add_argument('--cap', type=float, default=60.0,
                   help='the largest impulse tried [N s] (default 60)')
    p.add_argument('--first', type=float, metavar='N',
                   help='the first impulse tried [N s] (default: --step); the ones below are '
                   'taken as survived: only for impulses known to be (no run below the first '
                   'that tipped goes over)')
    p.add_argument('--criterion', choices=CRITERIA, default='tipped',
                   help='what counts as a fall: tipped (the plant\'s report, default) or over '
                   '(the base tilted past the plant\'s tilt_limit)')
    p.add_argument('--no-payload', action='store_true', help='skip the 5 kg payload runs')
    p.add_argument('--no-pushes', action='store_true', help='only the payload runs')
    p.add_argument('--json', type=Path, metavar='PATH',
                   help='also write every case and run here; each run is also appended to '
                   'PATH with the suffix .jsonl as it ends')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


def _mm(value: float) -> str:
    return 'n/a' if not math.isfinite(value) else f'{value * 1e3:.1f}'


def cell(case: dict, cap: float) -> str:
    """'10 (+3.2 mm, done)': the largest impulse survived [N s], the least true-CoP margin of
    that run, and (moving) whether the line was completed."""
    s = case['survived']
    head = f'>={cap:g}' if case['capped'] else f'{case["largest_survived"]:g}'
    if s is None:
        fell = case['first_fell']
        return f'{head} (fell at {fell["impulse"]:g})' if fell else f'{head} (below --first)'
    done = '' if case['phase'] == 'holding' else (', done' if s['goal_done'] else ', not done')
    braked = ', braked' if s['braked'] else ''
    return f'{head} ({s["min_margin"] * 1e3:+.1f} mm{done}{braked})'


def print_table(cases: list, controllers, cap: float, criterion: str) -> None:
    by = {(c['point'], c['direction'], c['phase'], c['controller']): c for c in cases}
    rows = sorted({(c['point'], c['direction'], c['phase']) for c in cases},
                  key=lambda r: (POINTS.index(r[0]), PHASES.index(r[2]), DIRECTIONS.index(r[1])))
    width = 34
    what = 'the plant reported tipped' if criterion == 'tipped' else 'the base tilted past 0.1 rad'
    print(f'\n--- largest impulse survived [N s], a fall: {what} (least true-CoP margin after the '
          'push in that run; moving: line done)')
    print(f'{"point direction phase":26}' + ''.join(f'{c:>{width}}' for c in controllers))
    for row in rows:
        print(f'{" ".join(row):26}' + ''.join(
            f'{cell(by[row + (c,)], cap) if row + (c,) in by else "-":>{width}}'
            for c in controllers))
    wins = {c: 0 for c in controllers}
    for row in rows:
        got = {c: by[row + (c,)]['largest_survived'] for c in controllers if row + (c,) in by}
        best = max(got.values())
        for c, v in got.items():
            wins[c] += v == best
    falls = [c['first_fell'] for c in cases if c['first_fell'] is not None]
    lifts = [f for f in falls if f.get('tipped') and f.get('tilt_at_tipped', 1.0) <= 0.1]
    if criterion == 'tipped' and falls and 'tilt_at_tipped' in falls[0]:
        print(f'of {len(falls)} first falls, {len(lifts)} were reported tipped for a wheel off the '
              f'ground 0.1 s, the base tilted at most '
              f'{max((f["tilt_at_tipped"] for f in lifts), default=math.nan):.3f} rad then; '
              f'largest tilt in the falls {max(f["max_tilt"] for f in falls):.3f} rad')
    print('cases where each survives the most (ties count for each): '
          + ', '.join(f'{c} {n}/{len(rows)}' for c, n in wins.items()))
    if 'default' in controllers:
        less = [(row, c) for row in rows for c in controllers if c != 'default'
                and row + ('default',) in by and row + (c,) in by
                and by[row + (c,)]['largest_survived'] > by[row + ('default',)]['largest_survived']]
        for row, c in less:
            print(f'  default survives less than {c}: {" ".join(row)} '
                  f'({by[row + ("default",)]["largest_survived"]:g} < '
                  f'{by[row + (c,)]["largest_survived"]:g} N s)')


def print_payload(results: list) -> None:
    print('\n--- 5 kg payload, 5 cm beyond the tool, picked up at 2 s with the arm reached out '
          '(tool ~0.8 m ahead), held 5 s')
    print(f'{"controller":14}{"survived":>10}{"margin before [mm]":>20}{"least after [mm]":>18}'
          f'{"tool error max [mm]":>21}{"at the end [mm]":>17}{"max tilt [rad]":>16}')
    for r in results:
        tip = '' if not r.fell else f' (tipped {r.tip_time:.2f} s after)'
        print(f'{r.controller:14}{"no" if r.fell else "yes":>10}{_mm(r.margin_before):>20}'
              f'{_mm(r.min_margin):>18}{_mm(r.max_error):>21}{_mm(r.final_error):>17}'
              f'{r.max_tilt:>16.4f}{tip}')


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    first = args.step if args.first is None else args.first
    if not (args.step > 0 and first > 0 and args.cap >= first):
        print('--step and --first must be > 0 and --cap >= --first', file=sys.stderr)
        return 2
    from tqdm import tqdm

    from zmp_mm_control.sim.push_recovery import run_payload, sweep
    controllers = tuple(args.controller or CONTROLLERS)
    points, directions = tuple(args.point or POINTS), tuple(args.direction or DIRECTIONS)
    phases = tuple(args.phase or PHASES)
    t0 = time.perf_counter()
    stream = None
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        stream = args.json.with_suffix('.jsonl').open('w')

    def record(r) -> None:
        if stream is not None:       # a long run killed early keeps what it measured
            stream.write(json.dumps(r.as_dict(), default=float) + '\n')
            stream.flush()

    todo = [] if args.no_pushes else [(c, pt, d, ph) for pt in points for ph in phases
                                      for d in directions for c in controllers]
    payload_runs = [] if args.no_payload else list(controllers)
    bar = tqdm(total=len(todo) + len(payload_runs), unit='case', disable=args.no_progress)
    payload = []
    for c in payload_runs:
        bar.set_description(f'payload {c}')
        r = run_payload(c, criterion=args.criterion)
        record(r)
        payload.append(r)
        bar.write(f'payload {c}: {"fell" if r.fell else "survived"}, least margin '
                  f'{_mm(r.min_margin)} mm ({r.wall_time:.0f} s)')
        bar.update(1)
    cases = []
    runs = 0
    for c, pt, d, ph in todo:
        bar.set_description(f'{c} {pt} {d} {ph}')

        def on_run(r):
            nonlocal runs
            runs += 1
            record(r)
            bar.set_postfix({'impulse': r.impulse, 'runs': runs}, refresh=True)
        case = sweep(c, pt, d, ph, step=args.step, cap=args.cap, on_run=on_run,
                     first=args.first, criterion=args.criterion)
        cases.append(case)
        bar.write(f'{c:13} {pt} {d} {ph}: {cell(case, args.cap)}')
        bar.update(1)
    bar.close()
    if stream is not None:
        stream.close()
    wall = time.perf_counter() - t0
    if cases:
        print_table(cases, controllers, args.cap, args.criterion)
    if payload:
        print_payload(payload)
    sim = (sum(r['sim_time'] for case in cases for r in case['runs'])
           + sum(r.sim_time for r in payload))
    print(f'\n{runs + len(payload)} runs, {sim:.0f} s of sim time; benchmark wall time '
          f'{wall:.0f} s (one process)')
    if args.json:
        args.json.write_text(json.dumps({
            'step': args.step, 'cap': args.cap, 'first': args.first,
            'criterion': args.criterion, 'cases': cases,
            'payload': [r.as_dict() for r in payload], 'wall_time': wall}, indent=1,
            default=float))
        print(f'results written to {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
