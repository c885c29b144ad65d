"""The core's pinocchio model against PyBullet loaded from the same URDF."""
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from zmp_mm_control.core.model import ARM_JOINTS, NQ, RobotModel


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


@pytest.fixture(scope='module')
def bullet(model):
    """A PyBullet client with the nominal robot, fixed base and floating base."""
    client = p.connect(p.DIRECT)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'robot.urdf'
        path.write_text(model.urdf_text)
        floating = p.loadURDF(str(path), useFixedBase=False,
                              flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        fixed = p.loadURDF(str(path), useFixedBase=True,
                           flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    yield client, floating, fixed
    p.disconnect(client)


def joint_map(client, body):
    names = {}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        names[info[1].decode()] = (j, info[2], info[12].decode())
    return names


def place(client, body, q):
    """Put the floating PyBullet robot at the model's configuration q (base on the ground)."""
    dyn = p.getDynamicsInfo(body, -1, physicsClientId=client)
    orn = p.getQuaternionFromEuler([0, 0, q[2]])
    com_pos, com_orn = p.multiplyTransforms([q[0], q[1], 0.0], orn, dyn[3], dyn[4])
    p.resetBasePositionAndOrientation(body, com_pos, com_orn, physicsClientId=client)
    jm = joint_map(client, body)
    for name, angle in zip(ARM_JOINTS, q[3:], strict=False):
        p.resetJointState(body, jm[name][0], angle, physicsClientId=client)


def test_end_effector_pose_and_com_match_pybullet(model, bullet):
    client, body, _ = bullet
    jm = joint_map(client, body)
    ee = jm['ee_joint'][0]
    rng = np.random.default_rng(1)
    for _ in range(25):
        q = model.random_configuration(rng)
        place(client, body, q)
        state = p.getLinkState(body, ee, computeForwardKinematics=1, physicsClientId=client)
        oMee = model.ee_placement(q)
        np.testing.assert_allclose(oMee.translation, state[4], atol=1e-6)
        R_bullet = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        np.testing.assert_allclose(oMee.rotation, R_bullet, atol=1e-6)
        # Whole-robot centre of mass: PyBullet link COM frames weighted by link masses.
        total, moment = 0.0, np.zeros(3)
        base_com, _ = p.getBasePositionAndOrientation(body, physicsClientId=client)
        mass = p.getDynamicsInfo(body, -1, physicsClientId=client)[0]
        total += mass
        moment += mass * np.asarray(base_com)
        for j in range(p.getNumJoints(body, physicsClientId=client)):
            mass = p.getDynamicsInfo(body, j, physicsClientId=client)[0]
            com = p.getLinkState(body, j, computeForwardKinematics=1, physicsClientId=client)[0]
            total += mass
            moment += mass * np.asarray(com)
        assert total == pytest.approx(model.total_mass, abs=1e-9)
        np.testing.assert_allclose(model.center_of_mass(q), moment / total, atol=1e-6)


def test_arm_mass_matrix_matches_pybullet_with_base_fixed(model, bullet):
    client, _, body = bullet
    movable = [j for j in range(p.getNumJoints(body, physicsClientId=client))
               if p.getJointInfo(body, j, physicsClientId=client)[2] != p.JOINT_FIXED]
    names = [p.getJointInfo(body, j, physicsClientId=client)[1].decode() for j in movable]
    arm_cols = [names.index(n) for n in ARM_JOINTS]
    rng = np.random.default_rng(2)
    for _ in range(25):
        q = model.random_configuration(rng)
        positions = [0.0] * len(movable)
        for name, angle in zip(ARM_JOINTS, q[3:], strict=False):
            positions[names.index(name)] = float(angle)
        M_bullet = np.array(p.calculateMassMatrix(body, positions, physicsClientId=client))
        M_arm_bullet = M_bullet[np.ix_(arm_cols, arm_cols)]
        M_arm_pin = model.mass_matrix(q)[3:, 3:]
        np.testing.assert_allclose(M_arm_pin, M_arm_bullet, atol=1e-6)


def test_mass_matrix_is_symmetric_positive_definite(model):
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = model.mass_matrix(model.random_configuration(rng))
        assert A.shape == (NQ, NQ)
        np.testing.assert_allclose(A, A.T, atol=1e-12)
        assert np.linalg.eigvalsh(A).min() > 0


def test_jacobian_matches_finite_differences(model):
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(10):
        q = model.random_configuration(rng)
        J = model.ee_jacobian(q)
        p0 = model.ee_placement(q).translation
        fd = np.zeros((3, NQ))
        for i in range(NQ):
            dq = np.zeros(NQ)
            dq[i] = eps
            fd[:, i] = (model.ee_placement(q + dq).translation - p0) / eps
        np.testing.assert_allclose(J[:3], fd, atol=1e-5)


def test_inertias_are_physical(model):
    """Every body's inertia tensor is positive definite and obeys the triangle inequality."""
    for inertia in model.model.inertias[1:]:
        if inertia.mass == 0:
            continue
        eig = np.linalg.eigvalsh(inertia.inertia)
        assert eig.min() > 0
        assert eig[0] + eig[1] >= eig[2] - 1e-12
