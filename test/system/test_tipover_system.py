"""The tip-over scenario through the node graph (scripts/demo --scenario tipover): with
--no-stability the plant reports the tip; with the stability controller the robot stays
upright with a positive margin. Composed mode (every node in one process, over DDS) keeps the
two runs short; test/nodes/test_composed.py holds it identical to separate processes."""
from demo_runner import run_demo


def test_tipover_tips_without_the_stability_controller_and_not_with_it(tmp_path):
    off = run_demo(tmp_path / 'off', '--scenario', 'tipover', '--no-stability', '--composed')
    print('\n' + '\n'.join(l for l in off.output.splitlines() if 'sim time' not in l))
    on = run_demo(tmp_path / 'on', '--scenario', 'tipover', '--composed')
    print('\n' + '\n'.join(l for l in on.output.splitlines() if 'sim time' not in l))
    # the demo's exit status says a run tipped (1), after recording and analysing it
    assert off.code == 1 and on.code == 0, (off.output[-2000:], on.output[-2000:])
    assert 'robot TIPPED' in off.output and off.metrics['tipped'] is True
    assert 'robot upright' in on.output and on.metrics['tipped'] is False
    assert 'goal succeeded' in on.output
    print(f"least margin of /zmp: off {off.metrics['stability_margin_min']:.1f} mm, on "
          f"{on.metrics['stability_margin_min']:.1f} mm")
    assert on.metrics['stability_margin_min'] > 0
