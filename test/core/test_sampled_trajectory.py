"""core.sampled_trajectory: the plan as timed samples and its quintic interpolation, against
core.trajectory.Trajectory on the paper's plan; malformed samples refused naming the culprit."""
import dataclasses

import numpy as np
import pytest

from zmp_mm_control.core.model import RobotModel
from zmp_mm_control.core.sampled_trajectory import (
    DEFAULT_SPACING,
    PlanSamples,
    SampledTrajectory,
    sample_plan,
)
from zmp_mm_control.core.trajectory import Limits, ReferenceSample, Waypoint, plan
from zmp_mm_control.sim.scenario import load_scenario


def paper_plan():
    """The paper scenario's goal planned from the home pose with its limits (28.4 s)."""
    scenario = load_scenario('paper')
    model = RobotModel.from_urdf()
    placement = model.ee_placement(model.configuration([0, 0, 0],
                                                       scenario.initial_arm_positions))
    import pinocchio as pin
    q = np.array(pin.Quaternion(placement.rotation).coeffs())
    start = ReferenceSample.at_rest(np.array(placement.translation), q)
    waypoints, orientation = [], q
    for wp in scenario.goal.waypoints:
        if wp.orientation is not None:
            orientation = np.array(wp.orientation, float)
        waypoints.append(Waypoint(np.array(wp.position, float), orientation, wp.stop))
    return plan(start, waypoints, scenario.limits())


@pytest.fixture(scope='module')
def paper():
    traj = paper_plan()
    return traj, SampledTrajectory(sample_plan(traj))


def test_interpolation_matches_the_plan(paper):
    traj, sampled = paper
    assert 25.0 < traj.duration < 32.0
    assert sampled.duration == pytest.approx(traj.duration, abs=1e-12)
    n = len(sampled.samples.times)
    assert n == int(np.floor(traj.duration / DEFAULT_SPACING + 1e-9)) + 1 + \
        (traj.duration % DEFAULT_SPACING > 1e-9)
    # every 0.25 ms (the error peaks are narrow: at the plan's jerk switches) and 2000 random
    ts = np.sort(np.concatenate([np.arange(0.0, traj.duration, 0.00025),
                                 np.random.default_rng(2).uniform(0.0, traj.duration, 2000)]))
    exact = traj.sample_many(ts)
    got = sampled.sample_many(ts)
    err = {k: np.linalg.norm(got[k] - exact[k], axis=1).max()
           for k in ('position', 'linear_velocity', 'linear_acceleration',
                     'angular_velocity')}
    dq = np.abs(np.einsum('ij,ij->i', got['quaternion'], exact['quaternion']))
    orientation = 2 * np.arccos(np.minimum(dq, 1.0)).max()
    print(f'paper plan, {n} samples, {len(ts)} times: position {err["position"]:.3g} m, '
          f'velocity {err["linear_velocity"]:.3g} m/s, acceleration '
          f'{err["linear_acceleration"]:.3g} m/s^2, orientation {orientation:.3g} rad')
    assert err['position'] < 1e-6          # measured 0.35 um
    assert err['linear_velocity'] < 1e-4   # measured 71 um/s
    # a jerk switch inside a 20 ms interval: the quintic misses the kink of the acceleration
    # by up to about jerk * h / 26 (50 m/s^3: 0.039 m/s^2, the supremum found refining the
    # peaks to 5 us; 2000 random times alone find 0.020 to 0.037 depending on the seed)
    assert err['linear_acceleration'] < 0.04   # measured 0.0389 m/s^2
    assert err['angular_velocity'] < 1e-3
    assert orientation < 1e-5
    # at the samples themselves the interpolation is the samples
    s = sampled.samples
    mid = sampled.sample_many(s.times[::50])
    assert np.allclose(mid['position'], s.positions[::50], atol=1e-12)
    assert np.allclose(mid['linear_velocity'], s.linear_velocities[::50], atol=1e-12)
    # clamped: before 0 the start, after the end the final waypoint at rest
    assert np.allclose(sampled.sample(-1.0).position, traj.sample(0.0).position, atol=1e-12)
    end = sampled.sample(traj.duration + 5.0)
    assert np.allclose(end.position, [3.20, -0.05, 0.90], atol=1e-9)
    assert np.abs(end.linear_velocity).max() < 1e-12
    assert np.abs(end.linear_acceleration).max() < 1e-12


def test_sample_plan_spacing_widens_for_long_plans(paper):
    traj, _ = paper
    s = sample_plan(traj, spacing=0.001, max_points=1000)
    assert len(s.times) <= 1001
    assert s.times[-1] == pytest.approx(traj.duration, abs=1e-12)
    with pytest.raises(ValueError, match='spacing'):
        sample_plan(traj, spacing=0.0)


