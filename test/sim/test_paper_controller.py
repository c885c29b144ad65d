"""The paper's own stability controller (eqs. 28-30 as published, ``zmp_shaping=False``) on the
paper run in-process, judged against the plant's ground truth: the ablation of docs/zmp.md.

Every bound is the figure this run measured (in brackets) with a 1.5x margin, or a physical
bound that is stated. The paper's controller meets fig. 7/8's tool bounds and fig. 12's base
velocity bound (against eq. 28's v0_cmd, which is what its base follows), and misses fig. 10's
5 mm at the 1 m/s^2 peaks by a factor of ten: eq. 30 accelerates the whole robot with the tool
(its COM 0.43 m high moves the ZMP by h/g = 44 mm per m/s^2), and eq. 28 is a velocity law fed
a ZMP one sample old. Phases: ``analysis.in_process.phases`` (the analysis' definitions)."""
import pytest

from zmp_mm_control.analysis.in_process import moving_phase_metrics, record_in_process

MARGIN = 1.5


@pytest.fixture(scope='module')
def figures():
    m = moving_phase_metrics(record_in_process('paper', zmp_shaping=False))
    print('\n' + ', '.join(f'{k} {v:.5g}' for k, v in m.items() if isinstance(v, float)))
    return m


def test_the_tool_tracks_within_fig_7_and_8(figures):
    # at 8cde729, the payload learnt into the model (0.136 mm, 0.078 mm, 0.0056 m/s before)
    assert figures['tool_position_accelerating'] < MARGIN * 0.035e-3      # [m] paper < 1 mm
    assert figures['tool_position_constant'] < MARGIN * 0.032e-3
    assert figures['tool_velocity_moving'] < MARGIN * 0.0013              # [m/s] paper 0.01


def test_the_base_follows_eq_28_within_fig_12(figures):
    """Its base follows eq. 28's v0_cmd: the command and the error are those of fig. 12."""
    assert figures['base_velocity_vs_eq28'] == figures['base_velocity_vs_command']
    assert figures['base_velocity_vs_eq28'] < MARGIN * 0.0261             # paper < 0.051


def test_the_true_zmp_misses_5_mm_at_the_peaks_by_the_dynamic_shift(figures):
    """51 mm at the peaks, in the band of h/g * 1 m/s^2 = 44 mm (the robot's COM height over
    g) the base's own acceleration produces: above 30 mm, below 1.5x the measured figure."""
    assert 30e-3 < figures['zmp_x_true_peak'] < MARGIN * 51.2e-3
    assert figures['zmp_x_true_constant'] < MARGIN * 11.6e-3
    assert figures['zmp_x_true_guard'] < MARGIN * 15.5e-3
    assert figures['zmp_angle_true_moving'] < MARGIN * 0.0474            # [rad]
    assert figures['margin_true_min'] > 156.6e-3 / MARGIN                # [m] true CoP
    assert not figures['tipped']


def test_the_zmp_estimate_follows_the_true_cop(figures):
    """The DOB estimate against the plant's CoP, every moving phase (5.9 mm max, 1.33 mm RMS;
    the classic ZMP of eqs. 9-10 12.5 mm RMS)."""
    assert figures['estimate_vs_cop_moving'] < MARGIN * 5.9e-3
    assert figures['estimate_vs_cop_rms_moving'] < MARGIN * 1.33e-3
    ratio = figures['classic_vs_cop_rms_goal'] / figures['estimate_vs_cop_rms_goal']
    assert ratio > 9.4 / MARGIN
