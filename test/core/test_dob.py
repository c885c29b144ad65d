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


def test_a_configuration_dependent_inertia_leaves_no_bias():
    """Eq. 11's momentum balance: with M(q) = m (1 + q^2) the nominal h = C qd = m q qd^2
    (Lagrange) and Mdot qd = 2 m q qd^2. A DOB told h must take Mdot qd out of the momentum
    difference itself: the plain difference would estimate d - Mdot qd, here 3.3 N m off at the
    end (asserted > 1 N m below, so the case would show it)."""
    m, dt, cutoff = 2.0, 1e-3, 200.0
    dob = JointDisturbanceObserver(1, cutoff)
    q, qd, d_true = 0.2, 1.5, 0.4
    for _k in range(3000):
        M, h = m * (1 + q * q), m * q * qd * qd
        est = dob.update(np.array([[M]]), np.array([h]), np.array([tau := 0.5]), np.array([qd]),
                         dt).copy()
        qdd = (tau - h - d_true) / M               # semi-implicit Euler, as the plant
        qd += qdd * dt
        q += qd * dt
    M, h = m * (1 + q * q), m * q * qd * qd
    plain_bias = 2 * m * q * qd * qd               # what the plain momentum difference misses
    print(f'\nq {q:.2f} rad, qd {qd:.2f} rad/s: estimate {est[0]:.4f} N m (true {d_true}); '
          f'the plain momentum difference would be off by {plain_bias:.2f} N m')
    assert plain_bias > 1.0
    assert est[0] == pytest.approx(d_true, abs=0.01)
