"""The tool's smooth stop when its reference goes stale, and the carrying of a lagging one.

A stale reference (the trajectory generator died or lags) must not stop the tool with a jump:
from the last reference the controller follows a stop whose deceleration ramps in, holds and
ramps out (bounded jerk), then holds the final pose. A deceleration that steps from 0 to its
full value is a step in every acceleration the controller feeds forward, the ZMP shaping's base
acceleration too, and the tool on the true robot overshoots the bound (docs/faults.md).
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .controller import Reference
from .controller import _rotation as rotation  # (x, y, z, w), normalised first


def extrapolate(ref: Reference, tau: float) -> Reference:
    """`ref` carried `tau` [s] ahead at its constant acceleration (a lagging reference)."""
    rotvec = (ref.angular_velocity + 0.5 * ref.angular_acceleration * tau) * tau   # [rad] odom
    q = pin.Quaternion(pin.exp3(rotvec) @ rotation(ref.quaternion))
    return Reference(
        position=ref.position + (ref.linear_velocity + 0.5 * ref.linear_acceleration * tau) * tau,
        quaternion=np.array(q.coeffs()),
        linear_velocity=ref.linear_velocity + ref.linear_acceleration * tau,
        angular_velocity=ref.angular_velocity + ref.angular_acceleration * tau,
        linear_acceleration=ref.linear_acceleration.copy(),
        angular_acceleration=ref.angular_acceleration.copy())


class StopProfile:
    """The tool brought to rest from a reference along its velocity, with bounded jerk.

    From the reference r0 at stamp t0 (velocity v0, angular velocity w0) both velocities are
    scaled by one factor f(tau) going from 1 to 0. Its rate -f' is a trapezoid: it ramps up over
    ``ramp`` [s], holds, ramps down over ``ramp``; so the linear deceleration peaks at
    ``deceleration`` [m/s^2] (the angular one at most ``angular_deceleration`` [rad/s^2]) and
    the jerk is at most ``deceleration / ramp``. Duration ``T = |v0| / a + ramp`` (for the
    larger of the linear and angular needs); a stop shorter than two ramps is a triangle with
    the same jerk bound. The distance travelled is ``|v0| T / 2`` (``v0^2 / 2a + |v0| ramp / 2``).
    From ``t0 + T`` on: at rest at the final pose. ``ramp = 0``: the linear ramp (a step in
    the deceleration).
    """

    def __init__(self, t0_ns: int, ref: Reference, deceleration: float,
                 angular_deceleration: float, ramp: float = 0.0):
        if not (deceleration > 0 and angular_deceleration > 0 and ramp >= 0):
            raise ValueError(f'StopProfile: decelerations must be > 0 and ramp >= 0, got '
                             f'{deceleration}, {angular_deceleration}, {ramp}')
        self.t0_ns = t0_ns
        self.ref = ref
        self.deceleration = deceleration                          # [m/s^2]
        self.speed = float(np.linalg.norm(ref.linear_velocity))   # [m/s]
        spin = float(np.linalg.norm(ref.angular_velocity))        # [rad/s]
        need = max(self.speed / deceleration, spin / angular_deceleration)   # [s] at full rate
        if need >= ramp:
            self.ramp, self.duration = ramp, need + ramp
        else:    # a short stop: a triangle, peak rate below the bound, same jerk bound
            self.ramp = math.sqrt(need * ramp)
            self.duration = 2.0 * self.ramp
        self._area = self.duration - self.ramp      # [s] integral of the trapezoid
        self.end_ns = t0_ns + int(round(self.duration * 1e9))

    @property
    def distance(self) -> float:
        """[m] travelled from t0 to rest."""
        return self.speed * self.duration / 2.0

    def _shape(self, tau: float) -> tuple[float, float, float]:
        """The trapezoid at tau [s] (0..1) and its first and second integrals [s], [s^2]."""
        T, J, area = self.duration, self.ramp, self._area
        if J == 0.0:     # no ramps: the rate is 1 throughout
            return 1.0, tau, tau * tau / 2
        if tau <= J:
            return tau / J, tau * tau / (2 * J), tau ** 3 / (6 * J)
        if tau <= T - J:
            d = tau - J
            return 1.0, J / 2 + d, J * J / 6 + J * d / 2 + d * d / 2
        u = T - tau    # the ramp down mirrors the ramp up
        return u / J, area - u * u / (2 * J), area * T / 2 - area * u + u ** 3 / (6 * J)

    def sample(self, stamp_ns: int) -> Reference:
        r, T = self.ref, self.duration
        if T <= 0.0:
            return Reference(position=r.position.copy(), quaternion=r.quaternion.copy())
        tau = min(max((stamp_ns - self.t0_ns) * 1e-9, 0.0), T)      # [s]
        rate, first, second = self._shape(tau)
        scale = 1.0 - first / self._area                 # velocity factor f
        travelled = tau - second / self._area            # [s] integral of f
        rotvec = r.angular_velocity * travelled          # [rad] in odom
        q = pin.Quaternion(pin.exp3(rotvec) @ rotation(r.quaternion))
        moving = stamp_ns < self.end_ns
        rate = rate / self._area if moving else 0.0      # [1/s] -f'
        return Reference(
            position=r.position + r.linear_velocity * travelled,
            quaternion=np.array(q.coeffs()),
            linear_velocity=r.linear_velocity * scale,
            angular_velocity=r.angular_velocity * scale,
            linear_acceleration=-r.linear_velocity * rate,
            angular_acceleration=-r.angular_velocity * rate)

