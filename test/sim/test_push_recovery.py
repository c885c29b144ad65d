"""The push-recovery benchmark (bench/bench_pushes.py, sim/push_recovery.py): its parser, its
sweep's stopping rule, and one case of it run in-process against the plant's ground truth.
The whole benchmark: scripts/bench pushes (docs/disturbances.md, "Push recovery")."""
import importlib.util
import math
from pathlib import Path

import pytest

from zmp_mm_control.sim import push_recovery
from zmp_mm_control.sim.campaign import CONTROLLERS
from zmp_mm_control.sim.push_recovery import RunResult, run_push, sweep


def _bench():
    path = Path(__file__).resolve().parents[2] / 'bench' / 'bench_pushes.py'
    spec = importlib.util.spec_from_file_location('bench_pushes', path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_the_bench_parser_and_help_agree_with_the_cases(capsys):
    bench = _bench()
    assert bench.CONTROLLERS == tuple(CONTROLLERS)
    assert bench.POINTS == push_recovery.POINTS
    assert bench.DIRECTIONS == tuple(push_recovery.DIRECTIONS)
    assert bench.PHASES == push_recovery.PHASES
    assert bench.CRITERIA == push_recovery.CRITERIA
    with pytest.raises(SystemExit) as exit_:
        bench.main(['--help'])
    assert exit_.value.code == 0
    assert 'largest push survived' in capsys.readouterr().out
    args = bench.build_parser().parse_args(['--controller', 'paper', '--point', 'base',
                                            '--step', '2.5', '--cap', '10'])
    assert (args.controller, args.point, args.step, args.cap) == (['paper'], ['base'], 2.5, 10)
    assert args.direction is None and args.phase is None    # None: all of them
    assert bench.main(['--step', '5', '--cap', '4']) == 2   # no impulse to try


def _fake_run(first_tip: float):
    calls = []

    def run(controller, point, direction, phase, impulse, criterion='tipped'):
        calls.append(impulse)
        fell = impulse >= first_tip
        return RunResult(controller, f'{point} {direction} {phase}', impulse, fell,
                         0.2 if fell else math.nan, -0.001 if fell else 0.05, 0.19,
                         not fell, 1e-5, 1e-3, False, 6.0, 1.0)
    return run, calls


@pytest.mark.parametrize('first_tip, largest, tried', [(15.0, 10.0, [5.0, 10.0, 15.0]),
                                                       (5.0, 0.0, [5.0]),
                                                       (99.0, 20.0, [5.0, 10.0, 15.0, 20.0])])
def test_a_sweep_stops_at_the_first_fall_and_reports_the_one_before(monkeypatch, first_tip,
                                                                   largest, tried):
    run, calls = _fake_run(first_tip)
    monkeypatch.setattr(push_recovery, 'run_push', run)
    case = sweep('default', 'tool', 'forward', 'holding', step=5.0, cap=20.0)
    assert calls == tried
    assert case['largest_survived'] == largest
    assert case['capped'] == (first_tip > 20.0)
    assert (case['survived'] is None) == (largest == 0.0)
    assert len(case['runs']) == len(tried)


@pytest.mark.slow
def test_default_survives_15_n_s_at_the_tool_forward_while_holding_and_tips_at_20():
    """The benchmark's first case, default controller, judged on ground truth. Measured at this
    commit (the payload estimate in the model; before it 15 N s tipped): 196 mm of true-CoP
    margin before the push, 153 mm least after 5 N s, the tool 0.40 mm off at most and back to
    0.020 mm; 15 N s brings the CoP to the edge (-0.3 mm) without lifting a wheel; 20 N s tips
    0.11 s after the push."""
    r = run_push('default', 'tool', 'forward', 'holding', 5.0)
    print(r)
    assert not r.fell and r.goal_done and not r.braked
    assert r.margin_before > 0.18                 # [m] at rest: 196 mm
    assert 0.13 < r.min_margin < 0.18             # [m] the push acted and was survived: 153 mm
    assert r.max_error < 0.6e-3 and r.final_error < 0.03e-3    # [m] and back on the pose
    assert r.sim_time == pytest.approx(push_recovery.HOLD_PUSH_TIME
                                       + push_recovery.AFTER_PUSH, abs=2e-3)
    r = run_push('default', 'tool', 'forward', 'holding', 15.0)
    print(r)
    assert not r.fell and not r.tipped and r.goal_done
    r = run_push('default', 'tool', 'forward', 'holding', 20.0)
    print(r)
    assert r.fell and r.tipped and 0.0 < r.tip_time < 1.0      # [s] after the push: 0.11 s
    assert r.sim_time < push_recovery.HOLD_PUSH_TIME + 1.5     # it stopped once tipped


@pytest.mark.slow
def test_20_n_s_at_the_tool_lifts_a_wheel_but_the_robot_does_not_go_over():
    """The plant reports tipped for a wheel off the ground 0.1 s; by the tilt alone (criterion
    'over') the same push is survived. Measured at this commit: tipped 0.11 s after the push at
    a tilt of 0.0137 rad; the largest tilt 0.0139 rad, the tool back to 0.015 mm."""
    r = run_push('default', 'tool', 'forward', 'holding', 20.0, criterion='over')
    print(r)
    assert r.tipped and 0.0 < r.tipped_time < 0.5            # the plant's latch fired
    assert r.tilt_at_tipped < 0.05                           # [rad] on a wheel lift, not a tilt
    assert not r.fell and math.isnan(r.tip_time) and r.goal_done
    assert r.max_tilt < 0.05 and r.final_error < 1e-3        # [rad], [m] came back down
