"""World disturbances against physics: a held payload moves the true CoP as statics says, and a
push changes the robot's momentum by its impulse, at the point it names."""
import numpy as np
import pybullet as p
import pytest

from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.sim.disturbances import Disturbances, Payload, Push
from zmp_mm_control.sim.model_errors import ModelErrors, apply_model_errors
from zmp_mm_control.sim.world import PlantConfig, World

PAPER_HOME = (0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0)


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def _bodies(world):
    """(mass [kg], COM (3,) odom [m], COM orientation, angular velocity, inertia diagonal) of
    every link and of the held payload."""
    c, robot = world.client, world.robot
    pos, orn = p.getBasePositionAndOrientation(robot, physicsClientId=c)
    d = p.getDynamicsInfo(robot, -1, physicsClientId=c)
    out = [(d[0], np.array(pos), orn, np.array(p.getBaseVelocity(robot, physicsClientId=c)[1]),
            np.array(d[2]))]
    for j in range(p.getNumJoints(robot, physicsClientId=c)):
        ls = p.getLinkState(robot, j, computeLinkVelocity=1, computeForwardKinematics=1,
                            physicsClientId=c)
        d = p.getDynamicsInfo(robot, j, physicsClientId=c)
        out.append((d[0], np.array(ls[0]), ls[1], np.array(ls[7]), np.array(d[2])))
    if world._payload is not None:
        body = world._payload[0]
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
        d = p.getDynamicsInfo(body, -1, physicsClientId=c)
        out.append((d[0], np.array(pos), orn,
                    np.array(p.getBaseVelocity(body, physicsClientId=c)[1]), np.array(d[2])))
    return out


def _mass_moment(world) -> tuple[float, np.ndarray]:
    """Total mass [kg] and sum of m_i r_i [kg m] (odom) of the robot and its payload."""
    bodies = _bodies(world)
    return sum(b[0] for b in bodies), sum(b[0] * b[1] for b in bodies)


def _momentum(world, effort, brake=False) -> tuple[np.ndarray, np.ndarray]:
    """Linear momentum [kg m/s] of the whole robot over the next step, from how far its mass
    moment moves (PyBullet's own link velocities were up to 3 % off the COM positions' rate on
    a swinging arm), and the state after the step."""
    _, before = _mass_moment(world)
    state = world.step(effort, brake=brake)
    return (_mass_moment(world)[1] - before) / world.config.dt, state


def _contact_force(world) -> np.ndarray:
    """The ground's force on the robot [N] (normal + friction) in the last step, odom."""
    total = np.zeros(3)
    for cp in p.getContactPoints(world.robot, world.plane, physicsClientId=world.client):
        total += (cp[9] * np.array(cp[7]) + cp[10] * np.array(cp[11])
                  + cp[12] * np.array(cp[13]))
    return total


def test_a_held_payload_moves_the_true_cop_as_statics_predicts(model):
    """Braked at the paper's start pose: 5 kg taken 5 cm beyond the tool, then 10 kg to the
    side, then put down. At rest on flat ground the CoP is the ground projection of the COM of
    robot + payload: the shift is m / (M + m) times the payload's horizontal distance from the
    CoP without it."""
    world = World(apply_model_errors(model.urdf_text, ModelErrors.default()), PlantConfig())
    state = world.reset(PAPER_HOME)
    for _ in range(300):
        state = world.step(brake=True)
    mass, _ = _mass_moment(world)
    cop0 = state.cop[:2].copy()
    for m, offset in ((5.0, (0.0, 0.0, 0.05)), (10.0, (0.0, 0.1, 0.05)), (0.0, (0.0, 0.0, 0.0))):
        world.set_payload(m, offset)
        for _ in range(1000):
            state = world.step(brake=True)
        assert state.payload_mass == m and list(state.payload_offset) == list(offset)
        if m > 0:
            held = np.array(p.getBasePositionAndOrientation(world._payload[0])[0])
            predicted = m / (mass + m) * (held[:2] - cop0)
        else:
            predicted = np.zeros(2)
        measured = state.cop[:2] - cop0
        total, moment = _mass_moment(world)
        print(f'payload {m} kg at {offset}: CoP shift predicted {predicted * 1e3} mm, '
              f'measured {measured * 1e3} mm; COM projection - CoP '
              f'{(moment[:2] / total - state.cop[:2]) * 1e3} mm')
        # 0.3 mm: the braked arm gives a little under the load (0.7 mm at the tool)
        np.testing.assert_allclose(measured, predicted, atol=3e-4)
        np.testing.assert_allclose(state.cop[:2], moment[:2] / total, atol=1e-4)   # statics
        assert sum(state.normal_forces.values()) == pytest.approx(total * 9.81, rel=1e-4)
        assert not state.tipped
    world.close()


