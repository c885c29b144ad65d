"""Two loops that keep the arm in its range, in-process against the plant (ground truth):
the reach loop's elbow band (a tool that rises while reaching out straightens the elbow into
the arm's singularity unless the base comes nearer) and the reverse heading loop (reversing,
the base's pursuit of the tool turns it round, the wrist roll into its limit)."""
import numpy as np
import pytest

from zmp_mm_control.core.controller import ControllerConfig
from zmp_mm_control.core.stability import StabilityGains
from zmp_mm_control.core.trajectory import Limits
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
        n, t0, elbow = len(log.t), loop.state.t, []
        while loop.state.t - t0 < traj.duration + 2.0 and first_tip(log) is None:
            loop.run(traj, 0.01, log=log, start_time=t0)
            elbow.append(float(loop.state.position[3]))
        a = log.arrays()
        return {'tip': first_tip(log), 'elbow': np.array(elbow), 'yaw': a['base_pose'][n:, 2],
                'margin': float(np.nanmin(a['margin'][n:])), 'plan_time': a['plan_time'][-1],
                'duration': traj.duration,
                'error': float(np.linalg.norm(a['ee_position'] - a['ref_position'],
                                              axis=1)[n:].max())}
    finally:
        loop.close()


@pytest.mark.slow
def test_a_rising_tool_brings_the_base_nearer_instead_of_straightening_the_elbow():
    # 0.3 m forward and 0.25 m up at the generator's default limits
    r = _run((0.3, 0.0, 0.25), {})
    print(f"\nelbow band: least elbow {r['elbow'].min():.3f} rad, margin {r['margin'] * 1e3:.0f} "
          f"mm, tool {r['error'] * 1e3:.2f} mm")
    assert r['tip'] is None
    assert r['elbow'].min() > 0.5             # measured 0.580; the band's end is 0.6
    assert r['margin'] > 0.09                 # measured 135 mm
    assert r['plan_time'] == pytest.approx(r['duration'])          # done
    assert r['error'] < 6.3e-3                # measured 4.2 mm (as the scaling stops it)
    off = _run((0.3, 0.0, 0.25), {}, reach_elbow_min=0.0)   # the band at the straight elbow
    print(f"without: least elbow {off['elbow'].min():.3f} rad, tipped at {off['tip']}")
    assert off['tip'] is not None             # measured: the elbow to 0.11 rad, tipped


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
