"""WholeBodyController.reconfigure (gains at run time) and brake's limp arm (the tip safe mode)."""
import numpy as np
import pytest

from zmp_mm_control.core.controller import ControllerConfig, Observation, WholeBodyController
from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.reachability import HOME_ARM as ARM_HOME


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def test_reconfigure_reaches_every_part_and_refuses_a_bad_config(model):
    ctrl = WholeBodyController(model)
    box = ctrl.shaping._band_box
    ctrl.reconfigure(ControllerConfig(wheel_velocity_gain=7.0, dob_cutoff=200.0, zmp_band=0.06))
    assert ctrl.config.wheel_velocity_gain == 7.0
    assert ctrl.wheel_controller.K_v == 7.0 and ctrl.dob.cutoff == 200.0
    # the band box shrinks by the 20 mm more band on each side
    new = ctrl.shaping._band_box
    assert new[0] == pytest.approx(box[0] + 0.02) and new[1] == pytest.approx(box[1] - 0.02)
    with pytest.raises(ValueError, match='dob_cutoff'):
        ctrl.reconfigure(ControllerConfig(dob_cutoff=-1.0))
    assert ctrl.dob.cutoff == 200.0                 # unchanged by the refused one


def test_the_limp_brake_only_damps_the_arm(model):
    obs = Observation(t=0.0, arm_position=ARM_HOME, arm_velocity=np.full(7, 0.1),
                      wheel_velocity=np.array([0.5, -0.5]), base_pose=np.zeros(3),
                      base_velocity=np.zeros(2))
    cfg = ControllerConfig(torque_rate_limit=1e9)
    hold = WholeBodyController(model, cfg).brake(obs, 'tipped')
    limp = WholeBodyController(model, cfg).brake(obs, 'tipped', arm_gravity=False)
    assert hold.mode == limp.mode == 'brake'
    np.testing.assert_allclose(limp.effort[:7], -cfg.brake_arm_damping * 0.1)
    np.testing.assert_allclose(limp.effort[7:], hold.effort[7:])
    gravity = model.gravity_torques(np.concatenate([np.zeros(3), ARM_HOME]))[3:]
    np.testing.assert_allclose(hold.effort[:7] - limp.effort[:7],
                               np.clip(gravity, -model.limits.effort, model.limits.effort),
                               atol=1e-9)
    # from a last command, both are rate limited from it
    ctrl = WholeBodyController(model)
    ctrl.take_over(np.zeros(9))
    step = ctrl.config.torque_rate_limit * 1e-3
    assert np.abs(ctrl.brake(obs, 'tipped', arm_gravity=False).effort).max() <= step + 1e-12
