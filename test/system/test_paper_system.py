"""The paper's experiment end to end, the way a user meets it: scripts/demo starts plant, ZMP
observer, trajectory generator, controller and recorder as separate processes (lockstep,
a leased ROS domain, localhost discovery), sends config/scenarios/paper.yaml, stops every
process and analyses the bag. The paper's bounds are checked on the bag's numbers, against the
plant's ground truth (zmp_mm_control/analysis/metrics.py says how each is measured)."""
import pytest
from demo_runner import run_demo


@pytest.fixture(scope='module')
def paper(tmp_path_factory):
    result = run_demo(tmp_path_factory.mktemp('paper') / 'out', '--scenario', 'paper')
    print('\n' + '\n'.join(l for l in result.output.splitlines() if 'sim time' not in l))
    return result


def test_the_demo_runs_records_analyses_and_stops_cleanly(paper):
    assert paper.code == 0, paper.output[-3000:]
    assert 'goal succeeded; robot upright' in paper.output
    assert 'processes stopped cleanly' in paper.output
    for name in ('analysis/report.html', 'analysis/metrics.json', 'analysis/fig10_zmp_x.png'):
        assert (paper.out_dir / name).is_file(), name
    assert any((paper.out_dir / 'bag').glob('*.mcap'))


def test_the_paper_bounds_hold_on_the_bag(paper):
    """Every bound is the figure a graph run measured (in brackets; 2026-12-18, goal at ~2.6 s;
    the tool's 2026-12-24 at 8cde729, with the payload estimate) with a 1.5x margin, or the
    paper's / the issue's where that is tighter. Runs differ a little (the goal reaches the
    generator at a slightly different sim time)."""
    m = paper.metrics
    print(f"\nEE {m['ee_position_error_accel_max']:.3f} mm accelerating, velocity "
          f"{m['ee_velocity_error_moving_max']:.4f} m/s every phase; true ZMP_x "
          f"{m['zmp_x_error_peak_max']:.2f} mm at the peaks, {m['zmp_x_error_moving_max']:.2f} "
          f"mm max while moving, {m['zmp_x_error_const_rms']:.2f} mm RMS at constant velocity; "
          f"ZMP angle {m['zmp_angle_deviation_max']:.4f} rad max; estimate vs CoP "
          f"{m['zmp_dob_vs_cop_moving_max']:.2f} mm max, {m['zmp_dob_vs_cop_rms']:.2f} RMS "
          f"(classic {m['zmp_classic_vs_cop_rms']:.1f}); base vs its command "
          f"{m['base_velocity_error_max']:.4f} m/s; true-CoP margin "
          f"{m['true_cop_margin_min']:.0f} mm (predicted {m['predicted_margin_min']:.0f})")
    assert m['tipped'] is False
    assert m['ee_position_error_accel_max'] < 1.5 * 0.035      # [mm] fig. 7: < 1
    assert m['ee_position_error_const_max'] < 1.5 * 0.034
    assert m['ee_velocity_error_moving_max'] < 1.5 * 0.0016    # [m/s] fig. 8: < 0.01
    assert m['zmp_x_error_peak_max'] < 5.0                     # [mm] (4.33) fig. 10, true ZMP
    assert m['zmp_x_error_moving_max'] < 1.5 * 7.15            # right after the first pulse
    assert m['zmp_x_error_const_rms'] < 1.5 * 1.39
    assert m['zmp_dob_vs_cop_moving_max'] < 1.5 * 4.34         # [mm] the estimate vs the CoP
    assert m['zmp_dob_vs_cop_rms'] < 1.5 * 0.94
    assert m['zmp_dob_vs_cop_rms'] * 13.2 / 1.5 <= m['zmp_classic_vs_cop_rms']   # 12.4 mm
    # with the shaping the base follows its own reference, not eq. 28's v0_cmd (fig. 12)
    assert m['base_velocity_error_max'] < 1.5 * 0.0007         # [m/s]
    assert m['true_cop_margin_min'] > 192.9 / 1.5              # [mm] ground truth
    # the generator's prediction (the rigid robot, nominal model: 144 mm in-process, the arm
    # as the goal arrived) is the paper's controller's; ZMP shaping beats it by ~48 mm
    assert 130.0 < m['predicted_margin_min'] < 160.0
    assert m['true_cop_margin_min'] > m['predicted_margin_min'] + 48.0 / 1.5


def test_the_zmp_angle_stays_within_0_02_rad(paper):
    """The true ZMP (the plant's CoP) within 0.02 rad of the base's x axis at every sample of
    the run (issue 4): 0.0168 rad at 8cde729 (0.0143 in the run of 2026-12-18 before the
    payload estimate, 0.0134-0.0142 in three earlier ones; 0.0174-0.0191 without break-away
    friction, docs/zmp.md)."""
    assert paper.metrics['zmp_angle_deviation_max'] < 0.02
