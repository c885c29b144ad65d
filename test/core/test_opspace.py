"""Invariants of the operational-space dynamics and the reduced (nonholonomic) model."""
import numpy as np
import pinocchio as pin
import pytest

from zmp_mm_control.core import diffdrive as dd
from zmp_mm_control.core.controller import NU, WholeBodyController
from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.opspace import SingularTaskError, task_dynamics


@pytest.fixture(scope='module')
def controller():
    return WholeBodyController(RobotModel.from_urdf())


def random_state(model, rng):
    q = model.random_configuration(rng)
    nu = rng.normal(scale=0.5, size=NU)
    return q, nu


def test_lambda_is_spd_and_jtilde_inverts_j(controller):
    rng = np.random.default_rng(10)
    for _ in range(20):
        q, nu = random_state(controller.model, rng)
        rd = controller.reduced_dynamics(q, nu)
        task = task_dynamics(rd.J, np.linalg.inv(rd.M))
        np.testing.assert_allclose(task.Lambda, task.Lambda.T, atol=1e-9)
        assert np.linalg.eigvalsh(task.Lambda).min() > 0
        np.testing.assert_allclose(rd.J @ task.Jtilde, np.eye(rd.J.shape[0]), atol=1e-9)


def test_null_space_torque_causes_no_task_acceleration_full_model():
    """Holonomic 10-dof model, pinocchio's forward dynamics (ABA) as the judge."""
    model = RobotModel.from_urdf()
    rng = np.random.default_rng(11)
    for _ in range(10):
        q = model.random_configuration(rng)
        v = rng.normal(scale=0.5, size=10)
        A = model.mass_matrix(q)
        J = model.ee_jacobian(q)
        task = task_dynamics(J, np.linalg.inv(A))
        tau = rng.normal(scale=5.0, size=10)
        tau0 = rng.normal(scale=50.0, size=10)
        a1 = pin.aba(model.model, model.data, q, v, tau)
        a2 = pin.aba(model.model, model.data, q, v, tau + task.NT @ tau0)
        np.testing.assert_allclose(J @ a1, J @ a2, atol=1e-8)
        assert np.linalg.norm(a1 - a2) > 1e-3      # the null-space torque does move the robot


def test_reduced_dynamics_match_pinocchio_constrained_forward_dynamics(controller):
    """M_r nud + h_r = tau_r against pinocchio's KKT solve with the no-sideslip constraint."""
    model = controller.model
    rng = np.random.default_rng(12)
    spin = controller._wheel_spin_inertia
    for _ in range(10):
        q, nu = random_state(model, rng)
        rd = controller.reduced_dynamics(q, nu)
        tau_r = rng.normal(scale=10.0, size=NU)
        # pinocchio: generalized force S^-T-consistent: tau_full with S^T tau_full = tau_r.
        yaw = q[2]
        tau_full = np.zeros(10)
        tau_full[:3] = dd.S_b(yaw) @ tau_r[:2]        # S_b^T S_b = I
        tau_full[3:] = tau_r[2:]
        C = np.zeros((1, 10))
        C[0, :2] = [-np.sin(yaw), np.cos(yaw)]
        gamma = np.array([-nu[1] * nu[0]])              # Cdot qdot = -psi0_dot v0
        qdd = pin.forwardDynamics(model.model, model.data, q, rd.qdot, tau_full, C, gamma)
        # The reduced model without the wheels' spin inertia must agree exactly.
        M_no_spin = rd.M.copy()
        M_no_spin[:2, :2] -= spin
        nud = np.linalg.solve(M_no_spin, tau_r - rd.h)
        np.testing.assert_allclose(rd.S @ nud + rd.Sdot_nu, qdd, atol=1e-8)


def test_singular_task_is_reported():
    J = np.array([[1.0, 0.0], [1.0, 0.0]])
    with pytest.raises(SingularTaskError):
        task_dynamics(J, np.eye(2))
