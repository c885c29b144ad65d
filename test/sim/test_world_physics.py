"""Headless physics: the true robot falls without torques, holds with the right compensation."""
import numpy as np
import pytest

from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.sim.model_errors import ModelErrors, apply_model_errors
from zmp_mm_control.sim.world import PlantConfig, World

ARM_HOME = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.7, 0.0])


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def run_gravity_compensation(model, world, seconds):
    state = world.reset(ARM_HOME)
    q_start, _ = world.model_configuration(state)
    ee_start = state.ee_position.copy()
    for _ in range(int(seconds / world.config.dt)):
        q, _ = world.model_configuration(state)
        tau = np.concatenate([model.gravity_torques(q)[3:], [0.0, 0.0]])
        state = world.step(tau)
    return state, np.linalg.norm(state.ee_position - ee_start)


def test_arm_falls_with_zero_torque(model):
    world = World(model.urdf_text, PlantConfig())
    state = world.reset(ARM_HOME)
    z0 = state.ee_position[2]
    for _ in range(500):
        state = world.step(np.zeros(9))
    world.close()
    assert z0 - state.ee_position[2] > 0.2   # [m] it falls, friction is not holding it


def test_nominal_gravity_compensation_holds_without_model_errors(model):
    world = World(apply_model_errors(model.urdf_text, ModelErrors.none()), PlantConfig())
    state, drift = run_gravity_compensation(model, world, 5.0)
    world.close()
    assert drift < 1e-3, f'end-effector drifted {drift * 1e3:.3f} mm in 5 s'
    assert not state.tipped


def test_nominal_gravity_compensation_drifts_with_model_errors(model):
    world = World(apply_model_errors(model.urdf_text, ModelErrors.default()), PlantConfig())
    _, drift = run_gravity_compensation(model, world, 5.0)
    world.close()
    assert drift > 0.02, f'model errors should matter; drift only {drift * 1e3:.3f} mm'


def test_static_cop_is_com_ground_projection(model):
    world = World(model.urdf_text, PlantConfig())
    state = world.reset(ARM_HOME)
    q, _ = world.model_configuration(state)
    com = model.center_of_mass(q)
    world.close()
    np.testing.assert_allclose(state.cop[:2], com[:2], atol=1e-3)


def test_efforts_are_saturated_and_reported(model):
    world = World(model.urdf_text, PlantConfig())
    world.reset(ARM_HOME)
    huge = np.full(9, 1e6)
    state = world.step(huge)
    world.close()
    np.testing.assert_allclose(state.effort, world.effort_limit)


def test_two_runs_are_identical(model):
    def run():
        world = World(model.urdf_text, PlantConfig())
        state = world.reset(ARM_HOME)
        trace = []
        for k in range(300):
            tau = np.concatenate([np.sin(0.01 * k) * np.ones(7), [5.0, 4.0]])
            state = world.step(tau)
            trace.append(np.concatenate([state.position, state.velocity]))
        world.close()
        return np.array(trace)
    np.testing.assert_array_equal(run(), run())


def test_friction_holds_a_small_torque(model):
    """Static friction 0.5 N m: the wrist joint does not start under 0.3 N m beyond gravity."""
    world = World(model.urdf_text, PlantConfig())
    state = world.reset(np.zeros(7))     # arm upright: the last joint's axis is vertical
    q0 = state.position[6]
    for _ in range(200):
        q, _ = world.model_configuration(state)
        tau = np.concatenate([model.gravity_torques(q)[3:], [0, 0]])
        tau[6] += 0.3
        state = world.step(tau)
    moved_small = abs(state.position[6] - q0)
    for _ in range(200):
        q, _ = world.model_configuration(state)
        tau = np.concatenate([model.gravity_torques(q)[3:], [0, 0]])
        tau[6] += 1.0
        state = world.step(tau)
    moved_large = abs(state.position[6] - q0)
    world.close()
    assert moved_small < 1e-3
    assert moved_large > 1e-2


def test_bad_config_is_refused_naming_the_parameter():
    with pytest.raises(ValueError, match='static_friction'):
        PlantConfig(static_friction=-1.0).validate()
    with pytest.raises(ValueError, match='dt'):
        PlantConfig(dt=0.0).validate()


def test_model_errors_change_the_true_robot(model):
    import pinocchio as pin
    true_text = apply_model_errors(model.urdf_text, ModelErrors.default())
    nominal = pin.buildModelFromXML(model.urdf_text)
    true = pin.buildModelFromXML(true_text)
    m_nominal = sum(i.mass for i in nominal.inertias)
    m_true = sum(i.mass for i in true.inertias)
    assert m_true - m_nominal > 1.0    # the payload and mass errors
    with pytest.raises(ValueError, match='no_such_link'):
        apply_model_errors(model.urdf_text, ModelErrors(com_offsets={'no_such_link': (0, 0, 0)}))


def test_support_load_is_shared_symmetrically(model):
    """A symmetric robot at rest loads its left and right supports alike (compliant contacts
    make the four-point support determinate), so no wheel slips for want of load."""
    world = World(model.urdf_text, PlantConfig())
    state = world.reset(ARM_HOME)
    world.close()
    f = state.normal_forces
    assert f['left_wheel_link'] == pytest.approx(f['right_wheel_link'], rel=0.02)
    assert f['caster_1_link'] == pytest.approx(f['caster_2_link'], rel=0.02)
    assert sum(f.values()) == pytest.approx(model.total_mass * 9.81, rel=0.01)
