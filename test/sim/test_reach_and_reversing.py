"""Two loops that keep the arm in its range, in-process against the plant (ground truth):
the reach loop's elbow band (a tool that rises while reaching out straightens the elbow into
the arm's singularity unless the base comes nearer) and the reverse heading loop (reversing,
the base's pursuit of the tool turns it round, the wrist roll into its limit). Each alone
keeps random goal 1:27 up; with neither (c6792fd) it fell."""
import numpy as np
import pytest

from zmp_mm_control.core.controller import ControllerConfig
from zmp_mm_control.core.stability import StabilityGains
from zmp_mm_control.core.trajectory import Limits
from zmp_mm_control.sim.campaign import (
    ANYWHERE,
    RunOptions,
    controller_options,
    draw_goal,
    run_goal,
)
from zmp_mm_control.sim.closed_loop import ClosedLoop, straight_line
from zmp_mm_control.sim.scenario import GENERATOR_LIMITS, first_tip, load_scenario


def _run(offset, limits, **controller):
    sc = load_scenario('paper')
    loop = ClosedLoop(sc.initial_arm_positions, sc.model_errors, stability=StabilityGains(),
                      controller=ControllerConfig(**controller))
    try:
        lim = Limits(**{**GENERATOR_LIMITS, **limits})
        log = loop.run(straight_line(loop.start_sample(), (0, 0, 0), lim), 1.0)
        traj = straight_line(loop.start_sample(), offset, lim)
        n = len(log.t)
        loop.run(traj, traj.duration + 2.0, log=log, start_time=loop.state.t)
        a = log.arrays()
        return {'tip': first_tip(log), 'yaw': a['base_pose'][n:, 2],
                'margin': float(np.nanmin(a['margin'][n:])),
                'error': float(np.linalg.norm(a['ee_position'] - a['ref_position'],
                                              axis=1)[n:].max())}
    finally:
        loop.close()


@pytest.mark.slow
def test_the_elbow_band_keeps_a_rising_reaching_tool_off_the_singularity():
    # random goal 1:27 (the generator accepts it): 0.26 m left and 0.20 m up while going back,
    # then 1.47 m back, at 0.97 m/s. The reach loop's band keeps the elbow in [0.9, 2.0] rad,
    # so the base keeps up with the tool; without the band (c6792fd) the elbow went through 0
    # and the robot fell 1.4 s in. The base turns round (yaw +2.9 rad); before the payload
    # estimate the wrist roll then reached its +3.0 rad stop and the plan stalled (aborted);
    # with it the goal completes
    r = run_goal(draw_goal(1, 27), RunOptions())
    print(f'\nelbow band: {r.outcome}, least true-CoP margin {r.min_margin * 1e3:.1f} mm, '
          f'tool {r.max_error_accel * 1e3:.2f} mm while accelerating')
    assert not r.fell
    assert r.outcome == 'ok', (r.outcome, r.detail)     # a change either way is news
    assert r.min_margin > 0.0093             # measured 13.9 mm
    assert r.max_error_accel < 1.23e-3       # measured 0.82 mm


@pytest.mark.slow
def test_reversing_keeps_the_heading_instead_of_turning_round():
    # 2.5 m straight back with the tool 0.15 m to the left, at 0.3 m/s
    r = _run((-2.5, 0.15, 0.0), {'linear_velocity': 0.3})
    print(f"\nreverse heading: |yaw| <= {np.abs(r['yaw']).max():.3f} rad, margin "
          f"{r['margin'] * 1e3:.0f} mm, tool {r['error'] * 1e3:.2f} mm")
    assert r['tip'] is None
    assert np.abs(r['yaw']).max() < 0.09      # measured 0.06 rad
    assert r['error'] < 0.21e-3               # measured 0.14 mm
    assert r['margin'] > 0.09                 # measured 130 mm
    off = _run((-2.5, 0.15, 0.0), {'linear_velocity': 0.3}, reverse_heading_gain=0.0)
    print(f"without: |yaw| up to {np.abs(off['yaw']).max():.2f} rad")
    assert np.abs(off['yaw']).max() > 1.7     # measured 2.63 rad: turned round


@pytest.mark.slow
def test_a_tool_wound_round_behind_the_base_is_held_not_chased():
    # random goal 1:34 of the anywhere campaign (seed 1): a 6-point tour, 15.8 m at 0.67 m/s.
    # The base falls behind; the plan is held with the tool wound 110-155 degrees round. At
    # f3e3441 the reach loop drove forward from a tool behind the mount (longer reach, more
    # drive) and the bearing loop chased it into the arm's stops: tipped at 24.3 s. Now the
    # base holds still, and the held plan is aborted as stalled, upright.
    goal = draw_goal(1, 34, ANYWHERE)
    r = run_goal(goal, RunOptions(controller_options=controller_options('default')))
    print(f"\n1:34: {r.outcome} ({r.detail[:60]}), margin {r.min_margin * 1e3:.1f} mm, "
          f"tool {r.max_error * 1e3:.2f} mm")
    assert not r.fell and r.outcome == 'aborted' and 'bearing' in r.detail
    assert r.min_margin > 0.080               # measured 119.8 mm
    assert r.max_error < 0.15e-3              # measured 0.10 mm
