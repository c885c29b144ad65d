"""What the tool carries, learnt from the joint DOB into the controller's model (docs/payload.md).

A payload of mass m with its centre of mass at c in ee_link adds ``A(q, qd, qdd) theta`` to the
arm's joint torques, ``theta = [m, m c]``: the tool link's first four columns of pinocchio's
joint torque regressor. The joint DOB's arm estimate is that torque (plus friction and the
links' own errors) with a lag of about 2.5 ms, so every `period` ticks the window's mean
estimate is regressed on A at the window's middle (less the lag) and the window's mean
acceleration; a ridge least squares over the windows of the last `window` seconds fits theta.

The model is given only the fit's mass less a dead band, at a fixed point on the tool axis: a
model heavier than the robot destabilises the DOB (its nominal inertia above the true one), and
the links' own errors fake a few hundred grams at offsets of up to 0.2 m, which on the light
wrist is many times its inertia. It approaches that mass with a time constant, slow against the
DOB, which absorbs each change as it is made.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import ARM, RobotModel

DOB_LAG = 2          # [ticks] the DOB estimate's lag, rounded (its filter's ~2 and half a tick)
RIDGE = 1e-4         # [-] of the mean excitation: pulls unexcited directions to no payload


@dataclass(frozen=True)
class PayloadEstimate:
    mass: float = 0.0                              # [kg]
    com: tuple = (0.0, 0.0, 0.0)                   # [m] in ee_link


def tool_link_regressor(model: RobotModel, q: np.ndarray, qdot: np.ndarray,
                        qddot: np.ndarray) -> np.ndarray:
    """Y (7 x 10): the arm's joint torques [N m] per dynamic parameter of the tool link
    (pinocchio's order: m, m c, inertia about the joint's origin; the joint's frame)."""
    Y = pin.computeJointTorqueRegressor(model.model, model.data, q, qdot, qddot)
    j = model.tool_joint
    return Y[ARM, 10 * (j - 1):10 * j]


def payload_parameters(model: RobotModel, mass: float, com) -> np.ndarray:
    """The tool link's dynamic parameters (10) of a point mass `mass` [kg] at `com` [m] in
    ee_link: linear in [m, m c] but for the inertia's m |c|^2 terms."""
    lever = model.tool_lever_map[1:, 0] + np.asarray(com, float)
    return pin.Inertia(float(mass), lever, np.zeros((3, 3))).toDynamicParameters()


def payload_regressor(model: RobotModel, q: np.ndarray, qdot: np.ndarray,
                      qddot: np.ndarray) -> np.ndarray:
    """A (7 x 4): the arm's joint torques [N m] of a payload theta = [m, m c] (c in ee_link)
    through its mass and first moment (exact at rest; in motion the inertia's share is
    ``tool_link_regressor(...)[:, 4:] payload_parameters(...)[4:]``)."""
    return tool_link_regressor(model, q, qdot, qddot)[:, :4].dot(model.tool_lever_map)


class PayloadEstimator:
    """``update(q, qdot, dhat, dt)`` every tick. ``fit``: the last least-squares payload (mass,
    COM in ee_link); the model holds ``max(fit mass - dead_band, 0)`` at `com`
    (``model.payload_mass``, ``model.payload_com``)."""

    def __init__(self, model: RobotModel, time_constant: float, window: float, max_mass: float,
                 dead_band: float, com, period: int = 20):
        self.model = model
        self.time_constant = time_constant     # [s] the model's approach to the fit
        self.window = window                   # [s] forgetting time of the samples
        self.max_mass = max_mass               # [kg] the fit is held within this
        self.dead_band = dead_band             # [kg] of the fit the model is not given
        self.com = np.asarray(com, float)      # [m] in ee_link, where the model holds it
        self.period = period                   # [ticks] one sample each
        self.fit = PayloadEstimate()
        self.reset()

    def reset(self) -> None:
        """Forget the samples; the payload the model holds stays."""
        self._N = np.zeros((4, 4))
        self._b = np.zeros(4)
        self._need = self.period + DOB_LAG + 1          # states a sample spans
        self._states: deque = deque(maxlen=self._need)
        self._dsum = np.zeros(7)
        self._count = 0
        self.samples = 0                       # windows in the fit

    def update(self, q: np.ndarray, qdot: np.ndarray, dhat: np.ndarray, dt: float,
               usable: bool = True) -> None:
        """One tick: q, qdot (10), the DOB's dhat (9) of this tick. `usable` False (a joint at
        its stop): the window is dropped."""
        if not usable:
            self._states.clear()
            self._dsum[:] = 0.0
            self._count = 0
            return
        self._states.append((q, qdot))
        self._dsum += dhat[2:]
        self._count += 1
        if self._count < self.period or len(self._states) < self._need:
            return
        n = self.period
        # the DOB's mean over the window is the torque of the window DOB_LAG ticks earlier
        (_, v0), (qm, vm), (_, v1) = (self._states[0], self._states[n // 2],
                                      self._states[n])
        A = payload_regressor(self.model, qm, vm, (v1 - v0) / (n * dt))
        d_mean = self._dsum / n
        self._dsum[:] = 0.0
        self._count = 0
        m, c = self.model.payload_mass, np.asarray(self.model.payload_com)
        # the payload's torque through its mass and first moment (the model holds the
        # estimate's inertia share, which is not linear in theta, already)
        d = d_mean + A.dot(np.concatenate([[m], m * c]))
        forget = math.exp(-n * dt / self.window)
        self._N = forget * self._N + A.T.dot(A)
        self._b = forget * self._b + A.T.dot(d)
        self.samples += 1
        # ridge toward no payload: a direction the motion does not excite (a COM straight below
        # the tool at rest) stays at zero
        ridge = RIDGE * max(float(np.trace(self._N)), 1e-9) / 4.0
        theta = np.linalg.solve(self._N + ridge * np.eye(4), self._b)
        mass = min(max(float(theta[0]), 0.0), self.max_mass)
        self.fit = PayloadEstimate(mass, tuple(theta[1:] / mass) if mass > 1e-3 else (0.0,) * 3)
        target = max(mass - self.dead_band, 0.0)
        k = 1.0 - math.exp(-n * dt / self.time_constant)
        self.model.set_payload(m + k * (target - m), self.com)
