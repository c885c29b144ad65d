"""Operational-space dynamics (eqs. 1-4) and dynamically consistent task priorities.

For joint-space dynamics ``M nud + h = tau`` and a task ``x' = J nu``:
- ``Lambda = (J M^-1 J^T)^-1``                         eq. 2 (task-space inertia)
- ``Jtilde = M^-1 J^T Lambda``                         eq. 4 (dynamically consistent inverse)
- ``mu = Lambda (J M^-1 h - Jdot nu)``                 eq. 1 (task-space bias forces)
- ``tau = J^T h_c + (I - J^T Jtilde^T) tau_null``      eq. 3, ``h_c = Lambda alpha_c + mu``
A torque through ``N^T = I - J^T Jtilde^T`` causes no task acceleration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class SingularTaskError(ArithmeticError):
    """The task inertia cannot be formed: J M^-1 J^T is singular (or not finite)."""

    def __init__(self, message: str, condition: float):
        super().__init__(message)
        self.condition = condition


@dataclass(frozen=True)
class TaskDynamics:
    """Operational-space quantities of one task at one instant."""
    J: np.ndarray          # (n, m) task Jacobian
    Lambda: np.ndarray     # (n, n) task-space inertia
    Jtilde: np.ndarray     # (m, n) dynamically consistent generalized inverse
    N: np.ndarray          # (m, m) null-space projector I - Jtilde J (acts on velocities)
    condition: float       # condition number of J M^-1 J^T

    @property
    def NT(self) -> np.ndarray:
        """(m, m) torque null-space projector I - J^T Jtilde^T of eq. 3."""
        return self.N.T


def task_dynamics(J: np.ndarray, M_inv: np.ndarray, max_condition: float = 1e8) -> TaskDynamics:
    """Lambda, Jtilde and N of eqs. 2-4 for the task Jacobian J and the inverse inertia M^-1.

    Raises SingularTaskError when J M^-1 J^T is worse conditioned than `max_condition`.
    """
    Lambda_inv = J @ M_inv @ J.T
    if not np.all(np.isfinite(Lambda_inv)):
        raise SingularTaskError('task inertia is not finite', float('inf'))
    eig = np.linalg.eigvalsh(0.5 * (Lambda_inv + Lambda_inv.T))
    condition = float(eig[-1] / eig[0]) if eig[0] > 0 else float('inf')
    if not condition < max_condition:
        raise SingularTaskError(f'task is singular: cond(J M^-1 J^T) = {condition:.3g}',
                                condition)
    Lambda = np.linalg.inv(Lambda_inv)
    Lambda = 0.5 * (Lambda + Lambda.T)
    Jtilde = M_inv @ J.T @ Lambda
    N = np.eye(J.shape[1]) - Jtilde @ J
    return TaskDynamics(J=J, Lambda=Lambda, Jtilde=Jtilde, N=N, condition=condition)


def task_bias_force(task: TaskDynamics, M_inv: np.ndarray, h: np.ndarray,
                    drift: np.ndarray) -> np.ndarray:
    """mu of eq. 1: Lambda (J M^-1 h - Jdot nu); drift = Jdot nu."""
    return task.Lambda @ (task.J @ M_inv @ h - drift)
