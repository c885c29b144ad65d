"""Figures 5-13 and the ZMP-estimate figure: files, titles, labelled axes with units, legends,
the desired value where the paper shows one, the data they claim to show; compare overlays."""
from __future__ import annotations

import re

import numpy as np
import pytest
from synthetic_run import Injected, cached_run, write_run

from zmp_mm_control.analysis.arrays import load_run
from zmp_mm_control.analysis.figures import FIGURES, make_figures, save_figures
from zmp_mm_control.analysis.metrics import derive

UNIT = re.compile(r'\[[^\]]+\]')
PAPER_FIGURES = {'fig05_position': 5, 'fig06_velocity': 6, 'fig07_position_error': 7,
                 'fig08_velocity_error': 8, 'fig09_acceleration': 9, 'fig10_zmp_x': 10,
                 'fig11_zmp_angle': 11, 'fig12_base_velocity': 12, 'fig13_zmp_path': 13}
WITH_DESIRED = set(PAPER_FIGURES) | {'zmp_estimate'}


@pytest.fixture(scope='module')
def single(tmp_path_factory):
    path, truth = cached_run(tmp_path_factory, 'default')
    figures, skipped = make_figures([('run', derive(load_run(path)))])
    return figures, skipped, truth


@pytest.fixture(scope='module')
def compared(tmp_path_factory):
    a, _ = cached_run(tmp_path_factory, 'default')
    b, _ = cached_run(tmp_path_factory, 'worse', injected=Injected(
        ee_offset_accel=(0.0, 0.0, 0.002), zmp_x_error_accel=0.008, base_v_error_accel=0.06))
    items = [('A on', derive(load_run(a))), ('B off', derive(load_run(b)))]
    figures, skipped = make_figures(items)
    return figures, skipped


def _lines(fig, gid=None):
    return [l for ax in fig.axes for l in ax.get_lines() if gid is None or l.get_gid() == gid]


def test_every_figure_is_drawn_from_a_complete_run(single):
    figures, skipped, _ = single
    assert skipped == {}
    assert set(figures) == set(FIGURES)


@pytest.mark.parametrize('name', sorted(FIGURES))
def test_axes_have_unit_labels_and_legends_and_the_title_names_the_figure(single, name):
    fig = single[0][name]
    title = fig.get_suptitle()
    if name in PAPER_FIGURES:
        assert title.startswith(f'Fig. {PAPER_FIGURES[name]} ')
    else:
        assert 'not in the paper' in title
    assert fig.axes
    for ax in fig.axes:
        assert UNIT.search(ax.get_ylabel()), (name, ax.get_ylabel())
        if ax.get_xlabel():          # stacked axes share the bottom one's time axis
            assert UNIT.search(ax.get_xlabel()), (name, ax.get_xlabel())
        legend = ax.get_legend()
        assert legend is not None and len(legend.get_texts()) >= 2, name
        labels = {t.get_text() for t in legend.get_texts()}
        assert all(labels), name
    assert UNIT.search(fig.axes[-1].get_xlabel())
    if name in WITH_DESIRED:
        assert _lines(fig, 'desired'), f'{name} shows no desired value'


def test_position_error_figure_shows_the_injected_offset(single):
    fig = single[0]['fig07_position_error']
    ax_y = fig.axes[1]
    data = [l for l in ax_y.get_lines() if l.get_label() == 'error y'][0]
    assert np.max(data.get_ydata()) == pytest.approx(0.5, abs=1e-9)        # [mm]
    zero = [l for l in ax_y.get_lines() if l.get_gid() == 'desired'][0]
    assert set(np.asarray(zero.get_ydata(), dtype=float)) == {0.0}
    bounds = {float(l.get_ydata()[0]) for l in ax_y.get_lines() if l.get_gid() == 'paper'}
    assert bounds == {1.0, -1.0}
    shaded = [p for p in ax_y.patches if p.get_gid() == 'phase']
    assert len(shaded) == 4                                           # four acceleration phases


