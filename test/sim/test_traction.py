"""The traction front (core/zmp_shaping.py, docs/zmp.md): the ZMP is kept where the wheels can
brake without slipping. The closed form is checked against a braking point mass's moment
balance; in-process, against the plant's ground truth, the payload_reversal goal spins a wheel
and throws the tool off by millimetres without it, and keeps the wheels gripping with it."""
import math

import numpy as np
import pytest

from zmp_mm_control.core.controller import ControllerConfig, WholeBodyController
from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.sim.closed_loop import tracking_errors
from zmp_mm_control.sim.scenario import first_tip, load_scenario, run_in_process

G = 9.81
# [m/s] the largest wheel slip without the front (measured 3.88: the right wheel spins back)
SLIP_SPUN = 2.0
# with it 1.5x the measured 0.230 m/s: the 30 ms the base turns back from forward to
# backward, the lighter wheel still slips (the front bounds the axle's load, not each wheel's)
SLIP_BOUND = 0.35
TOOL_BOUND = 0.078e-3   # [m] while accelerating, 1.5x the measured 0.052 mm (without: 5.88)
MARGIN_FLOOR = 0.062    # [m] least true-CoP margin, the measured 93.7 mm / 1.5 (without: -0.0)


def _grip_used(x_com, h, x_c, a):
    """Friction the wheels need [-] for a point mass M at (x_com, h) braking at a [m/s^2] on
    wheels at x = 0 and free casters at x_c: the moment balance about the wheels' axle gives
    the casters' load, the wheels carry the rest and all of M a."""
    n_c = (G * x_com + a * h) / x_c          # per unit mass
    n_w = G - n_c
    return a / n_w if n_w > 0 else math.inf


@pytest.mark.parametrize('x_com, h, mu', [(0.203, 0.435, 0.6), (0.37, 0.417, 0.6),
                                          (0.274, 0.385, 1.0), (0.30, 0.6, 0.3)])
def test_the_front_is_where_a_braking_point_mass_uses_all_the_grip(x_com, h, mu):
    shaping = WholeBodyController(RobotModel.from_urdf()).shaping
    x_w, x_c = shaping._axles
    assert (x_w, x_c) == (0.0, 0.45)
    front = shaping._traction_front(x_com, h, ControllerConfig(traction_coefficient=mu))
    lo, hi = 0.0, 50.0                      # bisect the deceleration that uses mu
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _grip_used(x_com, h, x_c, mid) < mu else (lo, mid)
    zmp = x_com + h * lo / G                # the point mass's ZMP at that deceleration
    assert front == pytest.approx(zmp, abs=1e-9)
    assert x_com < front < x_c
    assert shaping._traction_front(x_com, h, ControllerConfig(traction_coefficient=0)) == math.inf


def _run(mu):
    """payload_reversal in-process: (tip, least true margin [m], tool error while accelerating
    [m], largest wheel slip [m/s], done), all ground truth."""
    loop, log = run_in_process(load_scenario('payload_reversal'), hold=1.0, tail=1.0,
                               controller=ControllerConfig(traction_coefficient=mu))
    loop.close()
    a = log.arrays()
    goal = a['t'] >= loop.goal_start
    tool = tracking_errors(log, loop.dt, settle=loop.goal_start)['max_position_error_accel']
    # slip: a wheel's rim speed against its contact point's along the heading
    R, half = loop.model.wheel_radius, loop.model.wheel_gauge / 2.0
    v0, w = a['base_velocity'][:, 0], a['base_velocity'][:, 1]
    contact = np.stack([v0 - half * w, v0 + half * w], axis=1)       # [left, right]
    slip = np.abs(R * a['wheel_velocity'] - contact)[goal].max()
    return first_tip(log), float(a['margin'][goal].min()), tool, float(slip), loop.follower.done


@pytest.mark.slow
def test_without_the_front_a_wheel_spins_and_the_tool_is_thrown_off():
    tip, margin, tool, slip, done = _run(0.0)
    print(f'\ntraction off: margin {margin * 1e3:.1f} mm, tool {tool * 1e3:.2f} mm, '
          f'wheel slip {slip:.2f} m/s')
    assert slip > SLIP_SPUN and tool > 1e-3 and margin < 0.02


@pytest.mark.slow
def test_with_the_front_the_wheels_grip_and_the_tool_stays_on_its_reference():
    tip, margin, tool, slip, done = _run(ControllerConfig().traction_coefficient)
    print(f'\ntraction 0.6: margin {margin * 1e3:.1f} mm, tool {tool * 1e3:.3f} mm, '
          f'wheel slip {slip:.3f} m/s')
    assert tip is None and done
    assert margin > MARGIN_FLOOR
    assert tool < TOOL_BOUND
    assert slip < SLIP_BOUND
