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
    m = paper.metrics
    print(f"\nEE {m['ee_position_error_accel_max']:.3f} mm accelerating, velocity "
          f"{m['ee_velocity_error_accel_max']:.4f} / {m['ee_velocity_error_const_max']:.4f} m/s; "
          f"true ZMP_x {m['zmp_x_error_peak_max']:.2f} mm at the peaks, "
          f"{m['zmp_x_error_const_rms']:.2f} mm RMS at constant velocity; ZMP angle "
          f"{m['zmp_angle_deviation_max']:.4f} rad max; base velocity error "
          f"{m['base_velocity_error_max']:.4f} m/s; margin {m['stability_margin_min']:.0f} mm")
    assert m['tipped'] is False
    assert m['ee_position_error_accel_max'] < 1.0            # [mm] fig. 7
    assert m['ee_velocity_error_accel_max'] < 0.01           # [m/s] fig. 8
    assert m['ee_velocity_error_const_max'] < 0.01
    assert m['zmp_x_error_peak_max'] < 5.0                   # [mm] fig. 10, true ZMP (CoP)
    # [mm] "about 0" (fig. 10 gives no number); the analysis counts the hold before the goal as
    # constant velocity, and with it the first 30 ms while the ZMP settles from 0.218 m (18 mm)
    assert m['zmp_x_error_const_rms'] < 3.0
    assert m['base_velocity_error_max'] < 0.051              # [m/s] fig. 12
    assert m['zmp_dob_vs_cop_rms'] * 2 <= m['zmp_classic_vs_cop_rms']   # the DOB's worth


def test_the_zmp_angle_stays_within_0_02_rad(paper):
    """The true ZMP (the plant's CoP) within 0.02 rad of the base's x axis at every sample of
    the run (issue 4). Three runs: 0.0134-0.0142 rad; 0.0174-0.0191 without break-away
    friction (at the tool's sideways start from the first stop, where joint 3 broke away with a
    jerk), 0.019-0.030 with eq. 15's plain pseudo-inverse too (docs/zmp.md)."""
    assert paper.metrics['zmp_angle_deviation_max'] < 0.02
