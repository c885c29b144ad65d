"""The payload estimate (core/payload.py): its regressor against pinocchio's own dynamics of a
model that holds the payload, the fit on synthetic torques, and in closed loop against the
plant's true payload (the scenario's, and one picked up and put down at run time)."""
import numpy as np
import pytest

from zmp_mm_control.core.controller import ControllerConfig, WholeBodyController
from zmp_mm_control.core.model import ARM, RobotModel
from zmp_mm_control.core.payload import (
    PayloadEstimator,
    payload_parameters,
    payload_regressor,
    tool_link_regressor,
)
from zmp_mm_control.sim.disturbances import Disturbances, Payload
from zmp_mm_control.sim.scenario import load_scenario, run_in_process


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def test_the_regressor_is_the_payloads_torque(model):
    """A(q, qd, qdd) theta equals RNEA of the model holding the payload minus RNEA without it
    (an independent computation: pinocchio's inverse dynamics of the changed inertia)."""
    import pinocchio as pin
    rng = np.random.default_rng(3)
    held = RobotModel(model.urdf_text)
    zero = np.zeros(10)
    for _ in range(10):
        q = model.random_configuration(rng)
        v, a = rng.normal(size=10), rng.normal(size=10)
        mass, com = rng.uniform(0.5, 8.0), rng.uniform(-0.1, 0.1, size=3)
        held.set_payload(mass, com)
        expected = (pin.rnea(held.model, held.data, q, v, a)
                    - pin.rnea(model.model, model.data, q, v, a))[ARM]
        got = tool_link_regressor(model, q, v, a).dot(payload_parameters(model, mass, com))
        assert np.abs(got - expected).max() < 1e-9 * max(np.abs(expected).max(), 1.0)
        at_rest = (pin.rnea(held.model, held.data, q, zero, zero)
                   - pin.rnea(model.model, model.data, q, zero, zero))[ARM]
        linear = payload_regressor(model, q, zero, zero).dot(np.r_[mass, mass * com])
        assert np.abs(linear - at_rest).max() < 1e-9 * max(np.abs(at_rest).max(), 1.0)
    held.set_payload(0.0, np.zeros(3))
    assert held.total_mass == pytest.approx(model.total_mass)
    assert np.allclose(held.mass_matrix(q), model.mass_matrix(q), atol=1e-12)


def test_set_payload_names_a_bad_value(model):
    held = RobotModel(model.urdf_text)
    for mass, com in ((-1.0, (0, 0, 0)), (float('nan'), (0, 0, 0)), (1.0, (0, float('inf'), 0)),
                      (1.0, (0, 0))):
        with pytest.raises(ValueError, match='payload'):
            held.set_payload(mass, com)
    assert held.payload_mass == 0.0


def test_the_fit_finds_a_payload_from_its_torques(model):
    """Synthetic DOB estimates: the torque of 3 kg at (0.02, -0.01, 0.06) m less what the model
    already holds, at a new pose at rest every window. The model's payload approaches it with
    the time constant (0.2 s; 4 s here), less the dead band, at the fixed point; the fit itself
    to the ridge's bias."""
    held = RobotModel(model.urdf_text)
    est = PayloadEstimator(held, time_constant=0.2, window=0.5, max_mass=15.0, dead_band=0.5,
                           com=(0.0, 0.0, 0.05))
    rng = np.random.default_rng(5)
    theta = np.array([3.0, 0.06, -0.03, 0.18])           # [m, m c]
    q0, w, zero = held.random_configuration(rng), rng.uniform(0.5, 2.0, size=10), np.zeros(10)
    for k in range(4000):
        q = q0 + 0.8 * np.sin(w * k * 1e-3)               # a slow tour of poses [rad]
        A = payload_regressor(held, q, zero, zero)
        now = np.concatenate([[held.payload_mass], held.payload_mass * held.payload_com])
        dhat = np.concatenate([[0.0, 0.0], A.dot(theta - now)])
        est.update(q, zero, dhat, 1e-3)
    print(f'\nfit {est.fit.mass:.4f} kg at {np.round(est.fit.com, 4)} m after {est.samples} '
          f'windows; the model holds {held.payload_mass:.4f} kg')
    assert est.fit.mass == pytest.approx(3.0, rel=2e-3)
    assert np.allclose(est.fit.com, theta[1:] / 3.0, atol=5e-4)
    assert held.payload_mass == pytest.approx(2.5, rel=2e-3)      # less the 0.5 kg dead band
    assert np.array_equal(held.payload_com, [0.0, 0.0, 0.05])     # at the fixed point


def test_the_fit_stays_within_its_bounds(model):
    held = RobotModel(model.urdf_text)
    est = PayloadEstimator(held, time_constant=0.2, window=0.5, max_mass=15.0, dead_band=0.5,
                           com=(0.0, 0.0, 0.05))
    rng = np.random.default_rng(6)
    zero, q = np.zeros(10), held.random_configuration(rng)
    for sign in (1.0, -1.0):                  # 40 kg, then "minus 40 kg" (a torque upward)
        theta = sign * np.array([40.0, 0.0, 0.0, 40.0])
        for k in range(3000):
            q = held.random_configuration(rng) if k % est.period == 0 else q
            A = payload_regressor(held, q, zero, zero)
            now = np.concatenate([[held.payload_mass], held.payload_mass * held.payload_com])
            est.update(q, zero, np.concatenate([[0.0, 0.0], A.dot(theta - now)]), 1e-3)
            assert 0.0 <= est.fit.mass <= 15.0 and 0.0 <= held.payload_mass <= 14.5 + 1e-9
        print(f'\nasked {theta[0]:+.0f} kg: fit {est.fit.mass:.3f} kg, held '
              f'{held.payload_mass:.3f} kg')
    assert held.payload_mass < 0.1                    # the upward torque took it back to ~0


