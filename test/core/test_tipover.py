"""The tip-over scenarios (config/scenarios/tipover*.yaml) in the in-process loop, measured
against the world's ground truth (the plant's ``tipped`` flag, the true centre of pressure and
its signed distance to the support polygon):

* stability controller off (the base follows the reference's feed-forward): the plant reports
  tipped, and the true CoP has reached the polygon's edge by then;
* the default stability controller on (eqs. 28-31, ``StabilityGains()``): upright all the way,
  the true CoP strictly inside the polygon at every tick.

Default controller and gains, default plant; the scenario sets only the plant's conditions (arm,
payload) and the goal. ``tipover``: the payload carried sideways (the COM leaves over the left
edge without control); ``tipover_dash``: a fast forward dash and hard stop (7.5 kg reached
forward, 2.75 m/s^2): the reach loops and speed scaling keep it upright.
"""
import time

import numpy as np
import pytest

from zmp_mm_control.sim.scenario import first_tip, load_scenario, run_in_process

EDGE = 2e-3     # [m] the true CoP this close to an edge is on it (contact compliance)


@pytest.fixture(scope='module')
def scenario():
    return load_scenario('tipover')


@pytest.fixture(scope='module')
def dash():
    return load_scenario('tipover_dash')


def _run(scenario, stability: bool):
    start = time.perf_counter()
    loop, log = run_in_process(scenario, stability=stability)
    wall = time.perf_counter() - start
    loop.close()
    a = log.arrays()
    return loop, a, first_tip(log), wall


def test_without_stability_control_the_robot_tips_over(scenario):
    """The plant reports the tip (a wheel off the ground: with the payload out to the left the
    COM crosses the support's diagonal and the rear right wheel lifts first), and the true CoP
    goes on to reach the polygon's edge as the robot falls about it."""
    loop, a, t_tip, wall = _run(scenario, stability=False)
    t, margin, cop = a['t'], a['margin'], a['cop_base']
    assert t_tip is not None, 'the plant never reported tipped'
    assert t_tip > loop.goal_start, 'tipped before the goal started: the set-up, not the motion'
    i_min = int(np.nanargmin(margin))
    print(f'\nstability off: tipped at t = {t_tip:.3f} s (goal from {loop.goal_start:.3f} s, '
          f'{loop.trajectory.duration:.3f} s); least margin {margin[i_min] * 1e3:+.2f} mm at '
          f't = {t[i_min]:.3f} s, true CoP ({cop[i_min, 0]:+.4f}, {cop[i_min, 1]:+.4f}) m in '
          f'base_link; wall {wall:.1f} s')
    assert margin[i_min] <= EDGE, 'the true CoP never reached the edge of the polygon'
    assert t[i_min] > loop.goal_start


def test_with_stability_control_the_robot_stays_upright(scenario):
    _check_upright(*_run(scenario, stability=True))


def test_with_stability_control_the_dash_stays_upright(dash):
    loop, a, t_tip, wall = _run(dash, stability=True)
    _check_upright(loop, a, t_tip, wall)
    # the tool against the (scaled) reference while it accelerates: measured 0.052 mm (1.20 mm
    # before the controller learnt the 7.5 kg payload into its model; the bound 1 mm)
    error = np.linalg.norm(a['ee_position'] - a['ref_position'], axis=1)
    accelerating = np.linalg.norm(a['ref_acceleration'], axis=1) > 0.05
    print(f'tool {error[accelerating].max() * 1e3:.3f} mm while accelerating')
    assert error[accelerating].max() < 0.078e-3


def _check_upright(loop, a, t_tip, wall):
    t, margin, cop = a['t'], a['margin'], a['cop_base']
    i_min = int(np.argmin(margin))
    print(f'\nstability on: tipped: {t_tip}; least margin {margin[i_min] * 1e3:+.2f} mm at '
          f't = {t[i_min]:.3f} s, true CoP ({cop[i_min, 0]:+.4f}, {cop[i_min, 1]:+.4f}) m in '
          f'base_link; modes {sorted(set(a["mode"]))}; wall {wall:.1f} s')
    assert t_tip is None
    assert np.all(np.isfinite(cop)), 'contact lost (CoP undefined) at some tick'
    assert margin.min() > EDGE
    assert set(a['mode']) == {'tracking'}
    # and it is not just standing still: the goal was carried out
    assert np.linalg.norm(a['ee_position'][-1] - a['ref_position'][-1]) < 0.02
