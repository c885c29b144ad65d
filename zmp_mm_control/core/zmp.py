"""The multi-body zero moment point (eqs. 9-10) and the centre of mass (eq. 32), nominal model.

Eqs. 9-10 are kept as two sums (``ZmpSums``: ``N_x, N_y, D``, ZMP = N / D) so that the observer
can add its correction the paper's way or as one fraction; ``sums_centroidal`` computes them
from pinocchio's centroidal momentum rate (used at run time), ``sums_multibody`` per link (the
check). ``AccelerationEstimator``: backward-differenced velocities; ``wheel_momentum_rate``:
the wheels' spin; ``to_base_frame`` / ``PlanarPose``: odom -> base_link on Python floats (1 kHz
on 3-vectors, where numpy's per-call overhead would cost more than the arithmetic).
Derivations and why the accelerations are differenced: docs/zmp.md, "Eqs. 9-10 as two sums".
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import NQ, RobotModel


@dataclass(frozen=True)
class ZmpSums:
    """Numerators [N m] and denominator [N] of eqs. 9-10, and the COM they came with (odom)."""
    num_x: float
    num_y: float
    den: float
    com: np.ndarray            # (3,) whole-body centre of mass in odom [m]
    momentum_rate: np.ndarray  # (6,) [m cdd (N); kdot_G (N m)] odom axes, at the COM

    @property
    def zmp(self) -> np.ndarray:
        """(x, y, 0) in odom [m]; nan when D <= 0 (no weight on the ground)."""
        if not self.den > 0:
            return np.array([math.nan, math.nan, 0.0])
        return np.array([self.num_x / self.den, self.num_y / self.den, 0.0])

    def plus_angular(self, kdot: np.ndarray) -> ZmpSums:
        """The sums with an extra angular momentum rate kdot [N m] (odom axes) on the robot."""
        kdot = np.asarray(kdot, float)
        rate = self.momentum_rate.copy()
        rate[3:] += kdot
        kx, ky, _ = kdot.tolist()   # Python floats: numpy scalar arithmetic is ~10x slower
        return ZmpSums(self.num_x - ky, self.num_y + kx, self.den, self.com, rate)


def _sums_from_centroidal(mass: float, g: float, com: np.ndarray, dh: np.ndarray) -> ZmpSums:
    """Eqs. 9-10 from the centroidal momentum rate dh = [m cdd; kdot_G] (odom axes).

    com and dh are copied (they may be views into a pinocchio Data)."""
    cx, cy, cz = np.asarray(com, float).tolist()    # the scalar arithmetic in Python floats
    fx, fy, fz, kx, ky, _ = np.asarray(dh, float).tolist()
    den = fz + mass * g
    num_x = cx * den - cz * fx - ky
    num_y = cy * den - cz * fy + kx
    return ZmpSums(num_x, num_y, den, np.array(com, float), np.array(dh, float))


class ZmpCalculator:
    """Eqs. 9-10 and eq. 32 on the nominal model, with its own pinocchio workspace.

    Owning a `pin.Data` keeps it from disturbing (or being disturbed by) other users of the
    same `RobotModel` in one process (the controller and the observer share one model).
    """

    def __init__(self, model: RobotModel):
        self.robot = model
        self.model = model.model
        self.data = self.model.createData()
        self.mass = float(sum(i.mass for i in self.model.inertias))
        self.g = float(-self.model.gravity.linear[2])

    # -- eqs. 9-10 ------------------------------------------------------------------------
    def sums_centroidal(self, q, v, a) -> ZmpSums:
        """From pinocchio's centroidal momentum rate (ccrba/dccrba); one call, O(n)."""
        pin.computeCentroidalMomentumTimeVariation(self.model, self.data, q, v, a)
        # dhg.vector is [linear; angular], a view into data (copied by _sums_from_centroidal)
        return _sums_from_centroidal(self.mass, self.g, self.data.com[0], self.data.dhg.vector)

    def sums_multibody(self, q, v, a) -> ZmpSums:
        """Eqs. 9-10 literally: per body mass, COM, COM acceleration and kdot_i (full inertia)."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, a)
        g = self.g
        num_x = num_y = den = 0.0
        m_sum, mc, mcdd = 0.0, np.zeros(3), np.zeros(3)
        kdot_g_terms = []
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            m = inertia.mass
            if m <= 0:
                continue
            oMi = data.oMi[j]
            R = oMi.rotation
            c_local = inertia.lever
            vel, acc = data.v[j], data.a[j]            # spatial, local frame
            w = vel.angular
            v_c = vel.linear + np.cross(w, c_local)
            a_c = acc.linear + np.cross(acc.angular, c_local) + np.cross(w, v_c)  # classical
            x = oMi.act(c_local)                       # COM in odom
            xdd = R @ a_c
            inertia_c = inertia.inertia                # about the COM, local axes
            kdot = R @ (inertia_c @ acc.angular + np.cross(w, inertia_c @ w))
            num_x += m * x[0] * (xdd[2] + g) - m * xdd[0] * x[2] - kdot[1]
            num_y += m * x[1] * (xdd[2] + g) - m * xdd[1] * x[2] + kdot[0]
            den += m * (xdd[2] + g)
            m_sum += m
            mc += m * x
            mcdd += m * xdd
            kdot_g_terms.append((m, x, xdd, kdot))
        com = mc / m_sum
        kdot_g = np.zeros(3)       # about the whole-body COM, for momentum_rate
        for m, x, xdd, kdot in kdot_g_terms:
            kdot_g += kdot + m * np.cross(x - com, xdd)
        return ZmpSums(num_x, num_y, den, com, np.concatenate([mcdd, kdot_g]))

    # -- eq. 32 ---------------------------------------------------------------------------
    def com_eq32(self, q) -> np.ndarray:
        """sum m_i x_i / sum m_i over the bodies (odom) [m]; = pinocchio's centerOfMass."""
        pin.forwardKinematics(self.model, self.data, q)
        mc, m_sum = np.zeros(3), 0.0
        for j in range(1, self.model.njoints):
            inertia = self.model.inertias[j]
            if inertia.mass <= 0:
                continue
            mc += inertia.mass * self.data.oMi[j].act(inertia.lever)
            m_sum += inertia.mass
        return mc / m_sum

    def com(self, q) -> np.ndarray:
        return pin.centerOfMass(self.model, self.data, q).copy()


