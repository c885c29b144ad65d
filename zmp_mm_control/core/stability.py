"""The stability controller of eqs. 28-31: base commands that keep the ZMP at ZMP_des.

    v0_cmd      = K_ps (ZMP_x - ZMP_des,x) + K_ds (COM_x - ZMP_x)
                  + rd_x cos(psi0) + rd_y sin(psi0)                         (28)
    psi0dot_cmd = K_ppsi psi_z + K_dpsi (psi_z - psi_c)                     (29)
    v0dot_cmd   = rdd_x cos(psi0) + rdd_y sin(psi0)                         (30)
    psi_z = atan2(ZMP_y, ZMP_x),  psi_c = atan2(COM_y, COM_x)               (31)

ZMP and COM in base_link (origin on the ground in the middle of the wheel axle, x forward,
y left); rd, rdd the reference end-effector linear velocity [m/s] and acceleration [m/s^2] in
odom; psi0 the base heading [rad]. Outputs: forward velocity [m/s], heading rate [rad/s],
forward acceleration [m/s^2] (``BaseCommand``), to be turned into wheel torques by eqs.
23-27 and 33 (the controller's business).

Sign conventions (gains >= 0):
* ZMP *ahead* of ZMP_des (ZMP_x > ZMP_des,x) -> v0_cmd grows: the base drives *forward*, under
  the ZMP. With the end-effector held by the task, the arm's share of the mass stays where it
  is in odom while the base moves, so the COM, and with it the ZMP, moves back in base_link.
* ZMP to the *left* of the x axis (psi_z > 0) -> psi0dot_cmd > 0: the base turns left
  (counter-clockwise seen from above), bringing its x axis under the ZMP.
* (COM_x - ZMP_x) is the ZMP's dynamic shift (about h/g times the forward acceleration): a
  damping term on the fast ZMP motion, the COM being slow. With a base that follows v0_cmd the
  ZMP error obeys about ``(K_ps - K_ds) k xdd + xd + K_ps mu x = 0`` (k = (h/g)(1 - mu) [s^2],
  mu the share of the mass that the task holds in place): K_ds must stay below K_ps or that is
  unstable, so it is refused. In discrete time the ZMP fed back is one sample old (it is
  measured from the last interval's acceleration): with a base velocity loop of time constant
  tau_v the delayed acceleration feedback has the gain ``(K_ps - K_ds) k / tau_v``, which must
  stay below 1 or the base chatters (the defaults with k = 0.045 s^2 need tau_v > 0.11 s, or
  the ZMP low-passed before eq. 28).

atan2 of eq. 31 made robust: the base origin is on the rear edge of the support polygon (the
wheel axle), so the ZMP can come near it or behind it, where ``atan2`` turns by up to pi for a
millimetre. The angles are measured from the direction of ZMP_des (0 for ZMP_des on the x
axis, as in the paper) and the forward coordinate is floored at ``heading_min_distance``:
``psi = atan2(y', max(x', x_min))``. For points at least x_min ahead of the origin that is the
paper's angle exactly; closer or behind it stays within +-pi/2, continuous, with the right sign
(a ZMP to the left still turns the base left).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .support_polygon import SupportPolygon


def _finite_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class StabilityGains:
    """Gains and set point of eqs. 28-31; units in brackets."""
    k_ps: float = 3.0                 # [1/s] ZMP error -> forward velocity
    k_ds: float = 2.5                 # [1/s] COM - ZMP damping, < k_ps
    k_ppsi: float = 5.0               # [1/s] ZMP angle -> heading rate
    k_dpsi: float = -4.0              # [1/s] (psi_z - psi_c) term; >= -k_ppsi. Negative: the
                                      # heading follows mostly the COM's angle, which the yaw
                                      # acceleration does not move (the ZMP's does: with
                                      # k_ppsi + k_dpsi > ~3 the heading loop chatters)
    zmp_des: tuple = (0.2, 0.0)       # [m] desired ZMP in base_link (the paper: 0.2 m on x)
    zmp_des_margin: float = 0.05      # [m] ZMP_des must be this far inside the polygon
    heading_min_distance: float = 0.05   # [m] forward floor of the atan2 of eq. 31
    damping_washout: float = 1.0      # [s] high-pass time constant on the damping terms
                                      # (COM - ZMP) and (psi_z - psi_c); 0: the paper's form

    def validate(self, polygon: SupportPolygon | None = None) -> None:
        for name in ('k_ps', 'k_ds', 'k_ppsi', 'k_dpsi', 'zmp_des_margin',
                     'heading_min_distance', 'damping_washout'):
            value = getattr(self, name)
            floor = -self.k_ppsi if name == 'k_dpsi' and _finite_number(self.k_ppsi) else 0.0
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < floor:
                raise ValueError(f'stability gain {name} must be a finite number >= 0, '
                                 f'got {value!r}')
        if self.k_ps <= 0:
            raise ValueError(f'stability gain k_ps must be > 0 [1/s], got {self.k_ps}')
        if self.k_ds >= self.k_ps:
            raise ValueError(f'stability gain k_ds = {self.k_ds} must be < k_ps = {self.k_ps} '
                             '(the ZMP loop is unstable otherwise)')
        if self.heading_min_distance <= 0:
            raise ValueError('stability gain heading_min_distance must be > 0 [m]')
        des = np.asarray(self.zmp_des, float)
        if des.shape != (2,) or not np.all(np.isfinite(des)):
            raise ValueError(f'stability zmp_des must be 2 finite numbers [m], '
                             f'got {self.zmp_des!r}')
        if np.hypot(*des) < self.heading_min_distance:
            raise ValueError(f'stability zmp_des {tuple(des)} must be at least '
                             f'heading_min_distance = {self.heading_min_distance} m from the '
                             'base origin')
        if polygon is not None:
            margin, edge = polygon.margin(des)
            if margin < self.zmp_des_margin:
                raise ValueError(
                    f'stability zmp_des {tuple(des)} is {margin:.3f} m inside the support '
                    f'polygon (edge {polygon.edge_names[edge]}), needs >= '
                    f'zmp_des_margin = {self.zmp_des_margin} m')


@dataclass(frozen=True)
class BaseCommand:
    """Output of eqs. 28-31 and the terms that made it."""
    v0_cmd: float          # [m/s] forward velocity of the base
    psi0dot_cmd: float     # [rad/s] heading rate
    v0dot_cmd: float       # [m/s^2] forward acceleration feed-forward
    zmp_error: float       # [m] ZMP_x - ZMP_des,x (base_link)
    psi_z: float           # [rad] ZMP angle of eq. 31 (from the ZMP_des direction)
    psi_c: float           # [rad] COM angle of eq. 31


class StabilityController:
    """Eqs. 28-31 on plain numbers. ``step`` never raises on finite input."""

    def __init__(self, gains: StabilityGains = StabilityGains(),
                 polygon: SupportPolygon | None = None):
        gains.validate(polygon)
        self.gains = gains
        self.polygon = polygon
        des = np.asarray(gains.zmp_des, float)
        self._des = des
        self._psi_des = math.atan2(des[1], des[0])
        # low-passed (COM_x - ZMP_x, psi_z - psi_c): the washout
        self._damping_dc: np.ndarray | None = None

    def reset(self) -> None:
        self._damping_dc = None

    def _washout(self, damping: np.ndarray, dt: float | None) -> np.ndarray:
        """The damping terms less their slow part.

        (COM - ZMP) is the ZMP's dynamic shift only for a perfect model: a payload or COM error
        the DOB sees moves the ZMP but not the nominal COM, and that constant offset would hold
        the ZMP off ZMP_des by k_ds / k_ps of it at constant velocity. The damping is meant for
        fast ZMP motion, so its slow part (first-order low-pass, time constant
        ``damping_washout``) is removed; 0 keeps the paper's form."""
        tau = self.gains.damping_washout
        if tau <= 0 or dt is None:
            return damping
        if self._damping_dc is None:
            self._damping_dc = damping.copy()
        self._damping_dc += (damping - self._damping_dc) * min(1.0, dt / tau)
        return damping - self._damping_dc

    def angle(self, point_base) -> float:
        """Eq. 31's atan2 of a base_link point, robust near and behind the base origin [rad]."""
        c, s = math.cos(self._psi_des), math.sin(self._psi_des)
        x = c * point_base[0] + s * point_base[1]
        y = -s * point_base[0] + c * point_base[1]
        return math.atan2(y, max(x, self.gains.heading_min_distance))

    def step(self, zmp_base, com_base, ref_velocity, ref_acceleration, psi0: float,
             dt: float | None = None) -> BaseCommand:
        """zmp_base, com_base: (x, y[, z]) [m] in base_link; ref_velocity [m/s],
        ref_acceleration [m/s^2]: the reference's linear (x, y[, z]) in odom; psi0 [rad];
        dt [s] since the last step (None: no washout of the damping terms)."""
        g = self.gains
        c, s = math.cos(psi0), math.sin(psi0)
        error = float(zmp_base[0] - self._des[0])
        psi_z = self.angle(zmp_base)
        psi_c = self.angle(com_base)
        damping = self._washout(np.array([float(com_base[0] - zmp_base[0]), psi_z - psi_c]), dt)
        v0 = (g.k_ps * error + g.k_ds * damping[0]
              + ref_velocity[0] * c + ref_velocity[1] * s)
        psidot = g.k_ppsi * psi_z + g.k_dpsi * damping[1]
        v0dot = ref_acceleration[0] * c + ref_acceleration[1] * s
        return BaseCommand(v0_cmd=float(v0), psi0dot_cmd=float(psidot), v0dot_cmd=float(v0dot),
                           zmp_error=error, psi_z=psi_z, psi_c=psi_c)
