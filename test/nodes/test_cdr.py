"""ros/cdr.py reads the serialized lockstep inputs exactly as rclpy deserializes them."""
import array

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, Transform, Twist
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.ros import cdr

FRAMES = ('', 'a', 'odom', 'base_link', 'abc', 'abcdefg')


def _header(msg, rng, frame):
    msg.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
    msg.header.stamp.nanosec = int(rng.integers(0, 10**9))
    msg.header.frame_id = frame
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


@pytest.mark.parametrize('frame', FRAMES)
def test_joint_state(frame):
    rng = np.random.default_rng(len(frame))
    reader = cdr.JointStateReader()
    for names in (['j1', 'joint_22', 'x'], [f'arm_joint_{i}' for i in range(7)], []):
        for n_eff in (len(names), 0):
            msg = JointState(name=names)
            stamp = _header(msg, rng, frame)
            msg.position = array.array('d', rng.normal(size=len(names)))
            msg.velocity = array.array('d', rng.normal(size=len(names)))
            msg.effort = array.array('d', rng.normal(size=n_eff))
            for _ in range(2):                      # the second time from the name cache
                s, got_names, q, v, e = reader.read(serialize_message(msg))
                assert s == stamp and list(got_names) == names
                assert q.tolist() == list(msg.position) and v.tolist() == list(msg.velocity)
                assert e.tolist() == list(msg.effort)


@pytest.mark.parametrize('frame', FRAMES)
@pytest.mark.parametrize('child', FRAMES[:4])
def test_odometry(frame, child):
    rng = np.random.default_rng(7)
    msg = Odometry()
    stamp = _header(msg, rng, frame)
    msg.child_frame_id = child
    p, o, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = rng.normal(size=7).tolist()
    tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z = \
        rng.normal(size=6).tolist()
    msg.pose.covariance = rng.normal(size=36)
    msg.twist.covariance = rng.normal(size=36)
    s, pos, orn, lin, ang = cdr.read_odometry(serialize_message(msg))
    assert s == stamp
    assert pos == (p.x, p.y, p.z) and orn == (o.x, o.y, o.z, o.w)
    assert lin == (tw.linear.x, tw.linear.y, tw.linear.z)
    assert ang == (tw.angular.x, tw.angular.y, tw.angular.z)
    assert cdr.stamp_ns(serialize_message(msg)) == stamp


@pytest.mark.parametrize('frame', FRAMES)
def test_point_stamped(frame):
    rng = np.random.default_rng(3)
    msg = PointStamped()
    stamp = _header(msg, rng, frame)
    msg.point.x, msg.point.y, msg.point.z = rng.normal(size=3).tolist()
    assert cdr.read_point_stamped(serialize_message(msg)) == (
        stamp, (msg.point.x, msg.point.y, msg.point.z))


@pytest.mark.parametrize('frame', FRAMES[:3])
@pytest.mark.parametrize('joints', ([], ['ee_link'], ['a', 'bcd']))
@pytest.mark.parametrize('n_vel', (0, 1, 2))
def test_reference(frame, joints, n_vel):
    rng = np.random.default_rng(5)
    msg = MultiDOFJointTrajectory(joint_names=joints)
    stamp = _header(msg, rng, frame)
    assert cdr.read_reference(serialize_message(msg)) == (stamp, None, None, None)
    pt = MultiDOFJointTrajectoryPoint()
    msg.points = [pt]
    assert cdr.read_reference(serialize_message(msg)) == (stamp, None, None, None)
    tf = Transform()
    (tf.translation.x, tf.translation.y, tf.translation.z, tf.rotation.x, tf.rotation.y,
     tf.rotation.z, tf.rotation.w) = rng.normal(size=7).tolist()
    twists = []
    for _ in range(2 * n_vel):
        t = Twist()
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = \
            rng.normal(size=6).tolist()
        twists.append(t)
    pt.transforms = [tf, Transform()]
    pt.velocities, pt.accelerations = twists[:n_vel], twists[n_vel:]
    pt.time_from_start.sec = 3
    msg.points = [pt, MultiDOFJointTrajectoryPoint()]

    def six(t):
        return (t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z)
    s, got_tf, vel, acc = cdr.read_reference(serialize_message(msg))
    assert s == stamp
    assert got_tf == (tf.translation.x, tf.translation.y, tf.translation.z, tf.rotation.x,
                      tf.rotation.y, tf.rotation.z, tf.rotation.w)
    assert vel == (six(twists[0]) if n_vel else None)
    assert acc == (six(twists[n_vel]) if n_vel else None)


def test_not_cdr_is_refused():
    for data in (b'', b'\x00\x00\x00\x00' + bytes(40), b'\x00\x01\x00\x00' + bytes(4)):
        with pytest.raises((cdr.CdrError, Exception)):
            cdr.read_odometry(data)
