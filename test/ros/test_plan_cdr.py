"""ros/plan_cdr.py against rclpy's own serialization: the bytes the generator publishes are
rclpy's for the same message (but for the padding, which rclpy leaves unset), and what the
controller reads is bit for bit what it read from rclpy's message objects."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from zmp_mm_control.core.sampled_trajectory import PlanSamples
from zmp_mm_control.nodes.controller import plan_from_msg
from zmp_mm_control.ros.cdr import CdrError
from zmp_mm_control.ros.plan_cdr import decode_plan, encode_plan
from zmp_mm_control.testing.plans import plan_message

FIELDS = ('times', 'positions', 'quaternions', 'linear_velocities', 'angular_velocities',
          'linear_accelerations', 'angular_accelerations')


def _samples(n: int, seed: int = 0) -> PlanSamples:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return PlanSamples(times=np.round(np.arange(n) * 0.02 + rng.uniform(0, 1e-3, n), 9),
                       positions=rng.normal(size=(n, 3)), quaternions=q / np.linalg.norm(
                           q, axis=1, keepdims=True),
                       linear_velocities=rng.normal(size=(n, 3)),
                       angular_velocities=rng.normal(size=(n, 3)),
                       linear_accelerations=rng.normal(size=(n, 3)),
                       angular_accelerations=rng.normal(size=(n, 3)))


def _msg(stamp_ns: int, s: PlanSamples, frame_id: str, names: list[str]):
    """The message as rclpy's objects, as the generator built it before."""
    return plan_message(stamp_ns, s, frame_id, tuple(names))


# frame ids of several lengths: the points start at both alignments (mod 8)
@pytest.mark.parametrize('frame_id,names,n', [('odom', ['ee_link'], 1), ('odom', ['ee_link'], 57),
                                              ('map', ['ee_link'], 57), ('o', ['a', 'bc'], 9),
                                              ('odom_', ['tool0'], 2)])
def test_bytes_and_values_are_rclpys(frame_id, names, n):
    s = _samples(n, seed=n)
    stamp = 12_345_678_901
    ours = encode_plan(stamp, s, frame_id, tuple(names))
    theirs = serialize_message(_msg(stamp, s, frame_id, names))
    assert len(ours) == len(theirs)
    back = deserialize_message(ours, MultiDOFJointTrajectory)     # ours, read by rclpy
    assert (back.header.frame_id, list(back.joint_names)) == (frame_id, names)
    assert back.header.stamp.sec * 10**9 + back.header.stamp.nanosec == stamp
    read = plan_from_msg(back)
    assert np.array_equal(np.rint(read.times * 1e9), np.rint(s.times * 1e9))   # [ns] on the wire
    for f in FIELDS[1:]:
        assert np.array_equal(getattr(read, f), getattr(s, f)), f
    got_stamp, got_frame, got_names, got = decode_plan(theirs)
    assert (got_stamp, got_frame, got_names) == (stamp, frame_id, names)
    want = plan_from_msg(deserialize_message(theirs, MultiDOFJointTrajectory))
    for f in FIELDS:
        assert np.array_equal(getattr(got, f), getattr(want, f)), f


def test_other_layouts_and_short_buffers_are_refused():
    s = _samples(3)
    msg = _msg(0, s, 'odom', ['ee_link'])
    msg.points[1].velocities = []                  # not one twist per point
    with pytest.raises(CdrError):
        decode_plan(serialize_message(msg))
    data = encode_plan(0, s)
    with pytest.raises(CdrError):
        decode_plan(data[:-40])
    with pytest.raises(CdrError):
        decode_plan(b'\x01\x00' + data[2:])       # big endian
    empty = serialize_message(MultiDOFJointTrajectory())
    with pytest.raises(CdrError):
        decode_plan(empty)
