"""scripts/analyse (zmp_mm_control.cli.analyse): outputs, options, compare, truncated bags, exit
codes."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from synthetic_run import Injected, cached_run, truncated_copy

from zmp_mm_control.cli.analyse import main


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    a, _ = cached_run(tmp_path_factory, 'default')
    b, _ = cached_run(tmp_path_factory, 'worse', injected=Injected(
        ee_offset_accel=(0.0, 0.0, 0.002), zmp_x_error_accel=0.008, base_v_error_accel=0.06))
    return a, b


def test_single_run_table_figures_report_and_json(bags, tmp_path, capsys):
    out = tmp_path / 'out'
    assert main([str(bags[0]), '--output', str(out), '--json', str(tmp_path / 'm.json')]) == 0
    text = capsys.readouterr().out
    assert 'EE position error, max accelerating' in text and '< 1 mm' in text
    assert f'report:  {out / "report.html"}' in text
    assert f'metrics: {tmp_path / "m.json"}' in text
    doc = json.loads((tmp_path / 'm.json').read_text())
    assert doc['metrics']['ee_position_error_accel_max']['value'] == pytest.approx(0.5)
    assert doc['truncated'] is False
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert len(pngs) == 14 and 'fig13_zmp_path.png' in pngs and 'speed_scaling.png' in pngs
    page = (out / 'report.html').read_text()
    for name in pngs:
        assert f'<img src="{name}"' in page
    assert '&lt; 5 mm at 1 m/s^2 peaks' in page and 'ZMP_des = (0.2, 0) m' in page
    # the base follows its shaped reference by default: fig. 12's bound is of eq. 28's v0_cmd
    assert '&lt; 0.051 m/s' not in page


def test_default_output_is_beside_the_bag_and_no_figures_draws_none(bags, tmp_path, capsys):
    import shutil
    bag = shutil.copytree(bags[0], tmp_path / 'run1')
    assert main([str(bag), '--no-figures', '--zmp-des', '0.21', '0']) == 0
    out = tmp_path / 'run1_analysis'
    assert not list(out.glob('*.png'))
    assert (out / 'report.html').is_file()
    doc = json.loads((out / 'metrics.json').read_text())
    assert doc['settings']['zmp_des'] == [0.21, 0.0]
    assert doc['metrics']['zmp_x_error_const_max']['value'] == pytest.approx(10.0, abs=1e-6)
    assert 'figures:' not in capsys.readouterr().out


@pytest.mark.parametrize('form', ['positional', 'compare-only'])
def test_compare_side_by_side(bags, tmp_path, capsys, form):
    a, b = map(str, bags)
    argv = [a, '--compare', b] if form == 'positional' else ['--compare', a, b]
    out = tmp_path / 'cmp'
    assert main(argv + ['--labels', 'stab on', 'stab off', '-o', str(out), '--no-figures',
                        '--no-shaping']) == 0
    text = capsys.readouterr().out
    header = text.splitlines()[0]
    assert 'stab on' in header and 'stab off' in header
    row = next(l for l in text.splitlines() if l.startswith('Base velocity error vs eq. 28'))
    assert '0.03' in row and '0.06' in row and 'ok / ABOVE' in row
    doc = json.loads((out / 'metrics.json').read_text())
    assert doc['labels'] == ['stab on', 'stab off']
    vals = [r['metrics']['ee_position_error_accel_max']['value'] for r in doc['runs']]
    assert vals == [pytest.approx(0.5), pytest.approx(2.0)]


def test_compare_labels_default_to_bag_names(bags, tmp_path, capsys):
    out = tmp_path / 'cmp'
    assert main([str(bags[0]), '--compare', str(bags[1]), '-o', str(out), '--no-figures']) == 0
    header = capsys.readouterr().out.splitlines()[0]
    assert 'default' in header and 'worse' in header
    page = (out / 'report.html').read_text()
    assert 'default vs worse' in page and 'not drawn (<code>--no-figures</code>)' in page


def test_bad_arguments_exit_2(bags):
    with pytest.raises(SystemExit) as exc:
        main([str(bags[0]), '--compare', str(bags[1]), '--labels', 'only-one'])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main([str(bags[0]), '--accel-threshold', '0'])
    assert exc.value.code == 2


def test_truncated_bag_is_analysed_up_to_what_is_readable(bags, tmp_path, capsys):
    cut = truncated_copy(bags[0], tmp_path / 'cut', 0.5)
    assert main([str(cut), '-o', str(tmp_path / 'out'), '--no-figures']) == 0
    captured = capsys.readouterr()
    assert 'is truncated' in captured.err and 'analysed what is readable' in captured.err
    doc = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert doc['truncated'] is True
    assert any('truncated' in w or 'without a footer' in w for w in doc['warnings'])
    assert 0.7 < doc['duration_s'] < 3.5                # the first half of a 4 s run
    assert doc['metrics']['ee_position_error_accel_max']['value'] == pytest.approx(0.5)
    assert doc['metrics']['base_velocity_error_max']['value'] == pytest.approx(0.03)


def test_unreadable_bags_exit_1_with_a_clear_message(bags, tmp_path, capsys):
    assert main([str(tmp_path / 'nothing_here')]) == 1
    assert 'does not exist' in capsys.readouterr().err
    (tmp_path / 'x.mcap').write_bytes(b'not a bag at all')
    assert main([str(tmp_path / 'x.mcap')]) == 1
    assert 'not an MCAP file' in capsys.readouterr().err
    head = truncated_copy(bags[0], tmp_path / 'head', 0.0005)     # the magic and little more
    assert main([str(head)]) == 1
    assert 'nothing is readable: the file is cut short' in capsys.readouterr().err
    from zmp_mm_control.bag.types import default_qos_dict
    from zmp_mm_control.bag.writer import BagWriter
    with BagWriter(tmp_path / 'other') as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String', [default_qos_dict()])
        bag.write('/chatter', 0, b'\x00\x01\x00\x00\x01\x00\x00\x00\x00')
    assert main([str(tmp_path / 'other')]) == 1
    assert "holds none of the analysis topics (found: ['/chatter'])" in capsys.readouterr().err
    assert main([str(bags[0]), '--compare', str(tmp_path / 'nothing_here')]) == 1


def test_the_module_runs_as_a_program(bags, tmp_path):
    ok = subprocess.run([sys.executable, '-m', 'zmp_mm_control.cli.analyse', '--help'],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and '--compare' in ok.stdout and '--zmp-des' in ok.stdout
    bad = subprocess.run([sys.executable, '-m', 'zmp_mm_control.cli.analyse',
                          str(tmp_path / 'missing')], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and 'cannot read bag' in bad.stderr
