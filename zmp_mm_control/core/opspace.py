"""Operational-space dynamics (eqs. 1-4) and dynamically consistent task priorities.

For joint-space dynamics ``M nud + h = tau`` and a task ``x' = J nu``:
- ``Lambda = (J M^-1 J^T)^-1``                         eq. 2 (task-space inertia)
- ``Jtilde = M^-1 J^T Lambda``                         eq. 4 (dynamically consistent inverse)
- ``mu = Lambda (J M^-1 h - Jdot nu)``                 eq. 1 (task-space bias forces)
- ``tau = J^T h_c + (I - J^T Jtilde^T) tau_null``      eq. 3, ``h_c = Lambda alpha_c + mu``
A torque through ``N^T = I - J^T Jtilde^T`` causes no task acceleration.
"""
from __future__ import annotations

import math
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
    M_inv_JT = M_inv @ J.T
    Lambda_inv = J @ M_inv_JT
    if not np.isfinite(Lambda_inv).all():
        raise SingularTaskError('task inertia is not finite', float('inf'))
    Lambda, condition = _inverse_if_well_conditioned(Lambda_inv, max_condition)
    Jtilde = M_inv_JT @ Lambda
    N = Jtilde @ J
    N *= -1.0
    N.flat[::N.shape[0] + 1] += 1.0       # I - Jtilde J without building I
    return TaskDynamics(J=J, Lambda=Lambda, Jtilde=Jtilde, N=N, condition=condition)


def _inverse_if_well_conditioned(A: np.ndarray, max_condition: float
                                 ) -> tuple[np.ndarray, float]:
    """(the symmetrised A^-1, cond(A)) of a nearly symmetric A (J M^-1 J^T up to rounding).

    SingularTaskError unless 0 < cond < max_condition, the exact condition number from the
    eigenvalues of A's symmetric part as before (the brake decision must not move). 2 x 2 (the
    base task) in closed form: numpy's per-call overhead would be most of its cost. (An
    eigendecomposition giving the inverse too was tried: no faster at 6 x 6, J Jtilde = I less
    exact.)
    """
    if A.shape[0] == 2:
        inverse, condition = _inverse_2x2(A)
        _check_condition(condition, max_condition)
    else:
        eig = np.linalg.eigvalsh(0.5 * (A + A.T))
        condition = float(eig[-1] / eig[0]) if eig[0] > 0 else float('inf')
        _check_condition(condition, max_condition)
        inverse = np.linalg.inv(A)
    return 0.5 * (inverse + inverse.T), condition


def _inverse_2x2(A: np.ndarray) -> tuple[np.ndarray | None, float]:
    """(A^-1, condition of A's symmetric part) by hand; (None, inf) if that is not positive."""
    a, b, c, d = float(A[0, 0]), float(A[0, 1]), float(A[1, 0]), float(A[1, 1])
    s = 0.5 * (b + c)
    largest = 0.5 * (a + d) + math.hypot(0.5 * (a - d), s)
    smallest = (a * d - s * s) / largest if largest > 0 else 0.0   # det / largest: no
    if not smallest > 0:                                           # cancellation
        return None, float('inf')
    det = a * d - b * c
    return np.array([[d / det, -b / det], [-c / det, a / det]]), largest / smallest


def _check_condition(condition: float, max_condition: float) -> None:
    if not condition < max_condition:
        raise SingularTaskError(f'task is singular: cond(J M^-1 J^T) = {condition:.3g}',
                                condition)


def task_bias_force(task: TaskDynamics, M_inv: np.ndarray, h: np.ndarray,
                    drift: np.ndarray) -> np.ndarray:
    """mu of eq. 1: Lambda (J M^-1 h - Jdot nu); drift = Jdot nu."""
    return task.Lambda @ (task.J @ M_inv @ h - drift)
