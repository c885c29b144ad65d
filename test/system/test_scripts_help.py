"""Every script the README names answers --help with its options and exit code 0, and every
option a script's main() reads is one its parser defines (scripts/demo once read
args.composed without defining --composed and crashed before starting anything)."""
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ['demo', 'start', 'send_goal', 'analyse', 'bag', 'replay', 'bench', 'test']


@pytest.mark.parametrize('name', SCRIPTS)
def test_script_help(name):
    out = subprocess.run([str(ROOT / 'scripts' / name), '--help'], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert 'usage' in (out.stdout + out.stderr).lower()


@pytest.mark.parametrize('module, argv, expected', [
    ('demo', [], {'scenario', 'output', 'duration', 'settle', 'no_stability', 'no_dob',
                  'no_shaping',
                  'realtime', 'gui', 'composed', 'no_analysis'}),
    ('start', [], {'scenario', 'no_stability', 'no_dob', 'no_shaping', 'record', 'realtime',
                   'gui', 'duration', 'composed'}),
])
def test_cli_parsers_define_what_the_issue_and_readme_promise(module, argv, expected):
    import importlib
    mod = importlib.import_module(f'zmp_mm_control.cli.{module}')
    args = mod.parser().parse_args(argv)
    assert expected <= set(vars(args)), expected - set(vars(args))


def test_send_goal_takes_negative_offsets():
    """A goal behind the robot is a negative offset: '-w -0.5,0,0' is a value, not an option."""
    from zmp_mm_control.cli.send_goal import joined_values, make_parser
    argv = ['-w', '-0.5,0,0', '--relative', '-w', '0,-1.5,0', '--times', '-1,2', '-w', '.1,0,0']
    args = make_parser().parse_args(joined_values(argv))
    assert args.waypoint == ['-0.5,0,0', '0,-1.5,0', '.1,0,0'] and args.relative
    assert args.times == '-1,2'
    assert joined_values(['-w', '--relative']) == ['-w', '--relative']
