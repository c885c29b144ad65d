"""The joint DOB's anti-windup at the arm's position limits (core/controller.py
``_limit_windup``): a joint held by its stop is not pushed further into it by the DOB.

Measured before it (random goal 1:133, 21.5-22.1 s): arm_joint_1 at its -2.90 rad stop, the
DOB's estimate on it wound from -4 to -208 N m in 0.5 s, the command saturated at -200 N m
into the stop, and the robot tipped."""
import numpy as np
import pytest
from controller_at_rest import PAPER_ARM, at_rest

from zmp_mm_control.core.controller import ControllerConfig, WholeBodyController
from zmp_mm_control.core.model import RobotModel


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def _run(model, arm, push, joint, ticks=40):
    """Hold the pose `arm` at rest while the plant reports applying the command plus `push`
    [N m] on `joint` that does not move it (a stop's reaction, as the DOB sees it)."""
    ctrl = WholeBodyController(model)
    applied = None
    for _ in range(ticks):
        obs, ref = at_rest(model, arm, applied)
        cmd = ctrl.step(obs, ref, None, 1e-3)
        applied = cmd.effort.copy()
        applied[joint] += push
    return cmd


@pytest.mark.parametrize('joint, side', [(0, -1), (0, +1), (6, -1), (6, +1)])
def test_at_a_stop_the_dob_does_not_push_into_it(model, joint, side):
    lim = model.limits
    band = ControllerConfig().dob_limit_band
    stop = lim.lower[joint] if side < 0 else lim.upper[joint]
    push = side * 0.5 * lim.effort[joint]        # the stop's reaction, pushing into it
    at_stop = PAPER_ARM.copy()
    at_stop[joint] = stop - side * 0.5 * band     # inside the band
    inside = PAPER_ARM.copy()
    inside[joint] = stop - side * 3.0 * band      # off the band: a disturbance like any other
    free = _run(model, inside, push, joint)
    held = _run(model, at_stop, push, joint)
    # off the band the DOB learns the push (the case exercises it)
    assert side * free.disturbance[2 + joint] > 0.4 * abs(push), free.disturbance
    # at the stop it does not: no estimate toward the stop
    assert side * held.disturbance[2 + joint] <= 0.0, held.disturbance


def test_only_the_coordinate_toward_its_stop_is_cut(model):
    lim = model.limits
    band = ControllerConfig().dob_limit_band
    ctrl = WholeBodyController(model)
    arm = PAPER_ARM.copy()
    arm[1] = lim.lower[1] + 0.9 * band           # in the band of its lower stop
    arm[5] = lim.upper[5] - 0.9 * band           # in the band of its upper stop
    arm[3] = lim.upper[3] - 1.1 * band           # just off the band
    dhat = np.array([3.0, -2.0, -5.0, -6.0, 7.0, 8.0, 9.0, 10.0, -11.0])
    cut = dhat.copy()
    ctrl._limit_windup(arm, cut)
    expected = dhat.copy()
    expected[2 + 1] = 0.0                        # -6 pushed joint 2 into its lower stop
    expected[2 + 5] = 0.0                        # +10 pushed joint 6 into its upper stop
    np.testing.assert_array_equal(cut, expected)


def test_away_from_a_stop_the_dob_is_untouched(model):
    """A push away from the stop it sits at is learnt as before."""
    lim = model.limits
    band = ControllerConfig().dob_limit_band
    arm = PAPER_ARM.copy()
    arm[0] = lim.lower[0] + 0.5 * band
    push = 0.5 * lim.effort[0]                   # away from the lower stop
    held = _run(model, arm, push, 0)
    assert held.disturbance[2] > 0.4 * push, held.disturbance


def test_the_band_is_a_validated_parameter():
    with pytest.raises(ValueError, match='dob_limit_band'):
        ControllerConfig(dob_limit_band=0.0).validate()
