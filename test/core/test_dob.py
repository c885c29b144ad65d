"""The joint disturbance observer recovers a disturbance it is not told about."""
import numpy as np
import pytest

from zmp_mm_control.core.dob import JointDisturbanceObserver


def simulate(d_true, cutoff=100.0, dt=1e-3, steps=2000, mass=2.0):
    """A 2-dof point mass M qdd + d = tau with a sinusoidal drive, semi-implicit Euler."""
    M = np.diag([mass, 0.5 * mass])
    dob = JointDisturbanceObserver(2, cutoff)
    qd = np.zeros(2)
    history = []
    for k in range(steps):
        t = k * dt
        tau = np.array([np.sin(3 * t), np.cos(2 * t)])
        d = d_true(t)
        qdd = np.linalg.solve(M, tau - d)
        qd = qd + qdd * dt
        history.append((t, dob.update(M, np.zeros(2), tau, qd, dt).copy(), d.copy()))
    return history


def test_constant_disturbance_is_recovered():
    hist = simulate(lambda t: np.array([1.5, -0.7]))
    _, est, d = hist[-1]
    np.testing.assert_allclose(est, d, atol=0.02)


def test_estimate_is_a_first_order_lag_at_the_cutoff():
    """After 1/g seconds a step disturbance is ~63 % estimated."""
    cutoff = 50.0
    hist = simulate(lambda t: np.array([1.0, 0.0]) * (t >= 0.5), cutoff=cutoff)
    t_idx = {round(t, 6): i for i, (t, _, _) in enumerate(hist)}
    est_at = hist[t_idx[round(0.5 + 1 / cutoff, 6)]][1][0]
    assert est_at == pytest.approx(1 - np.exp(-1), abs=0.05)


def test_bad_cutoff_is_refused():
    with pytest.raises(ValueError, match='cutoff'):
        JointDisturbanceObserver(3, 0.0)
