"""The manipulability observer reaches the target and beats other self-motion configurations."""
import numpy as np
import pinocchio as pin
import pytest

from zmp_mm_control.core.manipulability import ManipulabilityConfig, ManipulabilityObserver
from zmp_mm_control.core.model import ARM, RobotModel

ARM_START = np.array([0.0, 0.3, 0.0, 1.2, 0.0, 1.0, 0.0])   # [rad] joints mid-range


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def self_motion_samples(model, observer, q, target, rng, n=30, steps=40, step=0.02):
    """Other arm configurations on the same self-motion manifold: walks along the null space of
    the arm's Jacobian from q, each step corrected back onto the target by Gauss-Newton."""
    samples = []
    for _ in range(n):
        qs = q.copy()
        direction = rng.normal(size=7)
        for _ in range(int(rng.integers(1, steps))):
            J = observer.arm_jacobian(qs)
            null = np.eye(7) - np.linalg.pinv(J) @ J
            d = null @ direction
            qs[ARM] = np.clip(qs[ARM] + step * d / max(np.linalg.norm(d), 1e-12),
                              observer._lo, observer._hi)
            for _ in range(20):
                J = observer.arm_jacobian(qs)
                qs[ARM] += np.linalg.pinv(J) @ observer._task_error(qs, target)
        if (np.linalg.norm(observer._task_error(qs, target)) < 1e-8
                and np.all(qs[ARM] >= observer._lo) and np.all(qs[ARM] <= observer._hi)):
            samples.append(qs)
    return samples


@pytest.mark.parametrize('dims', [6, 3])
def test_observer_reaches_target_and_beats_random_self_motion(model, dims):
    observer = ManipulabilityObserver(model, ManipulabilityConfig(task_dims=dims))
    q = np.concatenate([[0.3, -0.2, 0.4], ARM_START])
    target = model.ee_placement(q)
    target = pin.SE3(target.rotation, target.translation + np.array([0.1, 0.05, 0.05]))
    q_star = observer.solve(q, target)
    assert q_star is not None
    qs = q.copy()
    qs[ARM] = q_star
    assert np.linalg.norm(observer._task_error(qs, target)) < 1e-6
    rng = np.random.default_rng(5)
    others = self_motion_samples(model, observer, qs, target, rng)
    assert len(others) >= 10
    best_other = max(observer.objective(o) for o in others)
    assert observer.objective(qs) >= best_other - 1e-6
    assert observer.manipulability(qs) > np.median([observer.manipulability(o) for o in others])
