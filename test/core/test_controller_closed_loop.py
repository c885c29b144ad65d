"""The controller in closed loop with the PyBullet world in-process, under the default model
errors: the end-effector follows a 1 m line while the base drives (errors vs ground truth)."""
import numpy as np
import pytest

from zmp_mm_control.core.controller import ControllerConfig, Observation, Reference
from zmp_mm_control.core.trajectory import Limits
from zmp_mm_control.sim.closed_loop import ClosedLoop, straight_line, tracking_errors
from zmp_mm_control.sim.model_errors import ModelErrors

ARM_HOME = [0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0]
LIMITS = Limits(linear_velocity=0.3, linear_acceleration=1.0, linear_jerk=50.0,
                angular_velocity=0.5, angular_acceleration=2.0, angular_jerk=50.0)


@pytest.fixture(scope='module')
def line_run():
    loop = ClosedLoop(ARM_HOME, ModelErrors.default())
    line = straight_line(loop.start_sample(), [1.0, 0.0, 0.0], LIMITS)
    duration = float(line.breakpoints()[-1])
    log = loop.run(line, duration + 1.5, start_time=1.0)    # 1 s hold first: the DOB settles
    yield loop, log, duration
    loop.close()


def test_line_tracking_meets_the_paper_bounds(line_run):
    loop, log, _ = line_run
    e = tracking_errors(log, loop.dt)
    print({k: f'{v * 1e3:.4f} mm' if 'position' in k else f'{v:.5f} m/s' for k, v in e.items()})
    # measured 0.035 mm / 0.056 mm / 0.0035 m/s (paper: 1 mm, ~0, 0.01 m/s): 1.5x margins
    assert e['max_position_error_accel'] < 1.5 * 0.035e-3
    assert e['max_position_error_const'] < 1.5 * 0.056e-3
    assert e['max_velocity_error'] < 1.5 * 0.0035


def test_the_base_drives_the_motion(line_run):
    """The arm alone cannot reach 1 m ahead: the base moved about as far as the tool."""
    _, log, _ = line_run
    a = log.arrays()
    travelled = a['base_pose'][-1, 0] - a['base_pose'][0, 0]
    assert 0.8 < travelled < 1.2
    assert not np.any(a['tipped'])
    assert set(a['mode']) == {'tracking'}


def test_without_dob_the_model_errors_show():
    """The same run without the disturbance observer: errors clearly larger (the DOB matters)."""
    loop = ClosedLoop(ARM_HOME, ModelErrors.default(),
                      controller=ControllerConfig(dob_enabled=False))
    line = straight_line(loop.start_sample(), [0.3, 0.0, 0.0], LIMITS)
    log = loop.run(line, float(line.breakpoints()[-1]) + 1.0, start_time=1.0)
    loop.close()
    assert tracking_errors(log, loop.dt)['max_position_error'] > 1e-3


def test_non_finite_input_gives_the_safe_brake():
    loop = ClosedLoop(ARM_HOME, ModelErrors.none())
    ctrl = loop.controller
    obs = Observation(t=0.0, arm_position=np.array(ARM_HOME), arm_velocity=np.zeros(7),
                      wheel_velocity=np.array([np.nan, 0.0]), base_pose=np.zeros(3),
                      base_velocity=np.zeros(2))
    cmd = ctrl.step(obs, None, None, 1e-3)
    assert cmd.mode == 'brake' and 'wheel_velocity' in cmd.reason
    assert np.all(np.isfinite(cmd.effort))
    obs.wheel_velocity = np.zeros(2)
    bad_ref = Reference(position=np.array([np.inf, 0, 1]), quaternion=np.array([0, 0, 0, 1.0]))
    cmd = ctrl.step(obs, bad_ref, None, 1e-3)
    assert cmd.mode == 'brake' and 'position' in cmd.reason
    loop.close()


def test_hold_keeps_the_pose_without_reference():
    loop = ClosedLoop(ARM_HOME, ModelErrors.default())
    start = loop.state.ee_position.copy()
    loop.run(None, 2.0)
    drift = np.linalg.norm(loop.state.ee_position - start)
    loop.close()
    assert drift < 1e-3, f'{drift * 1e3:.3f} mm'
