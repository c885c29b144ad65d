"""The analysis window (--from/--to, the start-up sample left out), the paper comparison only
for the paper scenario, the guard and while-moving maxima, the true CoP's margin, the tool's
orientation error and the one-line summary of repeated stamps, on synthetic runs."""
from __future__ import annotations

import json
import math

import pytest
from synthetic_run import POLYGON, Injected, cached_run

from zmp_mm_control.analysis.arrays import load_run
from zmp_mm_control.analysis.metrics import Settings, compute_metrics, format_table
from zmp_mm_control.cli.analyse import main

INJ = Injected(zmp_x_error_const=0.001, ee_yaw_accel=0.004, startup_zmp_y=0.05)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return cached_run(tmp_path_factory, 'window', injected=INJ)[0]


@pytest.fixture(scope='module')
def other_scenario(tmp_path_factory):
    return cached_run(tmp_path_factory, 'tipover', scenario='tipover')[0]


def test_the_start_up_sample_is_left_out_unless_asked_for(bag):
    run = load_run(bag)
    default = compute_metrics(run)
    whole = compute_metrics(run, Settings(t_from=0.0))
    then = math.atan2(0.05 + INJ.zmp_y, 0.2 + INJ.zmp_x_error_const)   # [rad] at t = 0 only
    assert whole['zmp_angle_deviation_max'].value == pytest.approx(then, rel=1e-3)
    assert whole['zmp_angle_deviation_max'].details['at_s'] == 0.0
    # without it: the steady 2 mm sideways at 0.2-0.203 m
    steady = math.atan2(INJ.zmp_y, 0.2)
    assert default["zmp_angle_deviation_max"].value == pytest.approx(steady, rel=0.02)
    assert default.window_s[0] == pytest.approx(0.002)
    assert 'start-up sample at 0 s left out' in format_table([default])


def test_from_to_keeps_only_the_window(bag):
    m = compute_metrics(load_run(bag), Settings(t_from=2.0, t_to=3.0))
    # the accelerating segments inside 2-3 s: x at 2.1-2.2 s and y at 2.5-2.6 s, 50 samples each
    assert m['ee_position_error_accel_max'].samples == 100
    assert m.window_s == (pytest.approx(2.0), pytest.approx(3.0))
    with pytest.raises(ValueError, match='t_to'):
        Settings(t_from=3.0, t_to=2.0)


def test_guard_and_while_moving_maxima(bag):
    m = compute_metrics(load_run(bag))
    assert m['zmp_x_error_moving_max'].value == pytest.approx(3.0, abs=1e-6)    # accelerating
    assert m['zmp_x_error_guard_max'].value == pytest.approx(1.0, abs=1e-6)     # the rest
    assert m['zmp_x_error_guard_max'].samples > 50
    assert m['zmp_estimate_x_error_moving_max'].value == pytest.approx(4.0, abs=1e-6)
    assert m['zmp_dob_vs_cop_moving_max'].value == pytest.approx(1.0, abs=1e-6)


def test_margin_of_the_true_cop_is_the_ground_truth_not_the_observer(bag):
    m = compute_metrics(load_run(bag))
    front = max(x for x, _ in POLYGON)
    assert m['true_cop_margin_min'].value == pytest.approx((front - 0.203) * 1000,
                                                             abs=1e-3)   # float32 polygon
    # /stability's margin is the observer's belief, injected separately
    assert m['stability_margin_min'].value == pytest.approx(70.0, abs=1e-6)
    assert 'estimate' in m['stability_margin_min'].label


def test_tool_orientation_error(bag):
    m = compute_metrics(load_run(bag))
    assert m['ee_orientation_error_accel_max'].value == pytest.approx(4.0, rel=1e-6)
    assert m['ee_orientation_error_const_max'].value == pytest.approx(0.0, abs=1e-6)


def test_no_paper_comparison_for_another_scenario(other_scenario, bag, tmp_path, capsys):
    mine = compute_metrics(load_run(other_scenario))
    assert mine.scenario == 'tipover' and not mine.compare_with_paper
    text = format_table([mine])
    assert 'vs paper' not in text.splitlines()[0] and 'ABOVE' not in text
    assert "the scenario is tipover, not 'paper'" in text
    assert mine.to_dict()['metrics']['zmp_x_error_peak_max']['within_paper'] is None
    forced = compute_metrics(load_run(other_scenario), Settings(compare_with_paper=True))
    assert 'vs paper' in format_table([forced]).splitlines()[0]
    assert compute_metrics(load_run(bag)).compare_with_paper        # the paper scenario
    assert main([str(other_scenario), '-o', str(tmp_path / 'o'), '--no-figures']) == 0
    assert 'vs paper' not in capsys.readouterr().out.splitlines()[0]
    doc = json.loads((tmp_path / 'o' / 'metrics.json').read_text())
    assert doc['scenario'] == 'tipover' and doc['compare_with_paper'] is False


def test_repeated_stamps_are_one_warning_line(bag):
    run = load_run(bag)
    lines = [w for w in run.warnings if 'repeated an earlier stamp' in w]
    assert len(lines) == 1 and '/ground_truth/ee_pose 1' in lines[0], run.warnings
