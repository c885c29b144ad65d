"""The paper's run in one process (core + PyBullet, default model errors the controller does not
know) with this package's default controller (the ZMP shaping), judged against the plant's
ground truth by the paper's figures 7, 8, 10-12 over every moving phase.

Phases as in zmp_mm_control/analysis/metrics.py (``analysis.in_process.phases``): accelerating
|a_ref| > 0.05 m/s^2, peaks |a_ref| >= 0.8 max |a_ref|, the guard window 0.1 s around each
accelerating sample, constant velocity the rest while the reference moves. Every bound is the
figure this run measured (in brackets) with a 1.5x margin, or the paper's (or the issue's)
where that is tighter. The graph-level twin (from the bag) is test/system/test_paper_system.py;
the paper's own controller on the same run is test/sim/test_paper_controller.py.
"""
import numpy as np
import pytest

from zmp_mm_control.analysis.in_process import moving_phase_metrics, record_in_process

MARGIN = 1.5


@pytest.fixture(scope='module')
def run():
    rec = record_in_process('paper')
    m = moving_phase_metrics(rec)
    print('\n' + ', '.join(f'{k} {v:.5g}' for k, v in m.items() if isinstance(v, float)))
    return rec, m


def test_the_robot_stays_upright_with_margin(run):
    _, m = run
    assert not m['tipped']
    assert m['margin_true_min'] > 191.6e-3 / MARGIN        # [m] the true CoP's


def test_end_effector_tracks_every_moving_phase(run):
    _, m = run
    # the tool's figures at 8cde729 (the payload learnt into the model; 0.146 mm, 0.094 mm and
    # 0.0070 m/s before)
    assert m['tool_position_accelerating'] < MARGIN * 0.034e-3      # [m] paper < 1 mm
    assert m['tool_position_constant'] < MARGIN * 0.036e-3
    assert m['tool_velocity_moving'] < MARGIN * 0.0016      # [m/s] fig. 8's bound 0.01


def test_true_zmp_stays_at_zmp_des(run):
    """Fig. 10: the true ZMP_x error (plant CoP) under 5 mm at the 1 m/s^2 peaks (4.05 mm);
    the guard window after the pulses 6.3 mm, constant velocity 8.4 mm (both right after the
    goal's start at 1 s, while the ZMP still settles; 1.63 mm RMS)."""
    _, m = run
    assert m['zmp_x_true_peak'] < 5e-3
    assert m['zmp_x_true_guard'] < MARGIN * 6.34e-3
    assert m['zmp_x_true_constant'] < MARGIN * 8.36e-3
    assert m['zmp_x_true_constant_rms'] < MARGIN * 1.63e-3


def test_zmp_angle(run):
    """Fig. 11: the ZMP angle from the base x-axis, true (12.75 mrad) and estimate (17.3)."""
    rec, m = run
    assert m['zmp_angle_true_moving'] < 0.02                # issue 4's bound, every sample
    assert m['zmp_angle_estimate_moving'] < MARGIN * 17.3e-3
    goal = rec['t'] >= rec['goal_start']
    angle = np.arctan2(rec['cop_base'][goal, 1], rec['cop_base'][goal, 0])
    assert np.sqrt(np.nanmean(angle ** 2)) < 0.01


def test_the_zmp_estimate_follows_the_true_cop(run):
    """The DOB estimate vs the plant's CoP over every moving phase: 3.8 mm max (asserted under
    the paper's 5 mm), 0.94 mm RMS; the classic ZMP of eqs. 9-10 12.4 mm RMS (13x)."""
    _, m = run
    assert m['estimate_vs_cop_moving'] < 5e-3
    assert m['estimate_vs_cop_rms_moving'] < MARGIN * 0.94e-3
    assert m['classic_vs_cop_rms_goal'] / m['estimate_vs_cop_rms_goal'] > 13.1 / MARGIN


def test_base_velocity(run):
    """With the shaping the base follows its own reference (the integral of the shaped
    accelerations), not eq. 28's v0_cmd (0.26 m/s apart: fig. 12 does not apply): the error
    against the command it follows (0.00061 m/s)."""
    _, m = run
    assert m['base_velocity_vs_command'] < MARGIN * 0.00061
    assert m['base_velocity_vs_eq28'] > 0.1


def test_speed_scaling_stays_at_one(run):
    """The paper's trajectory is within what the robot does without slowing: the stability's
    authority over the task (core/speed_scaling.py) never engages on it."""
    rec, _ = run
    f = np.asarray(rec['speed_scaling'])
    assert f.size and np.all(f == 1.0), f'speed scaling fell to {f.min():.4f}'