def wheel_momentum_rate(wheel_inertia: float, psi_prev: float, wheel_rates_prev,
                        psi: float, wheel_rates, dt: float) -> np.ndarray:
    """d/dt of the wheels' spin angular momentum [N m] (odom axes), over one interval.

    Each wheel spins about the base y axis: L = I_W (thetad_l + thetad_r) (-sin psi, cos psi, 0).
    """
    def momentum(psi_, rates):   # (x, y) components; z is 0
        s = wheel_inertia * (float(rates[0]) + float(rates[1]))
        return -s * math.sin(psi_), s * math.cos(psi_)
    (x1, y1), (x0, y0) = momentum(psi, wheel_rates), momentum(psi_prev, wheel_rates_prev)
    return np.array([x1 - x0, y1 - y0, 0.0]) / dt


class AccelerationEstimator:
    """a_k = (v_k - v_{k-1}) / dt, optionally low-passed at `cutoff` [rad/s] (0: not filtered).

    ``update(q, v, dt)`` returns ``(q_prev, v_prev, a)``: the acceleration of the interval
    and the sample it starts from (see the module docstring), or None at the first sample.
    """

    def __init__(self, n: int = NQ, cutoff: float = 0.0):
        if not (math.isfinite(cutoff) and cutoff >= 0):
            raise ValueError(f'acceleration cutoff must be >= 0 [rad/s], got {cutoff}')
        self.n = n
        self.cutoff = float(cutoff)
        self.reset()

    def reset(self) -> None:
        self._q: np.ndarray | None = None
        self._v: np.ndarray | None = None
        self._a: np.ndarray | None = None

    def update(self, q: np.ndarray, v: np.ndarray, dt: float):
        out = None
        if self._v is not None:
            raw = (v - self._v) / dt
            if self.cutoff > 0 and self._a is not None:
                alpha = math.exp(-self.cutoff * dt)
                a = alpha * self._a + (1.0 - alpha) * raw
            else:
                a = raw
            self._a = a
            out = (self._q, self._v, a)
        self._q = np.array(q, float)
        self._v = np.array(v, float)
        return out


def to_base_frame(point_odom: np.ndarray, q: np.ndarray) -> np.ndarray:
    """An odom point [m] in base_link, the base at q[:3] = (x0 [m], y0 [m], psi0 [rad])."""
    return PlanarPose(q[0], q[1], q[2]).point_to_base(point_odom)


def vector_to_base_frame(vec_odom: np.ndarray, psi: float) -> np.ndarray:
    """A free vector (force, moment) from odom axes to base_link axes."""
    c, s = math.cos(psi), math.sin(psi)
    x, y, z = xyz_floats(vec_odom)
    return np.array([c * x + s * y, -s * x + c * y, z])


def to_odom_frame(point_base: np.ndarray, q: np.ndarray) -> np.ndarray:
    """A base_link point [m] in odom, the base at q[:3]."""
    return PlanarPose(q[0], q[1], q[2]).point_to_odom(point_base)


def xyz_floats(v) -> tuple[float, float, float]:
    """The first 3 components of an array or sequence as Python floats, for cheap scalar math
    (indexing a numpy array and computing with numpy scalars costs ~100 ns an operation)."""
    if isinstance(v, np.ndarray) and v.shape == (3,) and v.dtype == np.float64:
        return v.tolist()
    return float(v[0]), float(v[1]), float(v[2])


class PlanarPose:
    """The base pose (x0 [m], y0 [m], psi0 [rad]) in odom with its cos/sin, for converting
    many points and vectors between odom and base_link (z unchanged) at one pose.

    The ``*_xy`` methods take and return plain floats (x, y); the others (3,) arrays."""
    __slots__ = ('x', 'y', 'c', 's')

    def __init__(self, x0: float, y0: float, psi0: float):
        self.x, self.y = float(x0), float(y0)
        self.c, self.s = math.cos(psi0), math.sin(psi0)

    def point_to_base_xy(self, x: float, y: float) -> tuple[float, float]:
        c, s = self.c, self.s
        dx, dy = x - self.x, y - self.y
        return c * dx + s * dy, -s * dx + c * dy

    def vector_to_base_xy(self, x: float, y: float) -> tuple[float, float]:
        c, s = self.c, self.s
        return c * x + s * y, -s * x + c * y

    def point_to_odom_xy(self, x: float, y: float) -> tuple[float, float]:
        c, s = self.c, self.s
        return self.x + c * x - s * y, self.y + s * x + c * y

    def point_to_base(self, point_odom) -> np.ndarray:
        x, y, z = xyz_floats(point_odom)
        return np.array([*self.point_to_base_xy(x, y), z])

    def point_to_odom(self, point_base) -> np.ndarray:
        x, y, z = xyz_floats(point_base)
        return np.array([*self.point_to_odom_xy(x, y), z])