def _samples(n=5):
    t = np.arange(n) * 0.02
    z3 = np.zeros((n, 3))
    q = np.tile([0.0, 1.0, 0.0, 0.0], (n, 1))
    p = np.column_stack([0.1 * t, z3[:, 1], z3[:, 2] + 1.0])
    v = np.tile([0.1, 0.0, 0.0], (n, 1))
    return PlanSamples(t, p, q, v, z3.copy(), z3.copy(), z3.copy())


@pytest.mark.parametrize('change, culprit', [
    (dict(times=np.array([0.0, 0.02, 0.02, 0.06, 0.08])), 'times do not increase'),
    (dict(times=np.array([0.01, 0.02, 0.04, 0.06, 0.08])), 'first sample is at 0.01 s'),
    (dict(positions=np.zeros((4, 3))), 'positions has shape (4, 3), expected (5, 3)'),
    (dict(quaternions=np.zeros((5, 3))), 'quaternions has shape (5, 3), expected (5, 4)'),
    (dict(linear_accelerations=np.full((5, 3), np.nan)), 'linear_accelerations are not all '
     'finite'),
    (dict(quaternions=np.tile([0.0, 1.1, 0.0, 0.0], (5, 1))), 'quaternions are not unit'),
    (dict(times=np.array([]), positions=np.zeros((0, 3))), 'at least one sample'),
])
def test_malformed_samples_are_refused_naming_the_culprit(change, culprit):
    good = _samples()
    assert good.problems() == []
    SampledTrajectory(good)
    bad = dataclasses.replace(good, **change)
    with pytest.raises(ValueError) as err:
        SampledTrajectory(bad)
    assert culprit in str(err.value), str(err.value)


def test_a_single_sample_is_a_hold():
    s = _samples(1)
    traj = SampledTrajectory(s)
    assert traj.duration == 0.0
    assert np.allclose(traj.sample(0.5).position, s.positions[0])


def test_constant_velocity_line_is_exact():
    lim = Limits(0.25, 1.0, 50.0, 0.5, 2.0, 50.0)
    start = ReferenceSample.at_rest(np.array([0.6, 0.0, 0.95]), np.array([0.0, 1.0, 0.0, 0.0]))
    traj = plan(start, [Waypoint(np.array([1.1, 0.2, 0.95]), np.array([0.0, 1.0, 0.0, 0.0]))],
                lim)
    sampled = SampledTrajectory(sample_plan(traj))
    ts = np.linspace(0, traj.duration, 777)
    err = np.linalg.norm(sampled.sample_many(ts)['position'] - traj.sample_many(ts)['position'],
                         axis=1).max()
    assert err < 1e-6, err


def test_linear_acceleration_many_is_sample_bit_for_bit():
    """The vectorised preview equals sample() exactly: before the start, on the samples,
    between them, at and after the end."""
    from zmp_mm_control.core.sampled_trajectory import SampledTrajectory, sample_plan
    traj = plan(ReferenceSample.at_rest(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])),
                [Waypoint(np.array([0.4, -0.2, 0.1]), np.array([0.0, 0.0, 0.3826834, 0.9238795]))],
                Limits(0.25, 1.0, 50.0, 0.5, 2.0, 50.0))
    st = SampledTrajectory(sample_plan(traj, 0.02))
    ts = np.concatenate([[-1.0, 0.0], st._t[:5], np.linspace(0, st.duration, 997),
                         [st.duration, st.duration + 1.0]])
    many = st.linear_acceleration_many(ts)
    one = np.array([st.sample(t).linear_acceleration for t in ts])
    assert np.array_equal(many, one)


def test_the_speed_scaling_preview_is_the_windowed_maximum():
    """_acceleration_caps against its definition written out (a loop over the windows)."""
    import math

    from zmp_mm_control.core.sampled_trajectory import SampledTrajectory, sample_plan
    from zmp_mm_control.core.speed_scaling import SpeedScalingConfig, _acceleration_caps
    traj = plan(ReferenceSample.at_rest(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])),
                [Waypoint(np.array([0.5, 0.3, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]))],
                Limits(1.0, 3.0, 50.0, 0.5, 2.0, 50.0))
    cfg = SpeedScalingConfig()
    for p in (traj, SampledTrajectory(sample_plan(traj, 0.02))):
        grid = 0.01
        n = max(1, int(math.ceil(p.duration / grid)) + 1)
        ts = np.minimum(np.arange(n) * grid, p.duration)
        a = np.linalg.norm(p.sample_many(ts)['linear_acceleration'], axis=1)
        ahead = int(math.ceil(cfg.preview / grid))
        peak = np.array([a[i:i + ahead + 1].max() for i in range(n)])
        want = np.minimum(1.0, np.sqrt(cfg.acceleration_limit / np.maximum(peak, 1e-12)))
        assert np.array_equal(_acceleration_caps(p, cfg, grid), want)
        assert want.min() < 1.0        # the plan does exceed the limit somewhere
