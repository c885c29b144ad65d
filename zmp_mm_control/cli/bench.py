"""bench: run the benchmarks under bench/ (each ``bench/bench_<name>.py`` with a ``main()``).

    scripts/bench                      # every benchmark, one after the other
    scripts/bench plant                # bench/bench_plant.py only
    scripts/bench --list               # what there is, with each one's first docstring line
    scripts/bench plant -- --steps 5000   # arguments after -- go to each selected benchmark
    scripts/bench view                 # bench/bench_view.py: the graph with and without the viewer
    scripts/bench soak -- --sim-minutes 3 # bench/soak.py: long runs, only when named
    scripts/bench random_goals -- --goals 200 --seed 1   # the random-goal campaign, when named
    scripts/bench pushes -- --json /tmp/pushes.json      # push recovery, when named
    scripts/bench prediction                           # predicted vs true ZMP margin, when named

Benchmarks print figures and assert nothing (the machines are shared and noisy: read medians and
ratios). Each runs in its own process with this interpreter; the exit status is non-zero if any
benchmark failed.
"""
from __future__ import annotations

import argparse
import ast
import subprocess
import sys
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parents[2] / 'bench'
# Long runs (minutes to an hour): run only when named, never by a bare `scripts/bench`.
ON_REQUEST = {'soak': 'soak.py', 'random_goals': 'bench_random_goals.py',
              'pushes': 'bench_pushes.py', 'prediction': 'bench_prediction.py',
              'faults': 'bench_faults.py'}


def discover(bench_dir: Path = BENCH_DIR) -> dict[str, Path]:
    """name -> file for every bench/bench_<name>.py that defines main()."""
    found = {}
    for path in sorted(bench_dir.glob('bench_*.py')):
        try:
            tree = ast.parse(path.read_text())
        except (OSError, SyntaxError):
            continue
        if any(isinstance(n, ast.FunctionDef) and n.name == 'main' for n in tree.body):
            found[path.stem[len('bench_'):]] = path
    return found


def summary(path: Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text())) or ''
    return doc.strip().split('\n')[0]


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = []
    if '--' in argv:
        i = argv.index('--')
        argv, extra = argv[:i], argv[i + 1:]
    parser = argparse.ArgumentParser(
        prog='scripts/bench', description='Run the benchmarks under bench/ and print their '
        'figures.', epilog='Arguments after -- are passed to each selected benchmark '
        '(e.g. scripts/bench plant -- --help).', formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument('names', nargs='*', metavar='NAME',
                        help='benchmarks to run (bench/bench_NAME.py, or soak: bench/soak.py); '
                        'default: all but soak, random_goals, pushes and prediction')
    parser.add_argument('--list', action='store_true', help='list the benchmarks and exit')
    args = parser.parse_args(argv)
    if not BENCH_DIR.is_dir():
        print(f'no bench/ directory at {BENCH_DIR} (benchmarks live in the source checkout)',
              file=sys.stderr)
        return 2
    benches = discover()
    default = [n for n in benches if n not in ON_REQUEST]
    benches.update({name: BENCH_DIR / file for name, file in ON_REQUEST.items()
                    if (BENCH_DIR / file).is_file()})
    if args.list:
        for name, path in benches.items():
            note = '' if name in default else '  (only when named)'
            print(f'{name:<16} {summary(path)}{note}')
        return 0
    names = [n[len('bench_'):] if n.startswith('bench_') else n for n in args.names]
    names = [n[:-3] if n.endswith('.py') else n for n in names] or default
    unknown = [n for n in names if n not in benches]
    if unknown:
        print(f'unknown benchmark(s) {unknown}; known: {list(benches)}', file=sys.stderr)
        return 2
    failed = []
    for name in names:
        print(f'=== bench {name} ({benches[name].relative_to(BENCH_DIR.parent)}) ===', flush=True)
        code = subprocess.call([sys.executable, str(benches[name]), *extra])
        if code != 0:
            failed.append(f'{name} (exit {code})')
        print(flush=True)
    if failed:
        print(f'failed: {", ".join(failed)}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
