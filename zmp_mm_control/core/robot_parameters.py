"""The paper's Table I, computed from the nominal model (the URDF is the source)."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .model import RobotModel

ARM_HOME = (0.0, 0.5, 0.0, -1.2, 0.0, 0.7, 0.0)   # [rad] the arm's home configuration


@dataclass(frozen=True)
class RobotParameters:
    """Mobile base parameters (Table I) and the arm's dimensions; SI units."""
    wheel_gauge: float          # W [m] distance between the driven wheels' contact points
    wheel_radius: float         # R [m]
    total_mass: float           # m [kg] whole robot
    wheel_inertia: float        # I_W [kg m^2] one wheel about its axle
    yaw_inertia: float          # I_psi [kg m^2] whole robot about the vertical through the
                                # base origin, arm at home
    base_mass: float            # [kg] chassis, casters, pedestal and wheels
    arm_mass: float             # [kg] arm links 1..7 and the tool
    link_masses: dict           # [kg] per arm link
    shoulder_height: float      # [m] arm_joint_2 axis above the ground
    upper_arm_length: float     # [m] arm_joint_2 to arm_joint_4
    forearm_length: float       # [m] arm_joint_4 to arm_joint_6
    wrist_length: float         # [m] arm_joint_6 to the tool point

    @classmethod
    def from_model(cls, model: RobotModel) -> RobotParameters:
        q_home = np.concatenate([[0.0, 0.0, 0.0], ARM_HOME])
        links = {}
        for j in range(1, model.model.njoints):
            links[model.model.names[j]] = model.model.inertias[j].mass
        arm_mass = sum(links[f'arm_joint_{i}'] for i in range(1, 8))
        q0 = np.zeros(10)
        p2 = model.frame_placement(q0, 'arm_link_2').translation
        p4 = model.frame_placement(q0, 'arm_link_4').translation
        p6 = model.frame_placement(q0, 'arm_link_6').translation
        pe = model.ee_placement(q0).translation
        return cls(wheel_gauge=model.wheel_gauge, wheel_radius=model.wheel_radius,
                   total_mass=model.total_mass, wheel_inertia=model.wheel_axle_inertia,
                   yaw_inertia=float(model.mass_matrix(q_home)[2, 2]),
                   base_mass=model.total_mass - arm_mass, arm_mass=arm_mass,
                   link_masses={f'arm_link_{i}': links[f'arm_joint_{i}'] for i in range(1, 8)},
                   shoulder_height=float(p2[2]), upper_arm_length=float(p4[2] - p2[2]),
                   forearm_length=float(p6[2] - p4[2]), wrist_length=float(pe[2] - p6[2]))

    def as_dict(self) -> dict:
        return asdict(self)
