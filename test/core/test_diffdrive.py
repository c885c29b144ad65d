"""Eqs. 6-8 and 21-27 of the differential drive, and what happens to a lateral base force."""
import numpy as np
import pytest

from zmp_mm_control.core import diffdrive as dd

P = dd.DiffDriveParameters(wheel_gauge=0.5, wheel_radius=0.1, total_mass=44.4,
                           wheel_inertia=0.01, yaw_inertia=3.3)


@pytest.mark.parametrize('psi', [0.0, 0.7, -2.5])
def test_jd_pinv_is_a_left_inverse(psi):
    np.testing.assert_allclose(dd.J_d_pinv(P, psi) @ dd.J_d(P, psi), np.eye(2), atol=1e-12)


def test_jk_and_its_inverse():
    np.testing.assert_allclose(dd.J_k(P) @ dd.J_k_inverse(P), np.eye(2), atol=1e-12)
    # both wheels at 10 rad/s: 1 m/s straight; right at +10, left at -10: spin 4 rad/s
    np.testing.assert_allclose(dd.J_k(P) @ [10.0, 10.0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(dd.J_k(P) @ [10.0, -10.0], [0.0, 4.0], atol=1e-12)


def test_bn_eq26_by_hand():
    # m R^2/4 + I_W + R^2/W^2 I_psi = 44.4*0.01/4 + 0.01 + 0.01/0.25*3.3 = 0.111+0.01+0.132
    np.testing.assert_allclose(dd.B_n(P), np.diag([0.253, 0.253]), atol=1e-12)


def test_wheel_velocity_controller_eq27_by_hand():
    ctrl = dd.WheelVelocityController(P, K_v=20.0)
    # command 0.5 m/s, 0.2 rad/s; accelerations 1 m/s^2, 0; wheels at 4 and 3 rad/s
    tau = ctrl.torques(np.array([0.5, 0.2]), np.array([1.0, 0.0]), np.array([4.0, 3.0]))
    # thetad_cmd = [0.5/0.1 + 0.5*0.2/0.2, 0.5/0.1 - 0.5*0.2/0.2] = [5.5, 4.5]
    # thetadd_cmd = [10, 10]; ref = 20*([5.5,4.5]-[4,3]) + 10 = [40, 40]
    np.testing.assert_allclose(tau, 0.253 * np.array([40.0, 40.0]), atol=1e-12)


def test_lateral_base_force_is_dropped():
    """A virtual force across the wheel axle produces no wheel torque and no reduced force:
    the wheels cannot push sideways, and the reduced coordinates cannot ask them to."""
    for psi in (0.0, 0.4, 2.0):
        lateral = np.array([-np.sin(psi), np.cos(psi), 0.0]) * 100.0    # [N] across the heading
        np.testing.assert_allclose(dd.J_d_pinv(P, psi) @ lateral, [0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(dd.S_b(psi).T @ lateral, [0.0, 0.0], atol=1e-12)
        forward = np.array([np.cos(psi), np.sin(psi), 0.0]) * 100.0
        tau_w = dd.J_d_pinv(P, psi) @ forward
        np.testing.assert_allclose(tau_w, [5.0, 5.0])                   # 100 N * R / 2 each
        # and back: the wheel torques give the forward force only
        np.testing.assert_allclose(dd.J_d(P, psi) @ tau_w, forward, atol=1e-12)


def test_reduced_force_mapping_preserves_power():
    rng = np.random.default_rng(0)
    for _ in range(10):
        tau_w = rng.normal(size=2)
        thetad = rng.normal(size=2)
        f = dd.wheel_torques_to_reduced_force(P, tau_w)
        assert f @ (dd.J_k(P) @ thetad) == pytest.approx(tau_w @ thetad)
        np.testing.assert_allclose(dd.reduced_force_to_wheel_torques(P, f), tau_w)
