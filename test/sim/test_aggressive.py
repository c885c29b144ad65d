"""Goals beyond the paper's speed, in-process, against the plant's ground truth: lines forward,
backward, sideways and diagonal at 0.5-1.0 m/s and 1.5-3 m/s^2, a closed loop at the
generator's default limits that turns the base around, a loop and payload goals that stop and
turn back at the generator's upper limits, and goals anywhere on the floor: 2 m to the side, 2
m behind and on to the right (config/scenarios/fast_*.yaml, brisk_forward.yaml,
curve_around.yaml, payload_*.yaml, side_left_2m.yaml, behind_2m.yaml). With the default
controller (ZMP shaping, reach loops, speed scaling) each goal completes, the plant never
reports a tip, the true CoP stays inside the support polygon at every tick, and the tool stays
within 0.10 mm of the (scaled) reference while it accelerates (1.5x the measured; the issue's
bound is 1 mm). Without the authority (and without the generator's stability check, which
re-times the goals too fast for its prediction) some of them are lost: no stability control tips
on three, the paper's controller (eqs. 28-30, no shaping, no speed scaling) loses the tool on two
(test_without_the_authority_*).
"""
import time

import numpy as np
import pytest

from zmp_mm_control.sim.scenario import first_tip, load_scenario, run_in_process

SCENARIOS = ['fast_forward', 'fast_backward', 'fast_sideways', 'fast_sideways_right',
             'fast_diagonal', 'brisk_forward', 'curve_around', 'fast_loop', 'payload_reversal',
             'payload_zigzag', 'side_left_2m', 'behind_2m']
MARGIN_FLOOR = 0.054    # [m] true CoP at least this far inside (measured >= 80.7 mm, / 1.5)
TOOL_BOUND = 0.10e-3    # [m] while accelerating: measured <= 0.068 mm (the bound: 1 mm)


def _run(name, **kwargs):
    start = time.perf_counter()
    loop, log = run_in_process(load_scenario(name), hold=2.0, tail=1.0, **kwargs)
    loop.close()
    a = log.arrays()
    goal = a['t'] >= loop.goal_start
    err = np.linalg.norm(a['ee_position'] - a['ref_position'], axis=1)
    accel = np.linalg.norm(a['ref_acceleration'], axis=1) > 0.05
    f = a['speed_scaling']
    return dict(tip=first_tip(log), margin=float(np.nanmin(a['margin'][goal])),
                cop_finite=bool(np.all(np.isfinite(a['cop_base'][goal]))),
                err_accel=float(err[goal & accel].max()) if np.any(goal & accel) else 0.0,
                err_max=float(err[goal].max()), done=loop.follower.done,
                duration=loop.trajectory.duration, f_min=float(f.min()),
                time_lost=float(np.sum(1.0 - f) * loop.dt), wall=time.perf_counter() - start)


@pytest.mark.slow
@pytest.mark.parametrize('name', SCENARIOS)
def test_the_default_controller_survives(name):
    r = _run(name)
    print(f"\n{name}: tip {r['tip']}, least true margin {r['margin'] * 1e3:.1f} mm, tool "
          f"{r['err_accel'] * 1e3:.3f} mm accelerating ({r['err_max'] * 1e3:.3f} max), plan "
          f"{r['duration']:.2f} s + {r['time_lost']:.2f} s lost to scaling (f >= "
          f"{r['f_min']:.2f}); wall {r['wall']:.0f} s")
    assert r['tip'] is None
    assert r['cop_finite'], 'a wheel left the ground (no contact CoP)'
    assert r['margin'] > MARGIN_FLOOR
    assert r['err_accel'] < TOOL_BOUND
    assert r['done'], 'the plan did not complete'


# Measured in-process: no stability control tips at 3.39 / 3.11 / 3.22 s (and curve_around at
# 7.33 s: left out, its fall takes a minute to simulate)
TIPPED_WITHOUT_STABILITY = ['fast_sideways', 'fast_sideways_right', 'fast_loop']
# ... and the paper's controller leaves the tool 1.6 m (fast_loop: the true CoP 0.7 mm past the
# edge) and 2.8 mm (fast_diagonal) off its reference while accelerating
LOST_BY_THE_PAPER = {'fast_loop': 1.0, 'fast_diagonal': 1.4e-3}   # [m] more than this


@pytest.mark.slow
@pytest.mark.parametrize('name', TIPPED_WITHOUT_STABILITY)
def test_without_the_authority_no_stability_control_tips(name):
    r = _run(name, stability=False, stability_check=False)
    print(f"\n{name}, no stability control: tip {r['tip']}, least true margin "
          f"{r['margin'] * 1e3:.1f} mm")
    assert r['tip'] is not None


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(LOST_BY_THE_PAPER))
def test_without_the_authority_the_paper_controller_loses_the_tool(name):
    r = _run(name, zmp_shaping=False, speed_scaling=False, stability_check=False)
    print(f"\n{name}, the paper's controller: tool {r['err_accel'] * 1e3:.2f} mm accelerating, "
          f"least true margin {r['margin'] * 1e3:.1f} mm")
    assert r['err_accel'] > LOST_BY_THE_PAPER[name]
