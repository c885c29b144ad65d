"""A controller's inputs for a robot at rest (shared by the controller's unit tests): the
observation at an arm pose and the reference that holds the tool where it is."""
import numpy as np
import pinocchio as pin

from zmp_mm_control.core.controller import Observation, Reference

#: The paper scenario's start pose of the arm [rad] (config/scenarios/paper.yaml)
PAPER_ARM = np.array([0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0])


def at_rest(model, arm=PAPER_ARM, applied=None) -> tuple[Observation, Reference]:
    """(observation, reference): the base at the origin, nothing moving, `applied` the
    efforts the plant reports [N m] (9, or None); the reference the tool's pose of now."""
    obs = Observation(t=0.0, arm_position=arm, arm_velocity=np.zeros(7),
                      wheel_velocity=np.zeros(2), base_pose=np.zeros(3),
                      base_velocity=np.zeros(2), applied_effort=applied)
    oMe = model.ee_placement(np.concatenate([np.zeros(3), arm]))
    ref = Reference(position=oMe.translation.copy(),
                    quaternion=pin.Quaternion(oMe.rotation).coeffs().copy())
    return obs, ref
