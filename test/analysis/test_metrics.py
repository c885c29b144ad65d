"""Each metric recovers the error injected into a synthetic run; missing data is n/a, not a
crash."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from synthetic_run import Injected, cached_run, write_run

from zmp_mm_control.analysis.arrays import load_run
from zmp_mm_control.analysis.metrics import (
    PAPER,
    Settings,
    compute_metrics,
    format_table,
    phases_of,
)

DT = 0.002          # [s] the synthetic runs' tick
N_ACCEL = 4 * 50    # accelerating samples: four 0.1 s segments at 2 ms


@pytest.fixture(scope='module')
def default(tmp_path_factory):
    path, truth = cached_run(tmp_path_factory, 'default')
    return compute_metrics(load_run(path)), truth


def test_phases_follow_the_reference_acceleration(tmp_path_factory):
    path, truth = cached_run(tmp_path_factory, 'default')
    run = load_run(path)
    ph = phases_of(run.reference, Settings(accel_threshold=0.05, settle_time=0.1))
    np.testing.assert_array_equal(ph.accelerating, truth.accelerating)
    assert ph.accelerating.sum() == N_ACCEL
    t = run.reference.t
    # constant velocity: no sample within 0.1 s of an accelerating one (either side)
    acc_t = t[truth.accelerating]
    dist = np.min(np.abs(t[:, None] - acc_t[None, :]), axis=1)
    moving = np.linalg.norm(run.reference.velocity, axis=1) > 1e-3
    np.testing.assert_array_equal(ph.constant, (dist >= 0.1 - 1e-9) & moving)
    # the guard: within 0.1 s of an accelerating sample, not in it (moving or just stopped)
    np.testing.assert_array_equal(ph.guard, (dist < 0.1 - 1e-9) & ~truth.accelerating)
    assert ph.constant.sum() > 500 and ph.guard.sum() > 50 and (~moving).sum() > 50
    np.testing.assert_array_equal(ph.moving, ph.accelerating | ph.guard | ph.constant)
    # peaks: the 1 m/s^2 segments of x, not the 0.5 m/s^2 ones of y
    assert ph.peak.sum() == 2 * 50
    assert np.all(np.abs(run.reference.acceleration[ph.peak, 0]) == 1.0)


def test_end_effector_position_error_is_the_injected_offset(default):
    m, _ = default
    acc = m['ee_position_error_accel_max']
    assert acc.value == pytest.approx(0.5, abs=1e-9)             # [mm] injected in y
    assert acc.details['per_axis_max']['y'] == pytest.approx(0.5, abs=1e-9)
    assert acc.details['per_axis_max']['x'] == pytest.approx(0.0, abs=1e-9)
    assert acc.samples == N_ACCEL
    assert acc.within_paper is True                                # paper: < 1 mm
    assert m['ee_position_error_const_max'].value == pytest.approx(0.0, abs=1e-9)
    assert m['ee_position_error_const_rms'].value == pytest.approx(0.0, abs=1e-9)
    # the controller's belief (/controller/ee_pose == reference) is not what is measured


def test_end_effector_velocity_error_recovers_an_injected_drift(tmp_path_factory):
    path, _ = cached_run(tmp_path_factory, 'drift',
                         injected=Injected(ee_offset_accel=(0, 0, 0), ee_drift=(0.02, 0, 0)))
    m = compute_metrics(load_run(path))
    assert m['ee_velocity_error_const_max'].value == pytest.approx(0.02, abs=1e-9)
    assert m['ee_velocity_error_const_rms'].value == pytest.approx(0.02, abs=1e-9)
    # accelerating: the drift, plus the central difference across the steps of a_ref
    # (|delta a| dt / 4 = 0.5 mm/s at most)
    assert m['ee_velocity_error_accel_max'].value == pytest.approx(0.02, abs=6e-4)
    assert m['ee_velocity_error_accel_max'].within_paper is False   # paper: <= 0.01 m/s


def test_zmp_x_error_against_zmp_des_true_and_estimate(default):
    m, _ = default
    assert m['zmp_x_error_peak_max'].value == pytest.approx(3.0, abs=1e-6)    # [mm]
    assert m['zmp_x_error_peak_max'].samples == 100
    assert m['zmp_x_error_accel_max'].value == pytest.approx(3.0, abs=1e-6)
    assert m['zmp_x_error_const_max'].value == pytest.approx(0.0, abs=1e-6)
    assert m['zmp_x_error_const_rms'].value == pytest.approx(0.0, abs=1e-6)
    # the DOB estimate is the true ZMP + 1 mm in x
    assert m['zmp_estimate_x_error_peak_max'].value == pytest.approx(4.0, abs=1e-9)
    assert m['zmp_estimate_x_error_const_max'].value == pytest.approx(1.0, abs=1e-9)
    assert m['zmp_estimate_x_error_const_rms'].value == pytest.approx(1.0, abs=1e-9)
    assert m['zmp_x_error_peak_max'].within_paper is True                   # paper: < 5 mm


def test_zmp_des_is_a_parameter(tmp_path_factory):
    path, _ = cached_run(tmp_path_factory, 'default')
    run = load_run(path)
    m = compute_metrics(run, Settings(zmp_des=(0.21, 0.0)))
    assert m['zmp_x_error_const_max'].value == pytest.approx(10.0, abs=1e-6)
    assert m['zmp_x_error_peak_max'].value == pytest.approx(7.0, abs=1e-6)
    m = compute_metrics(run, Settings(zmp_des=(0.2, 0.002)))
    assert m['zmp_angle_deviation_max'].value == pytest.approx(
        math.atan2(0.002, 0.2) - math.atan2(0.002, 0.203), abs=1e-9)
    with pytest.raises(ValueError, match='zmp_des'):
        Settings(zmp_des=(float('nan'), 0.0))


def test_zmp_angle_from_the_base_x_axis(default):
    m, _ = default
    assert m['zmp_angle_deviation_max'].value == pytest.approx(math.atan2(0.002, 0.2), abs=1e-9)
    assert m['zmp_estimate_angle_deviation_max'].value == pytest.approx(
        math.atan2(0.002, 0.201), abs=1e-9)


def test_base_velocity_error(default):
    m, _ = default
    assert m['base_velocity_error_max'].value == pytest.approx(0.03, abs=1e-12)
    # every sample but the start-up one at t = 0 (not accelerating)
    assert m['base_velocity_error_rms'].value == pytest.approx(0.03 * math.sqrt(N_ACCEL / 1999),
                                                               abs=1e-12)
    # by default the base follows the ZMP shaping's reference, which fig. 12 does not bound
    assert m['base_velocity_error_max'].within_paper is None
    assert m['base_velocity_error_max'].paper is None
    assert m['base_yaw_rate_error_max'].value == pytest.approx(0.0, abs=1e-12)


def test_base_velocity_error_against_eq28_is_compared_with_fig12(tmp_path_factory):
    path, _ = cached_run(tmp_path_factory, 'default')
    m = compute_metrics(load_run(path), Settings(base_command_is_eq28=True))
    assert m['base_velocity_error_max'].within_paper is True              # paper: < 0.051
    assert 'eq. 28' in m['base_velocity_error_max'].label


def test_zmp_estimates_against_the_cop_moved_into_base_link(default):
    m, _ = default
    assert m['zmp_dob_vs_cop_max'].value == pytest.approx(1.0, abs=1e-6)
    assert m['zmp_dob_vs_cop_rms'].value == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(m['zmp_dob_vs_cop_max'].details['mean_error_xy_mm'], [1.0, 0.0],
                               atol=1e-6)
    assert m['zmp_classic_vs_cop_max'].value == pytest.approx(math.hypot(5, 2), abs=1e-6)
    assert m['zmp_classic_vs_cop_rms'].value == pytest.approx(math.hypot(5, 2), abs=1e-6)


def test_stability_margin_and_tipped(default, tmp_path_factory):
    m, _ = default
    assert m['stability_margin_min'].value == pytest.approx(70.0, abs=1e-9)      # [mm]
    assert m['stability_margin_min'].details['at_s'] == pytest.approx(0.5)
    assert m['stability_margin_min'].details['least_stable_edge'] == 1.0
    assert m['force_angle_min'].value == pytest.approx(0.4)
    assert m['tipped'].value is False
    path, _ = cached_run(tmp_path_factory, 'tipped', injected=Injected(tipped_at=3.0),
                         topics={'/plant/status', '/reference'})
    t = compute_metrics(load_run(path))['tipped']
    assert t.value is True and t.details['first_at_s'] == pytest.approx(3.0)


def test_missing_topics_make_their_metrics_unavailable(tmp_path):
    topics = {'/reference', '/ground_truth/ee_pose', '/zmp', '/odom', '/stability'}
    write_run(tmp_path / 'partial', duration=1.0, topics=topics,
              injected=Injected(stability_names=('least_stable_edge',)))
    m = compute_metrics(load_run(tmp_path / 'partial'))
    assert m['ee_position_error_accel_max'].value == pytest.approx(0.5, abs=1e-9)
    for key in ('zmp_x_error_peak_max', 'zmp_angle_deviation_max', 'zmp_dob_vs_cop_max'):
        assert not m[key].available and '/ground_truth/cop' in m[key].reason
    assert m['zmp_estimate_x_error_peak_max'].value == pytest.approx(4.0, abs=1e-9)
    assert not m['zmp_classic_vs_cop_rms'].available
    assert not m['base_velocity_error_max'].available
    assert '/controller/base_command' in m['base_velocity_error_max'].reason
    assert not m['stability_margin_min'].available
    assert "no 'margin'" in m['stability_margin_min'].reason
    assert not m['tipped'].available and '/plant/status' in m['tipped'].reason
    table = format_table([m])
    assert 'n/a because:' in table and '/controller/base_command' in table


def test_an_empty_run_is_all_unavailable(tmp_path):
    from zmp_mm_control.bag.types import default_qos_dict
    from zmp_mm_control.bag.writer import BagWriter
    with BagWriter(tmp_path / 'empty') as bag:
        bag.add_topic('/odom', 'nav_msgs/msg/Odometry', [default_qos_dict()])
    m = compute_metrics(load_run(tmp_path / 'empty'))
    assert not any(x.available for x in m)


def test_table_and_json_carry_the_paper_beside_ours(default):
    m, _ = default
    table = format_table([m])
    line = next(l for l in table.splitlines() if l.startswith('EE position error, max accel'))
    assert '0.5' in line and '< 1 mm' in line and 'ok' in line
    doc = json.loads(json.dumps(m.to_dict()))
    e = doc['metrics']['ee_position_error_accel_max']
    assert e['unit'] == 'mm' and e['paper']['bound'] == 1.0 and e['within_paper'] is True
    assert doc['settings']['zmp_des'] == [0.2, 0.0]
    assert set(PAPER) <= set(doc['metrics'])
    assert doc['metrics']['tipped']['value'] is False


def test_speed_scaling_least_factor_and_time_lost_from_the_controller_status(default):
    """The synthetic run's /controller/status: f 0.8 over the middle third of 4 s (reason
    reach), time_lost rising to 0.2 x 4/3 s."""
    m, _ = default
    f = m.metrics['speed_scaling_min']
    assert f.value == pytest.approx(0.8)
    assert f.details['reasons'] == 'reach'
    assert m.metrics['time_lost'].value == pytest.approx(0.2 * 4.0 / 3, abs=0.02)
