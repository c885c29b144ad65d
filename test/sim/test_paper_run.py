"""The paper's run in one process (core + PyBullet, default model errors the controller does not
know), judged against the plant's ground truth by the paper's figures 7, 8, 10-12.

Phases as in zmp_mm_control/analysis/metrics.py: accelerating |a_ref| > 0.05 m/s^2, peaks
|a_ref| >= 0.8 max |a_ref|, constant velocity the rest while moving, at least 0.1 s from any
accelerating sample. The graph-level twin (from the bag) is test/system/test_paper_system.py.
"""
import numpy as np
import pytest

from zmp_mm_control.sim.closed_loop import tracking_errors
from zmp_mm_control.sim.scenario import first_tip, load_scenario, run_in_process

ZMP_DES = np.array([0.2, 0.0])


def _phases(t, a_ref, v_ref, start):
    acc = np.linalg.norm(a_ref, axis=1)
    accelerating = acc > 0.05
    peak = accelerating & (acc >= 0.8 * acc.max())
    t_acc = t[accelerating]
    gap = np.min(np.abs(t[:, None] - t_acc[None, ::10]), axis=1)   # [s] to accelerating samples
    moving = np.linalg.norm(v_ref, axis=1) > 1e-3
    constant = moving & ~accelerating & (gap >= 0.1)
    goal = t >= start
    return peak & goal, constant & goal, goal


@pytest.fixture(scope='module')
def paper_run():
    loop, log = run_in_process(load_scenario('paper'))
    try:
        a = log.arrays()
        yield loop, log, a, _phases(a['t'], a['ref_acceleration'], a['ref_velocity'],
                                    loop.goal_start)
    finally:
        loop.close()


def test_the_robot_stays_upright_with_margin(paper_run):
    loop, log, a, (_, _, goal) = paper_run
    assert first_tip(log) is None
    print(f'\nleast true-CoP margin {a["margin"][goal].min() * 1e3:.1f} mm')
    assert a['margin'][goal].min() > 0.1


def test_end_effector_tracks_to_the_paper_bounds(paper_run):
    loop, log, a, _ = paper_run
    e = tracking_errors(log, loop.dt, settle=loop.goal_start)
    print(f"\nEE position error: accelerating max {e['max_position_error_accel'] * 1e3:.3f} mm, "
          f"constant velocity max {e['max_position_error_const'] * 1e3:.3f} mm; "
          f"velocity error max {e['max_velocity_error']:.4f} m/s")
    assert e['max_position_error_accel'] < 1e-3           # fig. 7: < 1 mm accelerating
    assert e['max_velocity_error'] < 0.01                 # fig. 8: at most 0.01 m/s


def test_true_zmp_stays_at_zmp_des(paper_run):
    """Fig. 10: ZMP_x error under 5 mm at the 1 m/s^2 peaks, about 0 at constant velocity;
    the true ZMP is the plant's centre of pressure (its contact solver chatters by +-3 mm)."""
    _, _, a, (peak, const, goal) = paper_run
    err = a['cop_base'][:, 0] - ZMP_DES[0]
    at_peaks = np.nanmax(np.abs(err[peak]))
    rms_const = float(np.sqrt(np.nanmean(err[const] ** 2)))
    print(f'\ntrue ZMP_x - ZMP_des: peaks max {at_peaks * 1e3:.2f} mm ({peak.sum()} samples), '
          f'constant velocity RMS {rms_const * 1e3:.2f} mm, max '
          f'{np.nanmax(np.abs(err[const])) * 1e3:.2f} mm')
    assert at_peaks < 5e-3
    assert rms_const < 2e-3


def test_zmp_angle_and_base_velocity(paper_run):
    """Fig. 11: ZMP deviation from the base x-axis about 0.01 rad; fig. 12: the base follows its
    velocity command within 0.051 m/s."""
    _, _, a, (_, _, goal) = paper_run
    angle = np.arctan2(a['cop_base'][goal, 1], a['cop_base'][goal, 0])
    v_err = np.abs(a['base_velocity'][goal, 0] - a['base_command'][goal, 0])
    print(f'\ntrue ZMP angle: RMS {np.sqrt(np.nanmean(angle ** 2)) * 1e3:.1f} mrad, p99 '
          f'{np.nanpercentile(np.abs(angle), 99) * 1e3:.1f} mrad, max '
          f'{np.nanmax(np.abs(angle)) * 1e3:.1f} mrad; base velocity error max {v_err.max():.4f} '
          'm/s')
    assert np.sqrt(np.nanmean(angle ** 2)) < 0.01
    assert np.nanmax(np.abs(angle)) < 0.02           # issue 4's bound, at every sample
    assert v_err.max() < 0.051