def test_a_window_with_a_joint_at_its_stop_is_not_a_sample(model):
    held = RobotModel(model.urdf_text)
    est = PayloadEstimator(held, time_constant=0.2, window=0.5, max_mass=15.0, dead_band=0.5,
                           com=(0.0, 0.0, 0.05))
    q, zero = held.random_configuration(np.random.default_rng(7)), np.zeros(10)
    dhat = np.concatenate([[0.0, 0.0], payload_regressor(held, q, zero, zero).dot(
        [2.0, 0.0, 0.0, 0.1])])
    for k in range(200):
        est.update(q, zero, dhat, 1e-3, usable=(k % 15 != 14))   # never 20 usable in a row
    assert est.samples == 0 and held.payload_mass == 0.0


def test_the_controller_owns_the_model_it_changes(model):
    ctrl = WholeBodyController(model)
    assert ctrl.model is not model and ctrl.shaping.model is ctrl.model
    ctrl.model.set_payload(2.0, (0.0, 0.0, 0.05))
    assert model.payload_mass == 0.0


def test_the_dash_payload_is_learnt_while_holding():
    """tipover_dash: 7.5 kg at (0, 0, 0.05) m in ee_link, unknown to the controller, held with
    the arm reached forward. After the 1 s hold and 1 s of the slow reach (measured at this
    commit: 7.46 kg at (-0.003, -0.006, 0.038) m), against the plant's true payload: the fit's
    mass within 0.1 kg, the gravity torque it leaves unexplained at the final pose within
    0.6 N m (measured 0.42; the true payload's is 31.9 N m); the model holds the fit less 0.5 kg."""
    sc = load_scenario('tipover_dash')
    loop, _ = run_in_process(sc, seconds=2.0)
    q, _ = loop.world.model_configuration(loop.state)
    ctrl = loop.controller
    loop.close()
    m, c = ctrl.payload.fit.mass, np.asarray(ctrl.payload.fit.com)
    errors = sc.model_errors
    true = np.concatenate([[errors.payload_mass],
                           errors.payload_mass * np.asarray(errors.payload_offset)])
    zero = np.zeros(10)
    A = payload_regressor(ctrl.model, q, zero, zero)
    left = np.abs(A.dot(np.concatenate([[m], m * c]) - true)).max()
    print(f'\nfit {m:.3f} kg at {np.round(c, 4)} m; gravity torque left {left:.2f} N m of '
          f'{np.abs(A.dot(true)).max():.1f}; the model holds {ctrl.model.payload_mass:.3f} kg')
    assert abs(m - 7.5) < 0.1
    assert left < 0.6
    assert ctrl.model.payload_mass == pytest.approx(m - 0.5, abs=0.05)


def test_a_payload_picked_up_and_put_down_is_learnt(monkeypatch):
    """The paper's start pose, holding (default model errors: 1.5 kg held from the start and
    the links' errors); 3 kg more at (0, 0, 0.05) m picked up at 1.0 s and put down at 3.0 s (the
    plant's disturbances). The estimate's change 1.95 s after each within 0.4 kg of the true 3 kg
    (measured at this commit: +2.83 kg, then -2.76 kg), and the tool held within 0.25 mm
    throughout (measured 0.18 mm)."""
    sc = load_scenario('push_while_holding')
    events = Disturbances((Payload(1.0, 3.0, (0.0, 0.0, 0.05)), Payload(3.0, 0.0)))
    times = (0.95, 2.95, 4.95)
    masses = {}
    original = WholeBodyController.step

    def step(self, obs, *args, **kwargs):
        cmd = original(self, obs, *args, **kwargs)
        for t in times:
            if abs(obs.t - t) < 5e-4:
                masses[t] = cmd.payload_mass
        return cmd
    monkeypatch.setattr(WholeBodyController, 'step', step)
    loop, log = run_in_process(sc, disturbances=events, hold=1.0, tail=4.0)
    loop.close()
    a = log.arrays()
    err = np.linalg.norm(a['ee_position'] - a['ref_position'], axis=1)
    up, down = masses[times[1]] - masses[times[0]], masses[times[2]] - masses[times[1]]
    print(f'\nlearnt {masses}: {up:+.3f} kg, {down:+.3f} kg; tool error max '
          f'{err.max() * 1e3:.2f} mm')
    assert abs(up - 3.0) < 0.4 and abs(down + 3.0) < 0.4
    assert err.max() < 0.25e-3


def test_estimation_off_keeps_the_nominal_model(model):
    loop, _ = run_in_process(load_scenario('tipover_dash'), seconds=1.0,
                             controller=ControllerConfig(payload_estimation=False))
    assert loop.controller.model.payload_mass == 0.0
    loop.close()
