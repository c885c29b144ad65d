"""/planned_trajectory built from rclpy's message objects, point by point: the reference the
tests hold ``ros/plan_cdr.py``'s bytes against, and the plans tests hand to a controller."""
from __future__ import annotations

from geometry_msgs.msg import Transform, Twist
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from ..core.sampled_trajectory import PlanSamples


def plan_message(stamp_ns: int, s: PlanSamples, frame_id: str = 'odom',
                 joint_names: tuple[str, ...] = ('ee_link',)) -> MultiDOFJointTrajectory:
    """The MultiDOFJointTrajectory of `s` from `stamp_ns` (one transform, twist and
    acceleration a point; time_from_start rounded to ns)."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 10**9)
    msg.header.frame_id = frame_id
    msg.joint_names = list(joint_names)
    for i, t in enumerate(s.times.tolist()):
        pt = MultiDOFJointTrajectoryPoint()
        tf, vel, acc = Transform(), Twist(), Twist()
        tf.translation.x, tf.translation.y, tf.translation.z = s.positions[i].tolist()
        tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = s.quaternions[i].tolist()
        vel.linear.x, vel.linear.y, vel.linear.z = s.linear_velocities[i].tolist()
        vel.angular.x, vel.angular.y, vel.angular.z = s.angular_velocities[i].tolist()
        acc.linear.x, acc.linear.y, acc.linear.z = s.linear_accelerations[i].tolist()
        acc.angular.x, acc.angular.y, acc.angular.z = s.angular_accelerations[i].tolist()
        pt.transforms, pt.velocities, pt.accelerations = [tf], [vel], [acc]
        pt.time_from_start.sec, pt.time_from_start.nanosec = divmod(int(round(t * 1e9)), 10**9)
        msg.points.append(pt)
    return msg
