"""Break-away friction (core/controller.py, ``breakaway_*``): an arm joint at rest that is to
accelerate gets the identified friction at once, in the direction of its commanded acceleration;
the disturbance observer is told it is friction compensation, not a disturbance."""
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
AT_REST = [0, 2, 4]                     # arm joints standing still in the observation


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def _tick(model, applied=None):
    rng = np.random.default_rng(7)
    arm_v = rng.normal(scale=0.3, size=7)
    arm_v[AT_REST] = [0.0, 2e-4, -5e-4]          # below the 1e-3 rad/s of "at rest"
    base = np.array([0.2, -0.1, 0.3])
    obs = Observation(t=0.0, arm_position=ARM_HOME, arm_velocity=arm_v,
                      wheel_velocity=np.zeros(2), base_pose=base, base_velocity=np.zeros(2),
                      applied_effort=applied)
    oMe = model.ee_placement(np.concatenate([base, ARM_HOME]))
    ref = Reference(position=oMe.translation + [0.004, -0.003, 0.002],
                    quaternion=pin.Quaternion(oMe.rotation).coeffs().copy(),
                    linear_acceleration=np.array([0.8, -0.5, 0.3]))
    return obs, ref


def _recording(ctrl):
    """Record the (rates, commanded accelerations) the controller's break-away saw."""
    seen = []
    original = ctrl._breakaway_torque

    def wrapped(nu, nud):
        seen.append((nu.copy(), nud.copy()))
        return original(nu, nud)
    ctrl._breakaway_torque = wrapped
    return seen


def test_joints_at_rest_get_the_friction_in_the_commanded_direction(model):
    config = ControllerConfig(torque_rate_limit=1e9)
    with_ba = WholeBodyController(model, config)
    without = WholeBodyController(model, ControllerConfig(torque_rate_limit=1e9,
                                                          breakaway_friction=0.0))
    seen = _recording(with_ba)
    obs, ref = _tick(model)
    a = with_ba.step(obs, ref, None, 1e-3)
    b = without.step(obs, ref, None, 1e-3)
    assert a.mode == b.mode == 'tracking'
    diff = a.effort[:7] - b.effort[:7]
    nud_arm = seen[0][1][2:]
    expected = np.zeros(7)
    for j in AT_REST:
        if abs(nud_arm[j]) > config.breakaway_acceleration:
            expected[j] = np.copysign(config.breakaway_friction, nud_arm[j])
    print(f'\ncommanded arm accelerations {np.round(nud_arm, 2)} rad/s^2; break-away '
          f'torque {np.round(diff, 4)} N m')
    assert np.count_nonzero(expected) >= 2, 'the case must exercise the break-away'
    np.testing.assert_allclose(diff, expected, atol=1e-9)   # moving joints: nothing
    np.testing.assert_allclose(a.effort[7:], b.effort[7:], atol=1e-9)


def test_the_dob_is_told_the_break_away_torque_is_not_a_disturbance(model):
    """Each controller measures the torque it applied: the break-away controller's DOB, told to
    take its break-away torque out, estimates the same disturbance as the other's. Tick 1 gives
    the DOBs their first sample (an applied torque is known from the start), tick 2 their first
    estimate; a DOB that were not told (the same controller with the break-away forgotten
    before tick 2) differs by (1 - exp(-g dt)) of the break-away torque."""
    config = ControllerConfig(torque_rate_limit=1e9)
    with_ba = WholeBodyController(model, config)
    forgot = WholeBodyController(model, config)
    without = WholeBodyController(model, ControllerConfig(torque_rate_limit=1e9,
                                                          breakaway_friction=0.0))
    obs, ref = _tick(model, applied=np.zeros(9))
    first = [c.step(obs, ref, None, 1e-3) for c in (with_ba, forgot, without)]
    assert np.abs(first[0].effort - first[2].effort).max() > 0.2
    forgot._breakaway = None
    second = [c.step(_tick(model, f.effort)[0], ref, None, 1e-3)
              for c, f in zip((with_ba, forgot, without), first, strict=False)]
    told, untold, plain = (s.disturbance for s in second)
    expected_gap = (1 - np.exp(-config.dob_cutoff * 1e-3)) * config.breakaway_friction
    print(f'\nDOB estimate (arm) {np.round(plain[2:], 3)} N m; a DOB not told differs by '
          f'{np.abs(untold - plain).max():.3f} N m (expected {expected_gap:.3f})')
    assert np.abs(plain).max() > 0.05               # an estimate, not the zeros of a first sample
    np.testing.assert_allclose(told, plain, atol=1e-9)
    assert np.abs(untold - plain).max() == pytest.approx(expected_gap, rel=1e-6)


def test_off_and_bad_parameters():
    with pytest.raises(ValueError, match='breakaway_friction'):
        ControllerConfig(breakaway_friction=-0.1).validate()
    with pytest.raises(ValueError, match='breakaway_velocity'):
        ControllerConfig(breakaway_velocity=0.0).validate()
    with pytest.raises(ValueError, match='breakaway_acceleration'):
        ControllerConfig(breakaway_acceleration=float('nan')).validate()
