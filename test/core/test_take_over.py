"""A controller that takes over from a brake (core/controller.py ``take_over``): its first
command is rate-limited from the torques the plant applies, not sent as a step."""
import numpy as np
import pinocchio as pin
import pytest

from zmp_mm_control.core.controller import (
    ControllerConfig,
    Observation,
    Reference,
    WholeBodyController,
)
from zmp_mm_control.core.model import RobotModel

ARM_HOME = np.array([0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0])


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def _obs_ref(model, applied):
    obs = Observation(t=0.0, arm_position=ARM_HOME, arm_velocity=np.zeros(7),
                      wheel_velocity=np.zeros(2), base_pose=np.zeros(3),
                      base_velocity=np.zeros(2), applied_effort=applied)
    oMe = model.ee_placement(np.concatenate([np.zeros(3), ARM_HOME]))
    ref = Reference(position=oMe.translation.copy(),
                    quaternion=pin.Quaternion(oMe.rotation).coeffs().copy())
    return obs, ref


def test_the_first_command_ramps_from_the_brake_torques(model):
    dt = 1e-3
    step = ControllerConfig().torque_rate_limit * dt            # 20 N m a tick
    brake = np.array([0.0, -52.7, 0.0, -25.0, 0.0, 2.2, 0.0, 0.0, 0.0])
    obs, ref = _obs_ref(model, brake)
    free = WholeBodyController(model).step(obs, ref, None, dt).effort
    # the case must exercise the limit: the free first command is more than a tick away
    assert np.abs(free - brake).max() > 1.5 * step, np.round(free - brake, 2)
    ctrl = WholeBodyController(model)
    ctrl.take_over(brake)
    first = ctrl.step(obs, ref, None, dt)
    assert np.abs(first.effort - brake).max() <= step + 1e-9
    assert first.saturated
    # it goes on to the free command at the rate limit
    second = ctrl.step(obs, ref, None, dt).effort
    assert np.abs(second - first.effort).max() <= step + 1e-9


def test_a_bad_effort_is_ignored(model):
    obs, ref = _obs_ref(model, None)
    free = WholeBodyController(model).step(obs, ref, None, 1e-3).effort
    for bad in (None, np.full(9, np.nan), np.zeros(7)):
        ctrl = WholeBodyController(model)
        ctrl.take_over(bad)
        np.testing.assert_array_equal(ctrl.step(obs, ref, None, 1e-3).effort, free)
