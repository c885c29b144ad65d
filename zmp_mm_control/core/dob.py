"""Joint disturbance observer (DOB) from the generalized momentum, no acceleration measured.

With the nominal dynamics ``M qdd + h + d = tau`` (h = C qd + g; d: everything the nominal
model does not explain: friction, COM and inertia errors, payload, contact), the momentum
``p = M qd`` obeys ``p' = tau - (g - C^T qd) - d``: the paper's eq. 11, where
``g - C^T qd = h - Mdot qd`` because ``Mdot = C + C^T``. Over one sample of dt the raw
disturbance is the momentum balance of the interval with the inertia's own change taken out,

    raw_k = tau_{k-1} - h_{k-1} - [(p_k - p_{k-1}) - (M_k - M_{k-1}) qd_k] / dt
          = tau_{k-1} - h_{k-1} - M_{k-1} (qd_k - qd_{k-1}) / dt

(``(M_k - M_{k-1}) qd_k / dt`` is eq. 11's ``Mdot qd`` over the interval; the second line is the
same number), exact for a zero-order-hold torque and a semi-implicit integrator like the
plant's. Told the plain ``h`` with the plain momentum difference, the estimate would carry
``-Mdot qd``, which grows with the square of the joint speeds. The estimate is raw low-passed at
the cut-off g [rad/s]:

    dhat_k = a dhat_{k-1} + (1 - a) raw_k,  a = exp(-g dt)

the discrete form of ``z' = g (tau - (g - C^T qd) + g p - z)``, ``dhat = z - g p``: nothing is
differentiated twice. A controller adds dhat to its command.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


class JointDisturbanceObserver:
    """One DOB per generalized coordinate, all with the cut-off `cutoff` [rad/s]."""

    def __init__(self, n: int, cutoff: float):
        if not (math.isfinite(cutoff) and cutoff > 0):
            raise ValueError(f'DOB cutoff must be > 0 [rad/s], got {cutoff}')
        self.n = n
        self.cutoff = float(cutoff)
        self.estimate = np.zeros(n)      # dhat [N, N m]
        self._M: Any = None              # M, h, qd of the last sample (None before the first)
        self._h: Any = None
        self._qd: Any = None

    def reset(self) -> None:
        self.estimate = np.zeros(self.n)
        self._M = None
        self._h = None
        self._qd = None

    def update(self, M: np.ndarray, h: np.ndarray, tau_applied: np.ndarray, qd: np.ndarray,
               dt: float) -> np.ndarray:
        """Advance to the sample (M, h, qd) reached after tau_applied acted for dt [s].

        M: the nominal inertia rows of the observed coordinates (n x len(qd)) and h = C qd + g
        (n) at this sample, both of the nominal model; returns dhat (n,)."""
        qd = np.array(qd, dtype=float)
        if self._M is not None:
            raw = tau_applied - self._h - self._M.dot(qd - self._qd) / dt
            a = math.exp(-self.cutoff * dt)
            self.estimate = a * self.estimate + (1.0 - a) * raw
        self._M = np.array(M, dtype=float)
        self._h = np.array(h, dtype=float)
        self._qd = qd
        return self.estimate