def _held_in_the_air(model) -> World:
    """The robot 3 m up (no contact: only gravity and the push act), arm straight up."""
    world = World(model.urdf_text, PlantConfig())
    world.reset(np.zeros(7))
    pos, orn = p.getBasePositionAndOrientation(world.robot, physicsClientId=world.client)
    p.resetBasePositionAndOrientation(world.robot, [pos[0], pos[1], pos[2] + 3.0], orn,
                                      physicsClientId=world.client)
    return world


def _angular_momentum(world) -> tuple[np.ndarray, np.ndarray]:
    """Angular momentum [kg m^2/s] about the robot's COM, and the COM (odom), of a robot whose
    joints do not move (braked): every link turns with the base."""
    bodies = _bodies(world)
    mass = sum(b[0] for b in bodies)
    com = sum(b[0] * b[1] for b in bodies) / mass
    v_com, omega = p.getBaseVelocity(world.robot, physicsClientId=world.client)
    base = bodies[0][1]
    total = np.zeros(3)
    for m, r, orn, w, inertia in bodies:
        R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        v = np.array(v_com) + np.cross(omega, r - base)          # rigid: one twist
        total += m * np.cross(r - com, v) + R @ (inertia * (R.T @ w))
    return total, com


@pytest.mark.parametrize('at, impulse', [('tool', (3.0, 0.0, 0.0)), ('tool', (0.0, -3.0, 1.0)),
                                         ('base', (5.0, 2.0, 0.0))])
def test_a_push_in_the_air_changes_momentum_by_the_impulse_at_its_point(model, at, impulse):
    """Free flight, braked (a rigid body): the linear momentum changes by the impulse and the
    angular momentum about the COM by the impulse's moment about it, sum of (point - COM) x
    F dt, with the point the ee_link or base_link origin."""
    world = _held_in_the_air(model)
    world.schedule(Disturbances((Push(0.005, impulse, at, 0.1),)))
    dt, g = world.config.dt, np.array([0.0, 0.0, -9.81])
    mass, _ = _mass_moment(world)
    p0, _ = _momentum(world, None, brake=True)
    l0, _ = _angular_momentum(world)
    moment = np.zeros(3)
    steps = 0
    for _ in range(150):
        _, com = _angular_momentum(world)
        state = world.state()
        point = state.ee_position if at == 'tool' else state.base_position
        p1, state = _momentum(world, None, brake=True)
        force = state.external_forces.get(at)
        if force is not None:
            moment += np.cross(point - com, force) * dt
            steps += 1
    l1, _ = _angular_momentum(world)
    world.close()
    assert steps == 100                          # 0.1 s in 1 ms steps, each force once
    dp = p1 - p0 - mass * g * 150 * dt           # gravity's share taken out
    print(f'{at} {impulse} N s: momentum change {dp} kg m/s; angular momentum change '
          f'{l1 - l0}, moment of the impulse {moment} kg m^2/s')
    np.testing.assert_allclose(dp, impulse, atol=0.005 * np.linalg.norm(impulse))
    np.testing.assert_allclose(l1 - l0, moment, atol=0.01 * np.linalg.norm(moment))
    assert np.linalg.norm(moment) > 0.5          # a real moment: the point is tested


