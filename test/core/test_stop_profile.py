"""core/stop_profile.py: the smooth stop is self-consistent (finite differences of its own
pose and velocity), bounded in deceleration and jerk, and stops where its formula says."""
import numpy as np
import pinocchio as pin
import pytest

from zmp_mm_control.core.controller import Reference
from zmp_mm_control.core.stop_profile import StopProfile, extrapolate, rotation

STEP_NS = 100_000          # [ns] 0.1 ms sampling
DT = STEP_NS * 1e-9


def reference(v, w=(0.0, 0.0, 0.0)) -> Reference:
    q = pin.Quaternion(pin.exp3(np.array([0.3, -0.2, 0.5])))
    return Reference(position=np.array([0.5, -0.1, 0.9]), quaternion=np.array(q.coeffs()),
                     linear_velocity=np.array(v, float), angular_velocity=np.array(w, float))


def sampled(stop: StopProfile, extra_s: float = 0.01):
    stamps = np.arange(stop.t0_ns, stop.end_ns + int(extra_s * 1e9), STEP_NS)
    refs = [stop.sample(int(s)) for s in stamps]
    return (np.array([r.position for r in refs]), np.array([r.linear_velocity for r in refs]),
            np.array([r.linear_acceleration for r in refs]), refs)


@pytest.mark.parametrize('speed', [0.25, 0.6, 0.03])
def test_the_stop_is_consistent_bounded_in_deceleration_and_jerk_and_ends_at_rest(speed):
    a, ramp = 1.0, 0.1
    direction = np.array([0.6, 0.8, 0.0])
    stop = StopProfile(5_000_000, reference(speed * direction), a, 2.0, ramp)
    p, v, acc, _ = sampled(stop)
    # its velocity is the derivative of its position, its acceleration that of its velocity
    np.testing.assert_allclose(np.gradient(p, DT, axis=0)[1:-1], v[1:-1], atol=1e-6)
    inside = slice(1, int(stop.duration / DT) - 1)
    np.testing.assert_allclose(np.gradient(v, DT, axis=0)[inside], acc[inside], atol=2e-3)
    dec = np.linalg.norm(acc, axis=1)
    assert dec.max() <= a + 1e-12
    if speed / a >= ramp:
        assert dec.max() == pytest.approx(a)
    jerk = np.abs(np.diff(dec)) / DT
    assert jerk.max() <= a / ramp * (1 + 1e-6)
    # along the velocity, at rest in the end, where the formula says
    assert np.allclose(v[-1], 0) and np.allclose(acc[-1], 0)
    travelled = p[-1] - p[0]
    assert np.allclose(np.cross(travelled, direction), 0, atol=1e-12)
    assert np.linalg.norm(travelled) == pytest.approx(stop.distance, rel=1e-9)
    if speed / a >= ramp:
        assert stop.distance == pytest.approx(speed ** 2 / (2 * a) + speed * ramp / 2)
    assert stop.sample(stop.end_ns + 10**9).position == pytest.approx(p[-1])


def test_without_a_ramp_it_is_the_linear_ramp_of_the_velocity():
    stop = StopProfile(0, reference([0.25, 0, 0]), 1.0, 2.0, ramp=0.0)
    assert stop.duration == pytest.approx(0.25)
    r = stop.sample(100_000_000)
    assert r.linear_velocity[0] == pytest.approx(0.25 * (1 - 0.1 / 0.25))
    assert r.linear_acceleration[0] == pytest.approx(-1.0)
    assert stop.distance == pytest.approx(0.25 ** 2 / 2)


def test_the_rotation_follows_the_angular_velocity_and_respects_its_bound():
    w = np.array([0.0, 0.0, 1.5])                  # [rad/s], needs more time than the line
    stop = StopProfile(0, reference([0.05, 0, 0], w), 1.0, 2.0, ramp=0.1)
    assert stop.duration == pytest.approx(1.5 / 2.0 + 0.1)
    _, _, _, refs = sampled(stop)
    for k in (100, 2000, 5000, 8000):
        R0, R1 = rotation(refs[k].quaternion), rotation(refs[k + 1].quaternion)
        omega = pin.log3(R1 @ R0.T) / DT            # [rad/s] in odom
        np.testing.assert_allclose(omega, refs[k].angular_velocity, atol=2e-4)
    assert max(np.linalg.norm(r.angular_acceleration) for r in refs) <= 2.0 + 1e-12


def test_extrapolate_carries_a_reference_at_its_acceleration():
    r = reference([0.2, 0, 0], [0, 0, 0.4])
    r.linear_acceleration = np.array([0.5, 0, 0])
    r.angular_acceleration = np.zeros(3)
    e = extrapolate(r, 0.02)
    assert e.position == pytest.approx(r.position + [0.2 * 0.02 + 0.25 * 0.02 ** 2, 0, 0])
    assert e.linear_velocity == pytest.approx([0.21, 0, 0])
    R = rotation(e.quaternion) @ rotation(r.quaternion).T
    assert pin.log3(R) == pytest.approx([0, 0, 0.008])


@pytest.mark.parametrize('args', [(0.0, 1.0, 0.1), (1.0, -1.0, 0.1), (1.0, 1.0, -0.1)])
def test_bad_bounds_are_refused(args):
    with pytest.raises(ValueError, match='StopProfile'):
        StopProfile(0, reference([0.1, 0, 0]), *args)
