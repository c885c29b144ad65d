"""Manipulability observer (section E): the arm configuration of greatest manipulability
``w = sqrt(det(J J^T))`` among those that put the end-effector where it must be.

The paper's closed form (eqs. 34-38) is for its own arm and is incomplete (eq. 38 is missing);
for this arm it is replaced by a numerical maximisation over the arm's self-motion: each update
runs a few Gauss-Newton steps that keep the tool on its target pose while a gradient ascent on
``log w`` (plus a log barrier that keeps the joints off their limits) moves in the null space of
the arm's Jacobian. Warm started from the previous solution, so a few iterations a tick track a
moving target. The base pose is taken as given: the observer answers "with the base where it
is, which arm configuration is best?", and eq. 40 pulls the arm toward it in the null space.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import ARM, RobotModel


@dataclass(frozen=True)
class ManipulabilityConfig:
    iterations: int = 3               # Gauss-Newton + ascent steps per update
    ascent_step: float = 0.05         # [rad] per unit gradient of log w
    limit_barrier: float = 0.02       # weight of the joint-limit log barrier
    limit_margin: float = 0.05        # [rad] the solution stays this far inside the limits
    finite_difference: float = 1e-5   # [rad]
    task_dims: int = 6                # 6: pose target, 3: position target
    measure_rows: int = 3             # 3: w of the translational Jacobian (the paper's, for a
                                      # desired position); 6: of the whole tool Jacobian

    def validate(self) -> None:
        if self.iterations < 1:
            raise ValueError('manipulability iterations must be >= 1')
        if not self.ascent_step >= 0:
            raise ValueError('manipulability ascent_step must be >= 0')
        if self.task_dims not in (3, 6):
            raise ValueError('manipulability task_dims must be 3 or 6')
        if self.measure_rows not in (3, 6):
            raise ValueError('manipulability measure_rows must be 3 or 6')


class ManipulabilityObserver:
    def __init__(self, model: RobotModel, config: ManipulabilityConfig = ManipulabilityConfig()):
        config.validate()
        self.model = model
        self.config = config
        self.q_star: np.ndarray | None = None   # (7,) the current best arm configuration
        lo, hi = model.limits.lower, model.limits.upper
        self._lo = lo + config.limit_margin
        self._hi = hi - config.limit_margin

    def reset(self) -> None:
        self.q_star = None

    def arm_jacobian(self, q: np.ndarray, rows: int | None = None) -> np.ndarray:
        """The arm's columns of the tool Jacobian (odom axes), task rows by default."""
        return self.model.ee_jacobian(q)[:rows or self.config.task_dims, ARM]

    def manipulability(self, q: np.ndarray) -> float:
        """sqrt(det(J J^T)) of the arm's tool Jacobian (measure_rows rows) at q (10)."""
        J = self.arm_jacobian(q, self.config.measure_rows)
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))

    def objective(self, q: np.ndarray) -> float:
        """log w plus the joint-limit barrier: what the ascent maximises."""
        w = self.manipulability(q)
        qa = q[ARM]
        span = (self._hi - self._lo) ** 2 / 4
        inside = np.clip((qa - self._lo) * (self._hi - qa) / span, 1e-12, None)
        return float(np.log(max(w, 1e-12)) + self.config.limit_barrier * np.sum(np.log(inside)))

    def _gradient(self, q: np.ndarray) -> np.ndarray:
        eps = self.config.finite_difference
        f0 = self.objective(q)
        grad = np.zeros(7)
        for i in range(7):
            dq = q.copy()
            dq[3 + i] += eps
            grad[i] = (self.objective(dq) - f0) / eps
        return grad

    def _task_error(self, q: np.ndarray, target: pin.SE3) -> np.ndarray:
        current = self.model.ee_placement(q)
        e_pos = target.translation - current.translation
        if self.config.task_dims == 3:
            return e_pos
        e_rot = pin.log3(target.rotation @ current.rotation.T)   # odom axes
        return np.concatenate([e_pos, e_rot])

    def update(self, q: np.ndarray, target: pin.SE3) -> np.ndarray:
        """Improve q* for the end-effector target (odom) with the base at q[:3]; returns q* (7)."""
        qs = q.copy()
        if self.q_star is not None:
            qs[ARM] = self.q_star
        for _ in range(self.config.iterations):
            J = self.arm_jacobian(qs)
            J_pinv = np.linalg.pinv(J, rcond=1e-6)
            step = J_pinv @ self._task_error(qs, target)
            null = np.eye(7) - J_pinv @ J
            step += self.config.ascent_step * null @ self._gradient(qs)
            qs[ARM] = np.clip(qs[ARM] + step, self._lo, self._hi)
        self.q_star = qs[ARM].copy()
        return self.q_star

    def solve(self, q: np.ndarray, target: pin.SE3, iterations: int = 300,
              starts: int = 8, spread: float = 0.6, seed: int = 0) -> np.ndarray:
        """Best of several ascents started along the self-motion around q (initialisation).

        A symmetric arm pose can be a stationary point of w along the self-motion (the
        gradient vanishes there), so a single warm-started ascent may never leave it.
        """
        rng = np.random.default_rng(seed)
        best, best_value = None, -np.inf
        for k in range(starts):
            start = q.copy()
            if k > 0:
                J = self.arm_jacobian(start)
                null = np.eye(7) - np.linalg.pinv(J) @ J
                start[ARM] = np.clip(start[ARM] + spread * null @ rng.normal(size=7),
                                     self._lo, self._hi)
            self.q_star = None
            for _ in range(iterations):
                self.update(start, target)
            candidate = start.copy()
            candidate[ARM] = self.q_star
            value = self.objective(candidate)
            if np.linalg.norm(self._task_error(candidate, target)) < 1e-6 and value > best_value:
                best, best_value = self.q_star.copy(), value
        self.q_star = best if best is not None else self.q_star
        return self.q_star
