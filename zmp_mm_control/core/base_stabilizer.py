"""The stability controller's output (eqs. 28-31) as the whole-body controller's base command.

Shared by the controller node (ZMP and COM from the observer's topics) and the in-process loop
(ZMP and COM from the observer core), so both steer the base the same way.
"""
from __future__ import annotations

import numpy as np

from .controller import BaseCommand, Reference
from .stability import StabilityController


def stabilizing_base_command(stability: StabilityController, zmp_base, com_base,
                             reference: Reference, yaw: float, dt: float,
                             cancel_zmp_shift: bool = False) -> BaseCommand:
    """Eqs. 28-31 for the ZMP and COM in base_link [m], the reference (odom), heading [rad]
    and the time since the last call dt [s]."""
    cmd = stability.step(np.asarray(zmp_base, float), np.asarray(com_base, float),
                         reference.linear_velocity, reference.linear_acceleration, yaw, dt)
    if cancel_zmp_shift:   # experimental, off: the base chatters with it (see the module)
        # eq. 30's feed-forward would accelerate the whole robot with the tool (the ZMP moves
        # by h/g per m/s^2); instead the base gets the acceleration that cancels the shift.
        return BaseCommand(v0=cmd.v0_cmd, psi0_dot=cmd.psi0dot_cmd, cancel_zmp_shift=True)
    return BaseCommand(v0=cmd.v0_cmd, psi0_dot=cmd.psi0dot_cmd, v0_dot=cmd.v0dot_cmd)
