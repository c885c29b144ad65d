"""The generator's stability prediction against the plant's ground truth, goal by goal.

    scripts/bench prediction -- [--scenario NAME ...] [--controller default|paper ...]
        [--json PATH]
    .venv/bin/python bench/bench_prediction.py --help

For each scenario (default: the paper's run, the aggressive set and the goals anywhere on the
floor, config/scenarios/) and controller (``sim.campaign.CONTROLLERS``: this package's default;
the paper's, eqs. 28-30 without speed scaling), the scenario runs in-process
(``sim.scenario.run_in_process``: the goal validated and planned as the generator does, so an
untimed goal too fast for the prediction is re-timed) and one row is printed: the acceleration
asked for and the one planned, the plan's duration, the predicted least margin of the ZMP to
the support polygon (``core/zmp_prediction.py``, nominal model) beside the true CoP's (the
plant's ground truth, from the goal's start to 1 s after its end), the predicted and the true
furthest-forward ZMP (base_link x: braking, the traction front), and whether it fell. The
prediction is of the robot carried rigidly, so the paper's controller (whose base follows the
tool's feed-forward) should meet it closely and the default (whose ZMP shaping leans the arm
against the swing) should do better. About 20 s of wall time per run. docs/zmp_prediction.md
has the figures.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from a checkout

SCENARIOS = ('paper', 'fast_forward', 'fast_backward', 'fast_sideways', 'fast_sideways_right',
             'fast_diagonal', 'brisk_forward', 'fast_loop', 'curve_around', 'payload_reversal',
             'payload_zigzag', 'side_left_2m', 'behind_2m', 'tipover')
CONTROLLERS = ('default', 'paper')


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='bench_prediction.py', description=__doc__.split('\n')[0],
                                epilog='See docs/zmp_prediction.md.')
    p.add_argument('--scenario', action='append',
                   help=f'a scenario name or path (repeatable; default: {", ".join(SCENARIOS)})')
    p.add_argument('--controller', action='append', choices=CONTROLLERS,
                   help='a controller preset (repeatable; default: both)')
    p.add_argument('--json', type=Path, help='also write the rows to this JSON file')
    return p


def run_one(name: str, controller: str) -> dict:
    import numpy as np

    from zmp_mm_control.sim.campaign import controller_options
    from zmp_mm_control.sim.scenario import load_scenario, run_in_process
    sc = load_scenario(name)
    wall = time.monotonic()
    loop, log = run_in_process(sc, **controller_options(controller))
    try:
        verdict = loop.verdict
        a = log.arrays()
        t = np.asarray(a['t'])
        window = (t >= loop.goal_start) & (t <= loop.goal_start + verdict.trajectory.duration
                                           + 1.0)
        pred = verdict.prediction
        margin = np.asarray(a['margin'], float)[window]
        cop_x = np.asarray(a['cop_base'], float)[window][:, 0]
        return dict(
            scenario=sc.name, controller=controller,
            requested=sc.limits().linear_acceleration,
            planned=(verdict.retimed[1] if verdict.retimed else sc.limits().linear_acceleration),
            duration=verdict.trajectory.duration,
            predicted_margin=pred.margin if pred else math.nan,
            true_margin=float(np.nanmin(margin)) if margin.size else math.nan,
            predicted_front=pred.front - pred.traction if pred else math.nan,
            true_front=float(np.nanmax(cop_x)) if cop_x.size else math.nan,
            fell=bool(np.any(a['tipped'])), wall=time.monotonic() - wall)
    finally:
        loop.close()


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    rows = []
    head = (f'{"scenario":<20} {"controller":<8} {"a asked":>8} {"planned":>8} {"dur [s]":>8} '
            f'{"margin pred":>12} {"true":>7} {"front pred":>11} {"true":>7}  fell')
    print(head)
    print('-' * len(head))
    for name in args.scenario or SCENARIOS:
        for ctl in args.controller or CONTROLLERS:
            r = run_one(name, ctl)
            rows.append(r)
            print(f'{r["scenario"]:<20} {ctl:<8} {r["requested"]:>8.2f} {r["planned"]:>8.2f} '
                  f'{r["duration"]:>8.2f} {r["predicted_margin"] * 1e3:>9.1f} mm '
                  f'{r["true_margin"] * 1e3:>7.1f} {r["predicted_front"] * 1e3:>8.1f} mm '
                  f'{r["true_front"] * 1e3:>7.1f}  {"FELL" if r["fell"] else "no"}',
                  flush=True)
    print('margins: least distance of the ZMP (predicted, nominal model) and of the true CoP '
          '(ground truth) to the support polygon; front: their largest base_link x [mm]')
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