@pytest.mark.parametrize('at, impulse', [('base', (5.0, 0.0, 0.0)), ('tool', (3.0, 0.0, 0.0))])
def test_a_push_on_the_ground_changes_momentum_by_the_impulse(model, at, impulse):
    """On the ground, wheels free (zero torque, no rolling resistance), forward, the arm held
    straight up by its own torques: the robot's momentum changes by the impulse plus what the
    ground gave, and the ground took only what spun the wheels up: the robot keeps
    M / (M + 2 I_W / R^2) of the impulse."""
    world = World(model.urdf_text, PlantConfig(rolling_resistance=0.0))
    world.reset(np.zeros(7))
    world.schedule(Disturbances((Push(0.005, impulse, at, 0.1),)))
    dt = world.config.dt
    mass, _ = _mass_moment(world)

    def hold():     # gravity compensation and a stiff PD on the arm: internal torques only
        s = world.state()
        q, _ = world.model_configuration(s)
        tau = model.gravity_torques(q)[3:] - 800.0 * s.position[:7] - 40.0 * s.velocity[:7]
        return np.concatenate([tau, [0.0, 0.0]])

    p0, state = _momentum(world, hold())
    ground = np.zeros(3)
    for _ in range(150):
        p1, state = _momentum(world, hold())
        ground += _contact_force(world) * dt
    wheel = world.link_index['left_wheel_link']
    i_wheel = max(p.getDynamicsInfo(world.robot, wheel, physicsClientId=world.client)[2])
    world.close()
    dp = p1 - p0
    ground[2] -= mass * 9.81 * 150 * dt           # the weight's share of the normal forces
    kept = mass / (mass + 2 * i_wheel / world.wheel_radius ** 2)
    print(f'{at} {impulse} N s on the ground: momentum change {dp} kg m/s, ground impulse '
          f'{ground} N s, balance {dp - impulse - ground}; kept {dp[0] / impulse[0]:.4f} of '
          f'the impulse, free wheels {kept:.4f}')
    np.testing.assert_allclose(dp, np.array(impulse) + ground, atol=1e-3 * impulse[0])
    assert dp[0] / impulse[0] == pytest.approx(kept, abs=0.01)
    assert not state.tipped


def test_events_are_due_once_at_their_time_and_reported(model):
    """A push's force shows on the states its steps lead to (like effort), a payload from its
    time on; reset clears both."""
    world = World(model.urdf_text, PlantConfig())
    world.reset(PAPER_HOME)
    world.schedule(Disturbances((Push(0.0105, (1.0, 0.0, 0.0), 'base', 0.02),
                                 Payload(0.012, 2.0, (0.0, 0.0, 0.1)),
                                 Payload(0.02, 0.0))))
    seen = []
    for _ in range(40):
        s = world.step(brake=True)
        seen.append((round(s.t * 1e3), s.external_forces.get('base'), s.payload_mass))
    pushed = [t for t, f, _ in seen if f is not None]
    assert pushed == list(range(12, 32))          # steps from t = 11 ms .. 30 ms, 20 of them
    assert all(f[0] == pytest.approx(50.0) for _, f, _ in seen if f is not None)   # 1 N s
    held = [t for t, _, m in seen if m == 2.0]
    assert held == list(range(13, 21))            # taken in the step from 12 ms, put down at 20
    world.push('tool', (0.0, 3.0, 0.0), 0.1)
    world.set_payload(1.0)
    assert world.step(brake=True).external_forces['tool'][1] == 3.0
    s = world.reset(PAPER_HOME)
    assert s.external_forces == {} and s.payload_mass == 0.0 and world._payload is None
    assert world.step(brake=True).external_forces == {}
    world.close()


def test_push_while_holding_is_survived_in_process():
    """config/scenarios/push_while_holding.yaml in the ClosedLoop (its disturbances handed to
    the World): 5 N s forward at the tool at 3 s while holding. Measured at this commit: the
    true-CoP margin 195 mm before, 158 mm least after (98 mm without the payload estimate;
    stability off: 15.5 mm), tool 0.44 mm after (2.3 mm without)."""
    from zmp_mm_control.sim.scenario import first_tip, load_scenario, run_in_process
    loop, log = run_in_process(load_scenario('push_while_holding'), tail=2.0)
    loop.close()
    a = log.arrays()
    before, after = (a['t'] > 2.5) & (a['t'] < 3.0), a['t'] >= 3.0
    error = np.linalg.norm(a['ee_position'] - a['ref_position'], axis=1)
    print(f"margin before {a['margin'][before].min() * 1e3:.1f} mm, least after "
          f"{a['margin'][after].min() * 1e3:.1f} mm, tool error {error[after].max() * 1e3:.2f} "
          f'mm, at the end {error[-1] * 1e3:.3f} mm')
    assert first_tip(log) is None
    assert a['margin'][before].min() > 0.18               # [m] at rest: 195 mm
    assert 0.14 < a['margin'][after].min() < 0.18         # the push acted; 158 mm left
    assert error[after].max() < 0.7e-3 and error[-1] < 0.05e-3   # [m] and back on the pose