def test_zmp_x_figure_has_zmp_des_and_both_zmps(single):
    fig = single[0]['fig10_zmp_x']
    ax_a = fig.axes[0]
    des = [l for l in ax_a.get_lines() if l.get_gid() == 'desired'][0]
    assert float(des.get_ydata()[0]) == pytest.approx(200.0)                 # [mm]
    labels = [l.get_label() for l in ax_a.get_lines()]
    assert 'ZMP_x true (CoP)' in labels and 'ZMP_x estimate (DOB)' in labels
    true = [l for l in ax_a.get_lines() if l.get_label() == 'ZMP_x true (CoP)'][0]
    assert np.max(true.get_ydata()) == pytest.approx(203.0, abs=1e-6)


def test_zmp_path_is_drawn_on_the_support_polygon(single):
    fig = single[0]['fig13_zmp_path']
    poly = [l for l in _lines(fig) if l.get_gid() == 'polygon']
    assert len(poly) == 1 and len(poly[0].get_xdata()) == 5          # closed rectangle
    star = _lines(fig, 'desired')[0]
    assert (star.get_xdata()[0], star.get_ydata()[0]) == (0.2, 0.0)
    for ax in fig.axes:
        assert UNIT.search(ax.get_xlabel()) and UNIT.search(ax.get_ylabel())


def test_compare_overlays_both_runs_on_every_time_axes(compared):
    figures, skipped = compared
    assert skipped == {}
    for name, fig in figures.items():
        labels = ' '.join(l.get_label() for l in _lines(fig))
        assert '(A on)' in labels and '(B off)' in labels, name
        for ax in fig.axes:
            if name in ('fig09_acceleration',):
                continue
            legend = {t.get_text() for t in ax.get_legend().get_texts()}
            assert any('(A on)' in t for t in legend) and any('(B off)' in t for t in legend), \
                (name, legend)
    # one reference, drawn once: the second run's command is identical
    fig5 = figures['fig05_position']
    assert len([l for l in fig5.axes[0].get_lines() if l.get_gid() == 'desired']) == 1
    ax_z = figures['fig07_position_error'].axes[2]
    b = [l for l in ax_z.get_lines() if l.get_label().endswith('(B off)')][0]
    assert np.max(b.get_ydata()) == pytest.approx(2.0, abs=1e-9)


def test_figures_are_written_as_png_and_missing_data_is_skipped_with_a_reason(tmp_path):
    write_run(tmp_path / 'part', duration=1.0,
              topics={'/reference', '/ground_truth/ee_pose', '/zmp', '/odom'})
    items = [('part', derive(load_run(tmp_path / 'part')))]
    paths, skipped = save_figures(items, tmp_path / 'out', dpi=50)
    assert set(skipped) == {'fig12_base_velocity', 'zmp_estimate', 'stability_margin',
                            'speed_scaling'}
    assert '/controller/base_command' in skipped['fig12_base_velocity']
    assert {'fig05_position', 'fig10_zmp_x', 'fig13_zmp_path'} <= set(paths)
    for path in paths.values():
        data = path.read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 5_000
    assert sorted(p.name for p in (tmp_path / 'out').iterdir()) == sorted(
        f'{n}.png' for n in paths)


def test_a_run_that_fell_over_still_gets_every_figure(tmp_path):
    """A tipped robot loses ground contact: the CoP is NaN from then on. fig13 once set its
    axis limits from a NaN spread and the whole analysis (and scripts/demo) died."""
    write_run(tmp_path / 'fell', duration=3.0, injected=Injected(tipped_at=2.0, cop_lost_at=2.0))
    items = [('fell', derive(load_run(tmp_path / 'fell')))]
    figures, skipped = make_figures(items)
    assert not skipped, skipped
    assert 'fig13_zmp_path' in figures
    ax_b = figures['fig13_zmp_path'].axes[1]
    assert np.all(np.isfinite(ax_b.get_xlim()))
