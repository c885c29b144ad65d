"""Manipulability observer (section E): the arm configuration of greatest manipulability
``w = sqrt(det(J J^T))`` among those that put the end-effector where it must be.

The paper's closed form (eqs. 34-38) is for its own arm and is incomplete (eq. 38 is missing);
for this arm it is replaced by a numerical maximisation over the arm's self-motion: each update
runs a few Gauss-Newton steps that keep the tool on its target pose while a gradient ascent on
``log w`` (plus a log barrier that keeps the joints off their limits) moves in the null space of
the arm's Jacobian. Warm started from the previous solution, so a few iterations a tick track a
moving target. The base pose is taken as given: the observer answers "with the base where it
is, which arm configuration is best?", and eq. 40 pulls the arm toward it in the null space.

Speed: an update can be spread over a controller's ticks (``begin_update`` then one
``advance`` a tick, each half an iteration: the linearisation, then the ascent; the result is
``update()``'s). The gradient of ``log w`` is analytic (the closed-form derivative of the tool
Jacobian of a revolute chain, from the Jacobian itself: no extra kinematics passes); only the
separable joint-limit barrier keeps its finite difference, evaluated for all joints at once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import ARM, RobotModel


@dataclass(frozen=True)
class ManipulabilityConfig:
    iterations: int = 3               # Gauss-Newton + ascent steps per update
    ascent_step: float = 0.05         # [rad] per unit gradient of log w
    max_ascent: float = 0.01          # [rad] bound on one iteration's ascent (its norm): near a
                                      # joint limit the barrier's gradient grows without bound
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
        if not self.max_ascent > 0:
            raise ValueError('manipulability max_ascent must be > 0')
        if self.task_dims not in (3, 6):
            raise ValueError('manipulability task_dims must be 3 or 6')
        if self.measure_rows not in (3, 6):
            raise ValueError('manipulability measure_rows must be 3 or 6')


@dataclass
class _Linearisation:
    """The first half of an iteration: what the second (the ascent) needs."""
    arm: np.ndarray       # (7,) the iterate
    J_arm: np.ndarray     # (6, 7) its tool Jacobian
    vt: np.ndarray        # right singular vectors of the task rows
    kept: np.ndarray      # which singular values the pseudo-inverse keeps
    step: np.ndarray      # (7,) the Gauss-Newton step on the task error
    barrier_gradient: np.ndarray   # (7,) the joint-limit barrier's part of the gradient


def _skew_map() -> np.ndarray:
    """E (3 x 9): ``(z @ E).reshape(3, 3)`` is the cross-product matrix [z]x of z (3,)."""
    E = np.zeros((3, 9))
    E[2, 1], E[1, 2] = -1.0, 1.0
    E[2, 3], E[0, 5] = 1.0, -1.0
    E[1, 6], E[0, 7] = -1.0, 1.0
    return E


_SKEW = _skew_map()
_N_ARM = ARM.stop - ARM.start
_UPPER = np.triu(np.ones((_N_ARM, _N_ARM)))             # i <= j
_STRICT_UPPER = np.triu(np.ones((_N_ARM, _N_ARM)), 1)   # i < j


class ManipulabilityObserver:
    def __init__(self, model: RobotModel, config: ManipulabilityConfig = ManipulabilityConfig()):
        config.validate()
        self.model = model
        self.config = config
        self.q_star: np.ndarray | None = None   # (7,) the current best arm configuration
        lo, hi = model.limits.lower, model.limits.upper
        self._lo = lo + config.limit_margin
        self._hi = hi - config.limit_margin
        self._span = (self._hi - self._lo) ** 2 / 4
        self._at_and_ahead = np.array([[0.0], [config.finite_difference]])   # (2, 1)
        self._stages_left = 0            # of the update begun by begin_update()
        self._arm: np.ndarray | None = None
        self._linearisation: _Linearisation | None = None

    def reset(self) -> None:
        self.q_star = None
        self._stages_left = 0

    def forget(self) -> None:
        """Drop q* (the next update starts from the given configuration)."""
        self.q_star = None

    def arm_jacobian(self, q: np.ndarray, rows: int | None = None) -> np.ndarray:
        """The arm's columns of the tool Jacobian (odom axes), task rows by default."""
        return self.model.ee_jacobian(q)[:rows or self.config.task_dims, ARM]

    def manipulability(self, q: np.ndarray) -> float:
        """sqrt(det(J J^T)) of the arm's tool Jacobian (measure_rows rows) at q (10)."""
        return self.measure(self.arm_jacobian(q, 6))

    def measure(self, J_arm: np.ndarray) -> float:
        """sqrt(det(J J^T)) of the measure_rows first rows of an arm tool Jacobian (6 x 7)."""
        J = J_arm[:self.config.measure_rows]
        G = J.dot(J.T)
        det = _det_3x3(G) if G.shape[0] == 3 else float(np.linalg.det(G))
        return math.sqrt(max(det, 0.0))          # (nan stays nan)

    def objective(self, q: np.ndarray) -> float:
        """log w plus the joint-limit barrier: what the ascent maximises."""
        w = self.manipulability(q)
        return float(np.log(max(w, 1e-12))
                     + self.config.limit_barrier * np.sum(self._log_inside(q[ARM])))

    def _log_inside(self, qa: np.ndarray) -> np.ndarray:
        """Per joint, log of its normalised distance to both limits (the barrier's terms);
        qa (..., 7)."""
        inside = (qa - self._lo) * (self._hi - qa) / self._span
        return np.log(np.maximum(inside, 1e-12))       # np.clip(inside, 1e-12, None)

    def _gradient(self, qa: np.ndarray, J_arm: np.ndarray) -> np.ndarray:
        """Gradient of the objective on the arm joints at qa, J_arm its tool Jacobian (6 x 7)."""
        return (_log_manipulability_gradient(J_arm, self.config.measure_rows)
                + self._barrier_gradient(qa))

    def _barrier_gradient(self, qa: np.ndarray) -> np.ndarray:
        """The barrier is a sum of one-joint terms: its forward difference along each joint
        is the difference of that joint's term, all seven at once."""
        at, ahead = self._log_inside(qa + self._at_and_ahead)
        return self.config.limit_barrier * ((ahead - at) / self.config.finite_difference)

    def _task_error(self, q: np.ndarray, target: pin.SE3) -> np.ndarray:
        return self._error(self.model.ee_placement(q), target)

    def _error(self, current: pin.SE3, target: pin.SE3) -> np.ndarray:
        e_pos = target.translation - current.translation
        if self.config.task_dims == 3:
            return e_pos
        e_rot = pin.log3(target.rotation.dot(current.rotation.T))   # odom axes
        return np.concatenate((e_pos, e_rot))

    def iterate(self, q: np.ndarray, target: pin.SE3, arm: np.ndarray | None = None
                ) -> np.ndarray:
        """One Gauss-Newton + ascent step from the arm configuration `arm` (default: q*, else
        q's) with the base at q[:3]; returns the improved arm configuration (7). q* unchanged."""
        return self._ascend(self._linearise(q, target, arm))

    def update(self, q: np.ndarray, target: pin.SE3) -> np.ndarray:
        """Improve q* for the end-effector target (odom) with the base at q[:3]; returns q* (7)."""
        arm = None
        for _ in range(self.config.iterations):
            arm = self.iterate(q, target, arm)
        assert arm is not None, 'ManipulabilityConfig.iterations must be >= 1'
        self.q_star = arm.copy()
        self._stages_left = 0
        return self.q_star

    # --- the same update spread over several calls (a controller's ticks) -----------------
    def begin_update(self) -> None:
        """Start an update that advance() carries out in 2 x iterations calls."""
        self._stages_left = 2 * self.config.iterations
        self._arm = None if self.q_star is None else self.q_star.copy()
        self._linearisation = None

    @property
    def updating(self) -> bool:
        return self._stages_left > 0

    def advance(self, q: np.ndarray, target: pin.SE3) -> bool:
        """One half of an iteration of the update begun by begin_update (its linearisation,
        or its ascent); True when that was the last one and q* has been replaced. The ascent
        uses the linearisation's configuration: the result is the one of update()."""
        if self._linearisation is None:
            self._linearisation = self._linearise(q, target, self._arm)
        else:
            self._arm = self._ascend(self._linearisation)
            self._linearisation = None
        self._stages_left -= 1
        if self._stages_left > 0:
            return False
        assert self._arm is not None
        self.q_star = self._arm.copy()
        return True

    # --- one iteration in two halves -----------------------------------------------------
    def _linearise(self, q: np.ndarray, target: pin.SE3, arm: np.ndarray | None
                   ) -> _Linearisation:
        """The tool Jacobian at the iterate, its SVD and the Gauss-Newton step on the task."""
        qs = q.copy()
        if arm is not None:
            qs[ARM] = arm
        elif self.q_star is not None:
            qs[ARM] = self.q_star
        model, data, frame = self.model.model, self.model.data, self.model.ee_frame_id
        J_arm = pin.computeFrameJacobian(model, data, qs, frame, pin.LOCAL_WORLD_ALIGNED)[:, ARM]
        pin.updateFramePlacement(model, data, frame)   # the tool pose from the same pass
        # Gauss-Newton on the task error and (in _ascend) the ascent in the null space of J,
        # both from J's SVD: J^+ e = V S^-1 U^T e and (I - J^+ J) g = g - V_r V_r^T g (V_r:
        # the right singular vectors np.linalg.pinv keeps, s > 1e-6 s_max).
        u, s, vt = np.linalg.svd(J_arm[:self.config.task_dims], full_matrices=False)
        kept = s > 1e-6 * s[0]
        s_inv = np.divide(1.0, s, where=kept, out=np.zeros(s.shape))
        step = vt.T.dot(s_inv * u.T.dot(self._error(data.oMf[frame], target)))
        return _Linearisation(arm=qs[ARM], J_arm=J_arm, vt=vt, kept=kept, step=step,
                              barrier_gradient=self._barrier_gradient(qs[ARM]))

    def _ascend(self, lin: _Linearisation) -> np.ndarray:
        """The linearisation's Gauss-Newton step plus the null-space ascent, within limits."""
        # (the barrier's part was computed with the linearisation: it balances the halves)
        gradient = (_log_manipulability_gradient(lin.J_arm, self.config.measure_rows)
                    + lin.barrier_gradient)
        null_gradient = gradient - lin.vt.T.dot(lin.kept * lin.vt.dot(gradient))
        ascent = self.config.ascent_step * null_gradient
        size = math.sqrt(float(ascent.dot(ascent)))
        if size > self.config.max_ascent:
            ascent *= self.config.max_ascent / size
        step = lin.step + ascent
        return np.minimum(np.maximum(lin.arm + step, self._lo), self._hi)   # np.clip, cheaper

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
            self.forget()
            for _ in range(iterations):
                self.update(start, target)
            candidate = start.copy()
            candidate[ARM] = self.q_star
            value = self.objective(candidate)
            if np.linalg.norm(self._task_error(candidate, target)) < 1e-6 and value > best_value:
                assert self.q_star is not None
                best, best_value = self.q_star.copy(), value
        self.q_star = best if best is not None else self.q_star
        assert self.q_star is not None
        return self.q_star


