"""The ZMP's dynamic shift as an affine function of the joint accelerations, and the base
acceleration that cancels the shift the rest of the motion causes.

With the centroidal momentum ``h_G = [p; L_G]`` (pinocchio's ccrba / dccrba, COM, odom axes),
``h_G' = A_G qdd + Adot_G qdot`` and, for ground height 0 (eqs. 9-10 in centroidal form),

    ZMP_x = c_x - (c_z p'_x + L'_Gy) / (m g + p'_z)
    ZMP_y = c_y - (c_z p'_y - L'_Gx) / (m g + p'_z)

Dropping ``p'_z`` from the denominator (|p'_z| << m g) makes the shift from the COM's ground
projection linear in the reduced accelerations ``nud``: ``shift = R nud + r0`` (base_link axes).

Why: the paper's stability controller (eqs. 28-31) acts on the base *velocity*, and the ZMP it
feeds back is one sample old while it moves with the base's acceleration: its gains are bounded
(``K_v k (k_ps - k_ds) < 1``), so it cannot hold the ZMP through a 0.1 s acceleration pulse of
the tool (54 mm at the paper's 1 m/s^2). With these rows the controller gives the base, in the
task's null space, the accelerations that put the predicted ZMP where it must be
(``ZmpShaping.command`` in core/zmp_shaping.py, on by default: ``zmp_shaping``).
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


def zmp_shift_rows(model: pin.Model, data: pin.Data, q: np.ndarray, qdot: np.ndarray,
                   S: np.ndarray, Sdot_nu: np.ndarray, mass: float, gravity: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(R (2, nu), r0 (2,)): the ZMP's shift from the COM ground projection [m] in base_link
    axes (x forward, y left) is ``R nud + r0`` for reduced accelerations nud."""
    A_G = pin.ccrba(model, data, q, qdot)         # h_G' = A_G S nud + h0
    # h0 = A_G Sdot nu + Adot_G qdot: the momentum rate at nud = 0, in one pass (it leaves
    # data.Ag as ccrba left it)
    pin.computeCentroidalMomentumTimeVariation(model, data, q, qdot, Sdot_nu)
    W = _momentum_rate_to_shift(float(data.com[0][2]), mass * gravity, float(q[2]))
    return W.dot(A_G).dot(S), W.dot(data.dhg.vector)


def _momentum_rate_to_shift(c_z: float, mg: float, yaw: float) -> np.ndarray:
    """W (2 x 6): the shift in base_link axes [m] of a centroidal momentum rate [p'; L'_G]
    (odom axes), COM height c_z [m], weight mg [N], base heading yaw [rad].

    In odom axes the shift is x: -(c_z p'_x + L'_y) / mg, y: -(c_z p'_y - L'_x) / mg; base_link
    axes rotate that by -yaw. One small matrix built from floats: applying it is one product
    where the rows, then the rotation, were several array operations each."""
    c, s = math.cos(yaw) / mg, math.sin(yaw) / mg
    return np.array([[-c * c_z, -s * c_z, 0.0, s, -c, 0.0],
                     [s * c_z, -c * c_z, 0.0, c, s, 0.0]])
