"""The ZMP's dynamic shift as an affine function of the joint accelerations, and the base
acceleration that cancels the shift the rest of the motion causes.

With the centroidal momentum ``h_G = [p; L_G]`` (pinocchio's ccrba / dccrba, COM, odom axes),
``h_G' = A_G qdd + Adot_G qdot`` and, for ground height 0 (eqs. 9-10 in centroidal form),

    ZMP_x = c_x - (c_z p'_x + L'_Gy) / (m g + p'_z),  ZMP_y = c_y - (c_z p'_y - L'_Gx) / (m g + p'_z)

Dropping ``p'_z`` from the denominator (|p'_z| << m g) makes the shift from the COM's ground
projection linear in the reduced accelerations ``nud``: ``shift = R nud + r0`` (base_link axes).

Why a feed-forward: the paper's stability controller (eqs. 28-31) acts on the base *velocity*,
and the ZMP it feeds back is one sample old while it moves with the base's acceleration: its
gains are bounded (``K_v k (k_ps - k_ds) < 1``), so it cannot cancel the ZMP shift of a
0.1 s acceleration pulse of the tool. The shift that the tool task and the velocities cause is
known from the nominal model at this tick, so the base can be given, in the task's null space,
the acceleration that cancels it; the velocity loop of eqs. 27-29 stays on top, slow.

Status: experimental, off by default (``stabilizing_base_command(cancel_zmp_shift=False)``).
The rows are exact to the linearisation (test/core/test_zmp_feedforward.py), but in closed loop
on the paper run the cancelling base acceleration made the base chatter and the observer's ZMP
estimate lose the true centre of pressure by 0.1-0.2 m, even low-passed at 20 ms.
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
    A_G = pin.ccrba(model, data, q, qdot).copy()
    H = A_G @ S                                   # h_G' = H nud + h0
    # h0 = A_G Sdot nu + Adot_G qdot: the momentum rate at nud = 0, in one pass
    pin.computeCentroidalMomentumTimeVariation(model, data, q, qdot, Sdot_nu)
    h0 = np.concatenate([data.dhg.linear, data.dhg.angular])
    c_z = float(data.com[0][2])
    mg = mass * gravity
    # odom-axes shift rows: x: -(c_z p'_x + L'_y) / mg ; y: -(c_z p'_y - L'_x) / mg
    rows = np.vstack([-(c_z * H[0] + H[4]), -(c_z * H[1] - H[3])]) / mg
    bias = np.array([-(c_z * h0[0] + h0[4]), -(c_z * h0[1] - h0[3])]) / mg
    yaw = float(q[2])
    c, s = math.cos(yaw), math.sin(yaw)
    to_base = np.array([[c, s], [-s, c]])
    return to_base @ rows, to_base @ bias


def cancelling_base_acceleration(R: np.ndarray, r0: np.ndarray, nud_without_base: np.ndarray,
                                 base_response: np.ndarray) -> np.ndarray:
    """The base acceleration [v0dot, psi0ddot] whose response ``base_response @ a`` (nu, 2)
    cancels the ZMP shift of ``nud_without_base``: solves ``R (nud + B a) + r0 = 0``."""
    G = R @ base_response                        # (2, 2): base accelerations -> ZMP shift
    return np.linalg.solve(G, -(R @ nud_without_base + r0))