def _log_manipulability_gradient(J_arm: np.ndarray, rows: int) -> np.ndarray:
    """d log w / dq (7) for w = sqrt(det(J J^T)) of the first `rows` rows of J_arm (6 x 7), the
    tool Jacobian [linear; angular] of a revolute chain in world axes at the tool point.

    d log w / dq_i = tr(G^-1 J dJ_i^T) = sum(P * dJ_i), G = J J^T, P = G^-1 J, and the columns
    of dJ_i = dJ/dq_i follow from J alone (z_k the joint axes, v_k = z_k x (p - o_k)):
      linear  dv_j/dq_i = z_i x v_j (i <= j),  z_j x v_i (i > j)
      angular dz_j/dq_i = z_i x z_j (i < j),   0 (i >= j)
    w below 1e-12 (a singular arm): the objective is clipped flat there, gradient zero.
    """
    J = J_arm[:rows]
    G = J.dot(J.T)
    det = _det_3x3(G) if rows == 3 else np.linalg.det(G)
    if not det > 1e-24:
        return np.zeros(J_arm.shape[1])
    # (np.linalg.solve, not G's adjugate: q* feeds eq. 40 through its rate, which amplifies
    # rounding ~1e4-fold; the adjugate moved the torques by 1e-12 N m for ~1.5 us a tick)
    P = np.linalg.solve(G, J)
    V, Z = J_arm[:3], J_arm[3:]
    n = J_arm.shape[1]
    skew = Z.T.dot(_SKEW).reshape(3 * n, 3)       # stacked [z_i]x
    Zx_V = skew.dot(V).reshape(n, 3, n)           # [i, :, j] = z_i x v_j
    # grad_i = sum over j, r of mask_ij (z_i x v_j)_r P_rj and (z_j x v_i)_r P_rj, ...
    Pv = P[:3]
    grad = np.einsum('irj,rj,ij->i', Zx_V, Pv, _UPPER)                # i <= j
    grad += np.einsum('jri,rj,ji->i', Zx_V, Pv, _STRICT_UPPER)        # i > j
    if rows == 6:
        Zx_Z = skew.dot(Z).reshape(n, 3, n)       # [i, :, j] = z_i x z_j
        grad += np.einsum('irj,rj,ij->i', Zx_Z, P[3:], _STRICT_UPPER)  # i < j
    return grad


def _det_3x3(G: np.ndarray) -> float:
    """det G of a 3 x 3 by cofactors on floats (np.linalg.det's wrapper costs ~2 us a call)."""
    (a, b, c), (d, e, f), (g, h, i) = G.tolist()
    return a * (e * i - f * h) + b * (f * g - d * i) + c * (d * h - e * g)

