"""load_run: header stamps, fields per type, duplicates, frames, alignment helpers."""
from __future__ import annotations

import math

import numpy as np
import pytest
from synthetic_run import BASE_Y, POLYGON, cached_run, reference

from zmp_mm_control.analysis.arrays import (
    Series,
    align,
    interpolate,
    load_run,
    match,
    odom_to_base,
    quaternion_matrix,
    time_derivative,
    yaw_from_quaternion,
)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return cached_run(tmp_path_factory, 'default')


def test_fields_are_the_recorded_values_on_header_stamps(bag):
    path, truth = bag
    run = load_run(path)
    ref = run.reference
    assert ref.t_ns.dtype == np.int64 and len(ref) == truth.t.size
    np.testing.assert_allclose(ref.t, truth.t, atol=1e-12)
    np.testing.assert_array_equal(ref.position, truth.ref_position)
    p, v, a = reference(truth.t)
    np.testing.assert_array_equal(ref.velocity, v)
    np.testing.assert_array_equal(ref.acceleration, a)
    np.testing.assert_array_equal(run.ee_ground_truth.position, truth.gt_position)
    assert run.ee_ground_truth.frame_id == 'odom' and run.zmp.frame_id == 'base_link'
    odom = run.odom
    np.testing.assert_allclose(odom.yaw, 0.3, atol=1e-12)
    np.testing.assert_allclose(odom.position[:, 1], BASE_Y)
    assert odom.child_frame_id == 'base_link'
    np.testing.assert_allclose(run.support_polygon.vertices[-1][:, :2], POLYGON)
    margin = run.stability.value('margin')
    np.testing.assert_allclose(margin, truth.margin)
    assert run.stability.value('not_there') is None
    js = run.joint_states
    assert js.names[:2] == ['arm_joint_1', 'arm_joint_2'] and js.position.shape == (truth.t.size, 9)
    np.testing.assert_allclose(js.value('right_wheel_joint'), 0.8)
    tipped = run.plant_status.status_value('tipped')
    assert set(tipped) == {'false'} and len(tipped) == truth.t.size // 50
    assert run.truncated is False


def test_a_repeated_stamp_keeps_one_sample_and_says_so(bag):
    path, truth = bag
    run = load_run(path)
    gt = run.ee_ground_truth
    assert gt.duplicates == 1
    assert len(gt) == truth.t.size and np.all(np.diff(gt.t_ns) > 0)
    assert any('repeated an earlier stamp' in w and '/ground_truth/ee_pose' in w
               for w in run.warnings)


def test_missing_topic_is_none_not_an_error(tmp_path):
    from synthetic_run import write_run
    write_run(tmp_path / 'only', duration=0.2, topics={'/reference', '/odom'})
    run = load_run(tmp_path / 'only')
    assert run.reference is not None and run.odom is not None
    assert run.cop is None and run.zmp is None and run.get('/stability') is None
    assert '/zmp' not in run.series


def test_match_and_align_pair_equal_stamps_only():
    a = Series('/a', 't', np.array([0, 10, 20, 30], dtype=np.int64), {'v': np.arange(4.0)})
    b = Series('/b', 't', np.array([10, 15, 30, 40], dtype=np.int64), {'v': np.arange(4.0)})
    ia, ib = match(a, b)
    np.testing.assert_array_equal(a.t_ns[ia], b.t_ns[ib])
    np.testing.assert_array_equal(a.t_ns[ia], [10, 30])
    c = Series('/c', 't', np.array([30, 10], dtype=np.int64)[::-1].copy(), {'v': np.zeros(2)})
    t, (i_a, i_b, i_c) = align(a, b, c)
    np.testing.assert_array_equal(t, [10, 30])
    np.testing.assert_array_equal(b.t_ns[i_b], t)
    np.testing.assert_array_equal(c.t_ns[i_c], t)


def test_interpolate_only_inside_and_across_small_gaps():
    s = Series('/a', 't', np.array([0, 10, 20, 100], dtype=np.int64),
               {'p': np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 4.0], [10.0, 20.0]])})
    out = interpolate(s, 'p', np.array([5, 10, 15, 60, 150, -1]))
    np.testing.assert_allclose(out[:4], [[0.5, 1.0], [1.0, 2.0], [1.5, 3.0], [6.0, 12.0]])
    assert np.isnan(out[4:]).all()
    gapped = interpolate(s, 'p', np.array([15, 60, 100]), max_gap_ns=20)
    np.testing.assert_allclose(gapped[0], [1.5, 3.0])
    assert np.isnan(gapped[1]).all()
    np.testing.assert_allclose(gapped[2], [10.0, 20.0])     # an exact stamp is kept


def test_central_difference_is_exact_on_a_quadratic_with_uneven_steps():
    t = np.cumsum(np.r_[0.0, np.full(20, 0.001), np.full(20, 0.002)])
    p = 0.3 + 0.1 * t + 0.5 * 1.5 * t ** 2
    v = time_derivative(t, p)
    np.testing.assert_allclose(v[1:-1], 0.1 + 1.5 * t[1:-1], atol=1e-9)


def test_odom_to_base_undoes_the_base_pose_including_tilt():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t = rng.normal(size=(50, 3))
    p_base = rng.normal(size=(50, 3))
    rot = quaternion_matrix(q)
    np.testing.assert_allclose(rot @ rot.transpose(0, 2, 1), np.tile(np.eye(3), (50, 1, 1)),
                               atol=1e-12)
    p_odom = np.einsum('nij,nj->ni', rot, p_base) + t
    np.testing.assert_allclose(odom_to_base(p_odom, t, q), p_base, atol=1e-12)
    # a pure yaw, written out by hand
    yaw = 0.7
    qz = np.array([[0, 0, math.sin(yaw / 2), math.cos(yaw / 2)]])
    assert yaw_from_quaternion(qz)[0] == pytest.approx(yaw)
    got = odom_to_base(np.array([[1.0 + math.cos(yaw), 2.0 + math.sin(yaw), 0.0]]),
                       np.array([[1.0, 2.0, 0.0]]), qz)
    np.testing.assert_allclose(got, [[1.0, 0.0, 0.0]], atol=1e-12)
