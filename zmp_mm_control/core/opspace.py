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
    M_inv_JT = M_inv.dot(J.T)
    Lambda_inv = J.dot(M_inv_JT)
    Lambda, condition = _inverse_if_well_conditioned(Lambda_inv, max_condition)
    Jtilde = M_inv_JT.dot(Lambda)
    N = np.subtract(_identity(J.shape[1]), Jtilde.dot(J))    # I - Jtilde J
    return TaskDynamics(J=J, Lambda=Lambda, Jtilde=Jtilde, N=N, condition=condition)


_IDENTITIES: dict[int, np.ndarray] = {}


def _identity(n: int) -> np.ndarray:
    """A shared, read-only n x n identity (built once per size: np.eye costs a call a tick)."""
    eye = _IDENTITIES.get(n)
    if eye is None:
        eye = np.eye(n)
        eye.flags.writeable = False
        _IDENTITIES[n] = eye
    return eye


def _inverse_if_well_conditioned(A: np.ndarray, max_condition: float
                                 ) -> tuple[np.ndarray, float]:
    """(the symmetrised A^-1, cond(A)) of a nearly symmetric A (J M^-1 J^T up to rounding).

    SingularTaskError if A is not finite, and unless 0 < cond < max_condition, the exact
    condition number from the eigenvalues of A's symmetric part (the brake decision depends on
    it). 2 x 2 (the base task) in closed form.
    """
    if A.shape == (2, 2):
        return _inverse_2x2_if_well_conditioned(A, max_condition)
    twice_sym = A + A.T
    # A sum is finite only if every term is, and A + A^T is finite only if A is (inf - inf is
    # nan): one reduction instead of isfinite + all. A finite sum that overflows is rechecked.
    if not (math.isfinite(np.add.reduce(twice_sym, axis=None)) or np.isfinite(A).all()):
        raise SingularTaskError('task inertia is not finite', float('inf'))
    # The condition number does not depend on the factor 1/2 of the symmetric part.
    eig = np.linalg.eigvalsh(twice_sym).tolist()
    condition = eig[-1] / eig[0] if eig[0] > 0 else float('inf')
    _check_condition(condition, max_condition)
    inverse = np.linalg.inv(A)
    return 0.5 * (inverse + inverse.T), condition


def _inverse_2x2_if_well_conditioned(A: np.ndarray, max_condition: float
                                     ) -> tuple[np.ndarray, float]:
    """_inverse_if_well_conditioned of a 2 x 2 (the base task) in closed form on floats:
    numpy's per-call overhead would be most of its cost."""
    (a, b), (c, d) = A.tolist()
    if not math.isfinite(a + b + c + d) and not all(map(math.isfinite, (a, b, c, d))):
        raise SingularTaskError('task inertia is not finite', float('inf'))
    inverse, condition = _inverse_2x2(a, b, c, d)
    _check_condition(condition, max_condition)
    assert inverse is not None           # _check_condition raised on an infinite condition
    (p, q), (r, t) = inverse
    off = 0.5 * (q + r)            # 0.5 (A^-1 + A^-T): the diagonal stays, the rest averages
    return np.array([[p, off], [off, t]]), condition


def _inverse_2x2(a: float, b: float, c: float, d: float
                 ) -> tuple[tuple | None, float]:
    """(A^-1 as nested tuples, condition of A's symmetric part) of A = [[a, b], [c, d]] by
    hand; (None, inf) if that symmetric part is not positive definite."""
    s = 0.5 * (b + c)
    largest = 0.5 * (a + d) + math.hypot(0.5 * (a - d), s)
    smallest = (a * d - s * s) / largest if largest > 0 else 0.0   # det / largest: no
    if not smallest > 0:                                           # cancellation
        return None, float('inf')
    det = a * d - b * c
    return ((d / det, -b / det), (-c / det, a / det)), largest / smallest


def _check_condition(condition: float, max_condition: float) -> None:
    if not condition < max_condition:
        raise SingularTaskError(f'task is singular: cond(J M^-1 J^T) = {condition:.3g}',
                                condition)


def task_bias_force(task: TaskDynamics, M_inv: np.ndarray, h: np.ndarray,
                    drift: np.ndarray) -> np.ndarray:
    """mu of eq. 1: Lambda (J M^-1 h - Jdot nu); drift = Jdot nu."""
    return task.Lambda.dot(task.J.dot(M_inv).dot(h) - drift)
