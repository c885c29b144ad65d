"""Joint disturbance observer (DOB) from the generalized momentum, no acceleration measured.

With the nominal dynamics ``M qdd + h + d = tau`` (d: everything the nominal model does not
explain: friction, COM and inertia errors, payload, contact), the momentum ``p = M qd`` obeys
``p' = tau - h - d`` (up to the ``Mdot qd`` term). Over one sample of dt the raw disturbance is
``tau - h - (p_k - p_{k-1}) / dt`` (exact for a zero-order-hold torque), and the estimate is that
raw value low-passed at the cut-off g [rad/s]:

    dhat_k = a dhat_{k-1} + (1 - a) (tau_{k-1} - h_{k-1} - (p_k - p_{k-1}) / dt),  a = exp(-g dt)

the discrete form of ``z' = g (tau - h + g p - z)``, ``dhat = z - g p``: no acceleration is
differentiated twice, and the momentum difference is what the continuous form integrates.
A controller adds dhat to its command.
"""
from __future__ import annotations

import math

import numpy as np


class JointDisturbanceObserver:
    """One DOB per generalized coordinate, all with the cut-off `cutoff` [rad/s]."""

    def __init__(self, n: int, cutoff: float):
        if not (math.isfinite(cutoff) and cutoff > 0):
            raise ValueError(f'DOB cutoff must be > 0 [rad/s], got {cutoff}')
        self.n = n
        self.cutoff = float(cutoff)
        self.estimate = np.zeros(n)      # dhat [N, N m]
        self._momentum: np.ndarray | None = None
        self._h: np.ndarray | None = None

    def reset(self) -> None:
        self.estimate = np.zeros(self.n)
        self._momentum = None
        self._h = None

    def update(self, M: np.ndarray, h: np.ndarray, tau_applied: np.ndarray, qd: np.ndarray,
               dt: float) -> np.ndarray:
        """Advance to the sample (M, h, qd) reached after tau_applied acted for dt [s].

        M, h: nominal inertia and nonlinear effects at this sample; returns dhat (n,).
        """
        momentum = M @ qd
        if self._momentum is not None:
            raw = tau_applied - self._h - (momentum - self._momentum) / dt
            a = math.exp(-self.cutoff * dt)
            self.estimate = a * self.estimate + (1.0 - a) * raw
        self._momentum = momentum
        self._h = np.array(h, dtype=float)
        return self.estimate
