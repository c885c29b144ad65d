"""The rclpy internals ros/ relies on exist in the installed rclpy, which is the one they were
written against (ros-jazzy-rclpy 7.1.6): a new rclpy fails here first, naming what to re-check
(ros/lean_executor.py, ros/qos_events.py, ros/time_source.py)."""
import inspect
from importlib.metadata import version

import rclpy.subscription
import rclpy.task
import rclpy.waitable
from rclpy.executors import Executor
from rclpy.impl.implementation_singleton import rclpy_implementation

from zmp_mm_control.ros.qos_events import RCLPY_VERSION

# attribute -> where ros/ uses it
EXECUTOR_PRIVATE = ('_context', '_guard', '_sigint_gc', '_is_shutdown', '_tasks', '_tasks_lock')


def test_installed_rclpy_is_the_one_ros_was_written_against():
    assert version('ros-jazzy-rclpy') == RCLPY_VERSION, (
        'rclpy changed: re-check the private uses in ros/lean_executor.py and '
        'ros/qos_events.py, then update RCLPY_VERSION')


def test_private_names_used_by_the_lean_executor_exist():
    executor_src = inspect.getsource(Executor)
    for name in EXECUTOR_PRIVATE:
        assert f'self.{name}' in executor_src, f'Executor.{name} (ros/lean_executor.py)'
    assert 'def _set_executor' in inspect.getsource(rclpy.task.Future)
    assert 'self._callback_type' in inspect.getsource(rclpy.subscription.Subscription)
    assert 'self._futures' in inspect.getsource(rclpy.waitable.Waitable)
    assert hasattr(rclpy_implementation, 'WaitSet')


def test_time_source_private_names_exist():
    """ros/time_source.share_time_source: Node._time_source, TimeSource._clock_sub."""
    import rclpy.node
    import rclpy.time_source
    assert 'self._time_source' in inspect.getsource(rclpy.node.Node)
    assert 'self._clock_sub' in inspect.getsource(rclpy.time_source.TimeSource)


def test_qos_event_handlers_are_waitables_of_the_node(ros_domain):
    """What drop_qos_event_handlers removes and restore puts back, on a live node."""
    import rclpy
    from std_msgs.msg import String

    from zmp_mm_control.ros.qos_events import drop_qos_event_handlers, restore_qos_event_handlers
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = rclpy.create_node('qos_events_probe', context=context,
                                 enable_rosout=False, start_parameter_services=False)
        node.create_publisher(String, 'probe_topic', 1)
        node.create_subscription(String, 'probe_topic', lambda _m: None, 1)
        before = len(list(node.waitables))
        removed = drop_qos_event_handlers(node)
        assert removed >= 2 and len(list(node.waitables)) == before - removed
        restore_qos_event_handlers(node)
        assert len(list(node.waitables)) == before
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
