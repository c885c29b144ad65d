"""The stability controller of eqs. 28-31: signs, feed-forward, the robust atan2, validation,
and that it drives the ZMP of a simple base-plus-held-arm model to ZMP_des."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.stability import StabilityController, StabilityGains
from zmp_mm_control.core.support_polygon import support_polygon_from_urdf

POLY = support_polygon_from_urdf(RobotModel.from_urdf().urdf_text)
GAINS = StabilityGains()
CTRL = StabilityController(GAINS, POLY)
DES = np.array(GAINS.zmp_des)
ZERO = (0.0, 0.0, 0.0)


def test_zero_error_and_zero_reference_give_zero_command():
    cmd = CTRL.step(DES, DES, ZERO, ZERO, psi0=0.7)
    assert (cmd.v0_cmd, cmd.psi0dot_cmd, cmd.v0dot_cmd) == (0.0, 0.0, 0.0)


def test_zmp_ahead_of_desired_drives_the_base_forward_under_it():
    ahead = DES + [0.03, 0.0]
    cmd = CTRL.step(ahead, ahead, ZERO, ZERO, psi0=0.0)
    assert cmd.v0_cmd == pytest.approx(GAINS.k_ps * 0.03)
    assert cmd.v0_cmd > 0 and cmd.psi0dot_cmd == 0.0
    behind = DES - [0.03, 0.0]
    assert CTRL.step(behind, behind, ZERO, ZERO, psi0=0.0).v0_cmd < 0


def test_com_zmp_damping_term():
    """A ZMP behind the COM (the base accelerating forward) adds K_ds (COM_x - ZMP_x)."""
    zmp = DES - [0.02, 0.0]
    com = DES + [0.01, 0.0]
    cmd = CTRL.step(zmp, com, ZERO, ZERO, psi0=0.0)
    assert cmd.v0_cmd == pytest.approx(GAINS.k_ps * -0.02 + GAINS.k_ds * 0.03)


def test_zmp_left_of_the_axis_turns_the_base_left():
    left = DES + [0.0, 0.02]
    cmd = CTRL.step(left, DES, ZERO, ZERO, psi0=0.0)
    psi_z = math.atan2(0.02, DES[0])
    assert cmd.psi_z == pytest.approx(psi_z)
    assert cmd.psi0dot_cmd == pytest.approx(GAINS.k_ppsi * psi_z + GAINS.k_dpsi * psi_z)
    assert cmd.psi0dot_cmd > 0
    assert CTRL.step(DES - [0.0, 0.02], DES, ZERO, ZERO, psi0=0.0).psi0dot_cmd < 0


@settings(max_examples=50, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-1, 1), st.floats(-1, 1))
def test_feed_forward_is_the_reference_along_the_heading(psi, vx, vy):
    cmd = CTRL.step(DES, DES, (vx, vy, 0.3), (2 * vx, -vy, 0.0), psi0=psi)
    assert cmd.v0_cmd == pytest.approx(vx * math.cos(psi) + vy * math.sin(psi), abs=1e-12)
    assert cmd.v0dot_cmd == pytest.approx(2 * vx * math.cos(psi) - vy * math.sin(psi), abs=1e-12)
    assert cmd.psi0dot_cmd == 0.0


def test_atan2_is_robust_near_and_behind_the_base_origin():
    """The paper's angle ahead of heading_min_distance; bounded, continuous and of the right sign
    at the axle (the rear edge) and behind it, where atan2 would jump by pi."""
    x_min = GAINS.heading_min_distance
    assert CTRL.angle((0.3, 0.1)) == pytest.approx(math.atan2(0.1, 0.3))
    xs = np.linspace(-0.1, 0.1, 401)
    for y in (1e-4, -1e-4, 0.02, -0.02):
        angles = np.array([CTRL.angle((x, y)) for x in xs])
        assert np.all(np.abs(angles) < math.pi / 2)
        assert np.all(np.sign(angles) == np.sign(y))
        assert np.max(np.abs(np.diff(angles))) < 0.01   # continuous across x = 0
    assert CTRL.angle((-0.05, 1e-4)) == pytest.approx(math.atan2(1e-4, x_min))
    assert CTRL.angle((0.0, 0.0)) == 0.0


def test_off_axis_zmp_des_measures_angles_from_its_direction():
    ctrl = StabilityController(StabilityGains(zmp_des=(0.2, 0.05)), POLY)
    cmd = ctrl.step((0.2, 0.05), (0.2, 0.05), ZERO, ZERO, psi0=0.0)
    assert cmd.psi0dot_cmd == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('kwargs, culprit', [
    (dict(zmp_des=(0.5, 0.0)), 'zmp_des'),           # outside (casters at x = 0.45)
    (dict(zmp_des=(0.02, 0.0)), 'zmp_des'),          # too close to the rear edge / origin
    (dict(zmp_des=(0.2, 0.18)), 'zmp_des'),          # inside, but within the margin
    (dict(k_ps=0.0), 'k_ps'),
    (dict(k_ds=6.0), 'k_ds'),
    (dict(k_ppsi=float('nan')), 'k_ppsi'),
    (dict(k_ppsi=1.0, k_dpsi=-1.5), 'k_dpsi'),     # below -k_ppsi
])
def test_bad_gains_are_refused_naming_them(kwargs, culprit):
    with pytest.raises(ValueError, match=culprit):
        StabilityController(StabilityGains(**kwargs), POLY)


def test_it_drives_the_zmp_to_the_desired_point_on_a_simple_model():
    """Base position x (odom) behind a task that holds the arm's share mu of the mass in place:
    COM_b = c0 - mu x, ZMP_b = COM_b - kappa xdd (kappa = (h/g)(1 - mu)). The base follows
    v0_cmd through a first-order velocity loop (tau_v) and the ZMP it is given is one sample
    old (as in lockstep). The delayed acceleration feedback has the loop gain
    (K_ps - K_ds) kappa / tau_v: it must stay below 1 (here 0.56). From 5 cm off, the ZMP error
    decays
    below 0.5 mm within 6 s, and with the sign reversed (the base pushed away from the ZMP) it
    would grow: the sign convention is the stabilising one."""
    mu, kappa, tau_v, dt = 0.3, 0.045, 0.2, 1e-3
    c0 = DES[0] + 0.05

    def run(sign):
        x = v = a = 0.0
        errors = []
        for _ in range(6000):
            com = c0 - mu * x
            zmp = com - kappa * a
            cmd = CTRL.step((zmp, 0.0), (com, 0.0), ZERO, ZERO, psi0=0.0)
            a = (sign * cmd.v0_cmd - v) / tau_v
            v += a * dt
            x += v * dt
            errors.append(zmp - DES[0])
        return np.abs(np.array(errors))
    good = run(+1.0)
    assert good[-1] < 5e-4 and np.all(good[-1000:] < 1e-3)
    assert run(-1.0)[-1] > 0.05
