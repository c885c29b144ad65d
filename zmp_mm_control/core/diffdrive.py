"""The differential-drive base: eqs. 6-8 and 21-27, and the nonholonomic reduction.

Wheel quantities are ordered as in the paper, ``[right, left]`` (``tau_w = [tau_r, tau_l]``);
the joint order of /joint_states (left, right) is converted at the controller's boundary.

The nonholonomic constraint (no sliding across the wheel axle) is handled by reduced base
coordinates: the base moves with ``nu_b = [v0, psi0_dot]`` (forward speed [m/s] along the
heading, yaw rate [rad/s]) and ``[x0_dot, y0_dot, psi0_dot] = S_b(psi0) nu_b``. A virtual base
force ``tau_b = [f_x0, f_y0, tau_z0]`` does work only through ``S_b^T tau_b``: its component
across the heading (lateral) does nothing the wheels can produce and is dropped, exactly what
``J_d^+`` does (``J_d^+ = J_k^T S_b^T``). So everything the controller commands in reduced
coordinates is what the wheels can do.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DiffDriveParameters:
    """Table I: gauge W [m], wheel radius R [m], total mass m [kg], wheel inertia I_W
    [kg m^2], yaw inertia I_psi [kg m^2] about the cart centre."""
    wheel_gauge: float
    wheel_radius: float
    total_mass: float
    wheel_inertia: float
    yaw_inertia: float

    def validate(self) -> None:
        for name in ('wheel_gauge', 'wheel_radius', 'total_mass', 'yaw_inertia'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'diff-drive parameter {name} must be > 0, got {v}')
        if not (math.isfinite(self.wheel_inertia) and self.wheel_inertia >= 0):
            raise ValueError(f'diff-drive parameter wheel_inertia must be >= 0, '
                             f'got {self.wheel_inertia}')


def J_k(p: DiffDriveParameters) -> np.ndarray:
    """Eq. 22: [v0, psi0_dot] = J_k [thetad_r, thetad_l]."""
    R, W = p.wheel_radius, p.wheel_gauge
    return np.array([[R / 2, R / 2], [R / W, -R / W]])


def J_k_inverse(p: DiffDriveParameters) -> np.ndarray:
    """Eq. 23: [thetad_r, thetad_l] = J_k^-1 [v0, psi0_dot]."""
    R, W = p.wheel_radius, p.wheel_gauge
    return np.array([[1 / R, W / (2 * R)], [1 / R, -W / (2 * R)]])


def J_d(p: DiffDriveParameters, psi0: float) -> np.ndarray:
    """Eq. 7 (3 x 2): wheel torques [tau_r, tau_l] -> virtual base forces [f_x0, f_y0, tau_z0]."""
    R, W = p.wheel_radius, p.wheel_gauge
    c, s = math.cos(psi0), math.sin(psi0)
    return np.array([[c / R, c / R], [s / R, s / R], [W / (2 * R), -W / (2 * R)]])


def J_d_pinv(p: DiffDriveParameters, psi0: float) -> np.ndarray:
    """Eq. 8 (2 x 3): virtual base forces -> wheel torques; J_d^+ J_d = I_2."""
    R, W = p.wheel_radius, p.wheel_gauge
    c, s = math.cos(psi0), math.sin(psi0)
    return np.array([[R * c / 2, R * s / 2, R / W], [R * c / 2, R * s / 2, -R / W]])


def S_b(psi0: float) -> np.ndarray:
    """[x0_dot, y0_dot, psi0_dot] = S_b [v0, psi0_dot] (3 x 2): the admissible base motions."""
    c, s = math.cos(psi0), math.sin(psi0)
    return np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])


def B_n(p: DiffDriveParameters) -> np.ndarray:
    """Eq. 26: the nominal wheel inertia matrix [kg m^2]."""
    R, W = p.wheel_radius, p.wheel_gauge
    b = p.total_mass * R**2 / 4 + p.wheel_inertia + R**2 / W**2 * p.yaw_inertia
    return np.diag([b, b])


def wheel_torques_to_reduced_force(p: DiffDriveParameters, tau_w: np.ndarray) -> np.ndarray:
    """[tau_r, tau_l] [N m] -> generalized force on [v0, psi0_dot]: [f [N], tau_z [N m]]
    (= S_b^T J_d tau_w, eq. 33 seen in reduced coordinates)."""
    return J_k_inverse(p).T @ tau_w


def reduced_force_to_wheel_torques(p: DiffDriveParameters, f_nu: np.ndarray) -> np.ndarray:
    """Generalized force on [v0, psi0_dot] -> [tau_r, tau_l] [N m] (power preserving)."""
    return J_k(p).T @ f_nu


@dataclass
class WheelVelocityController:
    """Eq. 27: tau_w = B_n (K_v (thetad_cmd - thetad_res) + thetadd_cmd).

    K_v [1/s] the diagonal velocity gain. ``reference_acceleration`` gives the wheel
    acceleration reference ``K_v (thetad_cmd - thetad_res) + thetadd_cmd`` [rad/s^2] on its own,
    for controllers that turn it into a force with a better inertia than B_n.
    """
    params: DiffDriveParameters
    K_v: float

    def reference_acceleration(self, base_velocity_cmd: Sequence[float] | np.ndarray,
                               base_acceleration_cmd: Sequence[float] | np.ndarray,
                               wheel_velocity: Sequence[float] | np.ndarray) -> np.ndarray:
        """Commands on [v0, psi0_dot] and their rates; wheel_velocity [thetad_r, thetad_l]."""
        return np.array(self.reference_acceleration_floats(
            base_velocity_cmd, base_acceleration_cmd, wheel_velocity))

    def reference_acceleration_floats(self, base_velocity_cmd, base_acceleration_cmd,
                                      wheel_velocity) -> tuple[float, float]:
        """reference_acceleration as a (right, left) pair of floats [rad/s^2].

        Two-element arithmetic in plain floats (numpy's per-call overhead would be most of the
        cost at this size); the same products and sums as the matrix form of eqs. 23-24.
        """
        R, W = self.params.wheel_radius, self.params.wheel_gauge
        a, b = 1 / R, W / (2 * R)                    # J_k^-1 = [[a, b], [a, -b]]
        v, w = float(base_velocity_cmd[0]), float(base_velocity_cmd[1])
        vd, wd = float(base_acceleration_cmd[0]), float(base_acceleration_cmd[1])
        thetad_r, thetad_l = a * v + b * w, a * v + -b * w             # eq. 23
        thetadd_r, thetadd_l = a * vd + b * wd, a * vd + -b * wd       # eq. 24
        K = self.K_v
        return (K * (thetad_r - float(wheel_velocity[0])) + thetadd_r,
                K * (thetad_l - float(wheel_velocity[1])) + thetadd_l)

    def torques(self, base_velocity_cmd: np.ndarray, base_acceleration_cmd: np.ndarray,
                wheel_velocity: np.ndarray) -> np.ndarray:
        """Eq. 27 wheel torques [tau_r, tau_l] [N m]."""
        return B_n(self.params) @ self.reference_acceleration(
            base_velocity_cmd, base_acceleration_cmd, wheel_velocity)
