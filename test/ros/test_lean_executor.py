"""LeanExecutor.spin ends with ExternalShutdownException when a RuntimeError comes out of a
tick while the context is being shut down (a SIGINT inside a pybind11 call's argument
conversion surfaces as "Unable to convert call argument"); other RuntimeErrors propagate."""
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from zmp_mm_control.ros.lean_executor import LeanExecutor


def _spin_with(ros_domain, on_message):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = rclpy.create_node('lean_executor_test', context=ctx)
    try:
        pub = node.create_publisher(String, '/lean_test', QoSProfile(depth=10))
        node.create_subscription(String, '/lean_test', lambda _m: on_message(ctx),
                                 QoSProfile(depth=10))
        executor = LeanExecutor(context=ctx)
        executor.add_node(node)
        pub.publish(String(data='x'))
        executor.spin()
    finally:
        node.destroy_node()
        ctx.try_shutdown()


def test_a_runtime_error_during_shutdown_ends_spin_as_a_shutdown(ros_domain):
    def interrupted(ctx):
        ctx.try_shutdown()       # what rclpy's signal handler does
        raise RuntimeError('Unable to convert call argument \'0\' to Python object')
    with pytest.raises(ExternalShutdownException):
        _spin_with(ros_domain, interrupted)


def test_a_runtime_error_with_the_context_alive_propagates(ros_domain):
    def broken(_ctx):
        raise RuntimeError('a bug in a callback')
    with pytest.raises(RuntimeError, match='a bug in a callback'):
        _spin_with(ros_domain, broken)
