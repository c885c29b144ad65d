"""A controller that takes over from a brake (core/controller.py ``take_over``): while the
plant overrides it, it commands what the plant applies, reached at the rate limit; after,
it ramps from there. Neither its commands nor the applied torque step."""
import numpy as np
import pytest
from controller_at_rest import at_rest

from zmp_mm_control.core.controller import ControllerConfig, WholeBodyController
from zmp_mm_control.core.model import RobotModel


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def test_the_first_command_is_the_brake_torques_then_it_ramps(model):
    dt = 1e-3
    step = ControllerConfig().torque_rate_limit * dt            # 20 N m a tick
    brake = np.array([0.0, -52.7, 0.0, -25.0, 0.0, 2.2, 0.0, 0.0, 0.0])
    obs, ref = at_rest(model, applied=brake)
    free = WholeBodyController(model).step(obs, ref, None, dt).effort
    # the case must exercise the limit: the free first command is more than a tick away
    assert np.abs(free - brake).max() > 1.5 * step, np.round(free - brake, 2)
    ctrl = WholeBodyController(model)
    ctrl.take_over(brake)
    first = ctrl.step(obs, ref, None, dt)
    np.testing.assert_array_equal(first.effort, brake)
    assert first.saturated
    # the brake let go: it goes on to the free command at the rate limit
    last, changes = first.effort, []
    for _ in range(20):
        effort = ctrl.step(obs, ref, None, dt).effort
        changes.append(np.abs(effort - last).max())
        last = effort
    assert max(changes) <= step + 1e-9
    assert changes[0] == pytest.approx(step)       # not held at the brake's torques


def test_a_brake_that_moves_is_chased_at_the_rate_limit_across_resets(model):
    """A brake whose torques jump by more than a tick's change (its onset, a respawned
    controller's first ticks): the commands change by at most the rate limit, reach the
    brake's torques and follow them; a reset between ticks (the node's, on every overridden
    tick) does not restart the ramp."""
    dt = 1e-3
    step = ControllerConfig().torque_rate_limit * dt
    brakes = [np.array([0.0, b, 0.0, b / 2, 0.0, 2.0, 0.0, -4.0, -4.0])
              for b in (-107.7, -115.9, -85.9, -67.8, -51.0, -39.7, -30.0, -25.0, -22.0,
                        -20.0, -19.0, -18.5, -18.2, -18.0)]
    ctrl = WholeBodyController(model)
    obs, ref = at_rest(model, applied=np.zeros(9))
    last = ctrl.step(obs, ref, None, dt).effort          # the law's own command, far away
    assert np.abs(last - brakes[0]).max() > 3 * step
    for k, brake in enumerate(brakes):
        obs, ref = at_rest(model, applied=brake)
        ctrl.reset()
        ctrl.take_over(brake)
        effort = ctrl.step(obs, ref, None, dt).effort
        assert np.abs(effort - last).max() <= step + 1e-9, k
        last = effort
    # caught up: the last commands are the brake's torques (it moved < a step a tick)
    np.testing.assert_array_equal(last, brakes[-1])


def test_a_bad_effort_is_ignored(model):
    obs, ref = at_rest(model, applied=None)
    free = WholeBodyController(model).step(obs, ref, None, 1e-3).effort
    for bad in (None, np.full(9, np.nan), np.zeros(7)):
        ctrl = WholeBodyController(model)
        ctrl.take_over(bad)
        np.testing.assert_array_equal(ctrl.step(obs, ref, None, 1e-3).effort, free)
