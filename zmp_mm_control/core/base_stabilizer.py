"""The stability controller's output (eqs. 28-31) as the whole-body controller's base command.

Shared by the controller node (ZMP and COM from the observer's topics) and the in-process loop
(ZMP and COM from the observer core), so both steer the base the same way.
"""
from __future__ import annotations

import numpy as np

from .controller import BaseCommand, Reference, ZmpShapingInput
from .stability import StabilityController


def stabilizing_base_command(stability: StabilityController, zmp_base, com_base,
                             reference: Reference, yaw: float, dt: float,
                             zmp_shaping: bool = True
                             ) -> tuple[BaseCommand, ZmpShapingInput | None]:
    """Eqs. 28-31 for the ZMP and COM in base_link [m], the reference (odom), heading [rad]
    and the time since the last call dt [s].

    zmp_shaping True: the controller gives the base the accelerations that hold the ZMP at
    ZMP_des (core/zmp_shaping.py ``ZmpShaping.command``), eq. 28's feed-forward velocity and
    eq. 29's heading rate as the rates its damping refers to; False: eqs. 28-30 as published."""
    cmd = stability.step(np.asarray(zmp_base, float), np.asarray(com_base, float),
                         reference.linear_velocity, reference.linear_acceleration, yaw, dt)
    if zmp_shaping:
        # eq. 30's feed-forward would accelerate the whole robot with the tool (the ZMP moves
        # by h/g per m/s^2, 44 mm at 1 m/s^2); eq. 28 reacts a sample late
        heading = np.array([np.cos(yaw), np.sin(yaw)])
        velocity = np.asarray(reference.linear_velocity, float)[:2]
        return (BaseCommand(v0=float(heading @ velocity), psi0_dot=cmd.psi0dot_cmd),
                ZmpShapingInput(target=tuple(stability.gains.zmp_des),
                                measured=tuple(np.asarray(zmp_base, float)[:2]),
                                reference_velocity=tuple(velocity.tolist())))
    return BaseCommand(v0=cmd.v0_cmd, psi0_dot=cmd.psi0dot_cmd, v0_dot=cmd.v0dot_cmd), None
