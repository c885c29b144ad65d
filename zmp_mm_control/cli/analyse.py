"""``scripts/analyse``: the paper's metrics and figures from a recorded run (or several, compared).

    scripts/analyse BAG                              table, figures, report, JSON
    scripts/analyse BAG --output out/ --json out/run.json --zmp-des 0.2 0
    scripts/analyse BAG --no-figures                 table and JSON only
    scripts/analyse BAG_A --compare BAG_B --labels 'DOB on' 'DOB off'
    scripts/analyse --compare BAG_A BAG_B            the same
    scripts/analyse BAG --from 2 --to 12             only 2-12 s from the first stamp
    scripts/analyse BAG --no-shaping                 a run of eqs. 28-30: fig. 12 vs v0_cmd

Exit status: 0 analysed (a truncated bag is analysed up to what is readable, and says so);
1 a bag cannot be read (missing, not MCAP, nothing readable); 2 bad arguments.
See docs/analysis.md.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

EXIT_OK, EXIT_UNREADABLE, EXIT_USAGE = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='scripts/analyse',
        description="The paper's metrics (a table beside the paper's numbers, also as JSON), "
                    "figures 5-13 plus ZMP estimate vs ground truth (PNG) and an HTML report "
                    "from a recorded rosbag2 MCAP bag; --compare overlays several runs.",
        epilog='Exit status: 0 done; 1 a bag cannot be read; 2 bad arguments. '
               'See docs/analysis.md.')
    p.add_argument('bag', nargs='?', help='the bag folder (or its .mcap file)')
    p.add_argument('--compare', nargs='+', metavar='BAG', default=[],
                   help='compare with these bags (with BAG: BAG --compare BAG_B; '
                        'or --compare BAG_A BAG_B)')
    p.add_argument('--labels', nargs='+', metavar='LABEL',
                   help='one label per run, in order (default: the bag folder names)')
    p.add_argument('--output', '-o', metavar='DIR',
                   help='folder for the figures, report.html and metrics.json (default: '
                        'BAG_analysis beside the bag; BAG_A_vs_BAG_B_analysis when comparing)')
    p.add_argument('--json', metavar='FILE', help='write the metrics JSON here '
                   '(default: DIR/metrics.json)')
    p.add_argument('--no-figures', action='store_true', help='no PNG files (table, JSON and '
                   'the report with the table only)')
    p.add_argument('--zmp-des', nargs=2, type=float, metavar=('X', 'Y'), default=(0.2, 0.0),
                   help='desired ZMP in base_link [m] (default: 0.2 0)')
    p.add_argument('--accel-threshold', type=float, default=0.05, metavar='A',
                   help='|a_ref| above this is an acceleration phase [m/s^2] (default: 0.05)')
    p.add_argument('--settle-time', type=float, default=0.1, metavar='S',
                   help='constant velocity starts this long away from an acceleration phase '
                        '[s] (default: 0.1)')
    p.add_argument('--peak-fraction', type=float, default=0.8, metavar='F',
                   help='|a_ref| >= F * max |a_ref| is an acceleration peak (default: 0.8)')
    p.add_argument('--from', dest='t_from', type=float, metavar='S',
                   help='analyse from S seconds after the run\'s first stamp (default: every '
                        'sample after it; the start-up sample at 0 s is left out)')
    p.add_argument('--to', dest='t_to', type=float, metavar='S',
                   help='analyse up to S seconds after the run\'s first stamp (default: the '
                        'end)')
    paper = p.add_mutually_exclusive_group()
    paper.add_argument('--paper', dest='compare_with_paper', action='store_const', const=True,
                       help="compare with the paper's numbers whatever the scenario (default: "
                            "only for a bag of the 'paper' scenario, per its metadata)")
    paper.add_argument('--no-paper', dest='compare_with_paper', action='store_const',
                       const=False, help="no comparison with the paper's numbers")
    p.add_argument('--no-shaping', action='store_true',
                   help='the run used eqs. 28-30 as published (scripts/demo --no-shaping): '
                        '/controller/base_command is eq. 28\'s v0_cmd and the base velocity '
                        'error is compared with fig. 12 (default: the ZMP shaping, whose base '
                        'follows its own reference, which fig. 12 does not bound)')
    return p


def _labels(paths: list[Path], given: list[str] | None) -> list[str]:
    if given:
        return list(given)
    names = [p.resolve().name if p.is_dir() else p.resolve().parent.name for p in paths]
    if len(set(names)) < len(names):  # same folder names: add their parents
        names = ['/'.join(p.resolve().parts[-2:]) if p.is_dir() else
                 '/'.join(p.resolve().parent.parts[-2:]) for p in paths]
    return names


def _default_output(paths: list[Path], labels: list[str]) -> Path:
    first = paths[0].resolve()
    bag_dir = first if first.is_dir() else first.parent
    if len(paths) == 1:
        return bag_dir.parent / f'{bag_dir.name}_analysis'
    stems = [(p.resolve() if p.resolve().is_dir() else p.resolve().parent).name for p in paths]
    return bag_dir.parent / ('_vs_'.join(stems) + '_analysis')


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    bags = ([args.bag] if args.bag else []) + list(args.compare)
    if not bags:
        parser.error('give a BAG (or --compare BAG_A BAG_B)')
    if args.compare and len(bags) < 2:
        parser.error('--compare needs two bags: BAG --compare BAG_B, or --compare BAG_A BAG_B')
    paths = [Path(b) for b in bags]
    labels = _labels(paths, args.labels)
    if len(labels) != len(paths):
        parser.error(f'--labels gives {len(labels)} label(s) for {len(paths)} run(s)')

    from zmp_mm_control.analysis.metrics import Settings
    try:
        settings = Settings(zmp_des=tuple(args.zmp_des), accel_threshold=args.accel_threshold,
                            settle_time=args.settle_time, peak_fraction=args.peak_fraction,
                            t_from=args.t_from, t_to=args.t_to,
                            compare_with_paper=args.compare_with_paper,
                            base_command_is_eq28=args.no_shaping)
    except ValueError as exc:
        parser.error(str(exc))

    from zmp_mm_control.analysis.arrays import ANALYSIS_TOPICS, load_run
    from zmp_mm_control.bag.reader import NotMcapError
    runs = []
    for path, label in zip(paths, labels, strict=False):
        try:
            run = load_run(path, topics=ANALYSIS_TOPICS, name=label)
        except (FileNotFoundError, NotMcapError, OSError) as exc:
            print(f'scripts/analyse: error: cannot read bag {str(path)!r}: {exc}',
                  file=sys.stderr)
            return EXIT_UNREADABLE
        if not any(len(s) for s in run.series.values()):
            wanted = set(ANALYSIS_TOPICS)
            found = sorted(run.topics)
            if run.truncated:
                why = ('nothing is readable: the file is cut short before any complete message '
                       'of the analysis topics')
            elif wanted & set(found):
                why = 'no message of the analysis topics is readable'
            else:
                why = f'it holds none of the analysis topics (found: {found or "none"})'
            print(f'scripts/analyse: error: cannot analyse bag {str(path)!r}: {why}',
                  file=sys.stderr)
            for w in run.warnings:
                print(f'  {w}', file=sys.stderr)
            return EXIT_UNREADABLE
        if run.truncated:
            print(f'scripts/analyse: warning: bag {str(path)!r} is truncated (not closed '
                  f'properly): analysed what is readable, {run.messages} messages up to '
                  f't = {(run.end_ns - run.t0_ns) * 1e-9:.3f} s', file=sys.stderr)
        for w in run.warnings:
            print(f'scripts/analyse: {label}: {w}', file=sys.stderr)
        runs.append(run)

    from zmp_mm_control.analysis.metrics import compute_metrics, derive, format_table
    derived = [derive(run, settings) for run in runs]
    sets = [compute_metrics(run, settings, d) for run, d in zip(runs, derived, strict=False)]
    print(format_table(sets))

    out_dir = Path(args.output) if args.output else _default_output(paths, labels)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f'scripts/analyse: error: cannot create {str(out_dir)!r}: {exc}', file=sys.stderr)
        return EXIT_USAGE
    figures, skipped = {}, {}
    if not args.no_figures:
        from zmp_mm_control.analysis.figures import save_figures
        figures, skipped = save_figures(list(zip(labels, derived, strict=False)), out_dir)
    from zmp_mm_control.analysis.report import write_report
    report = write_report(out_dir / 'report.html', sets, figures, skipped)
    json_path = Path(args.json) if args.json else out_dir / 'metrics.json'
    json_path.parent.mkdir(parents=True, exist_ok=True)
    document = sets[0].to_dict() if len(sets) == 1 else {
        'labels': labels, 'runs': [s.to_dict() for s in sets]}
    json_path.write_text(json.dumps(document, indent=2) + '\n', encoding='utf-8')

    print()
    if figures:
        print(f'figures: {out_dir}/ ({len(figures)} PNG: {", ".join(sorted(figures))})')
    for name, why in skipped.items():
        print(f'figure {name} not drawn: {why}')
    print(f'report:  {report}')
    print(f'metrics: {json_path}')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
