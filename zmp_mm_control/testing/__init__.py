"""Test helpers that start with ROS: a probe node, a command relay, a traffic source."""
from .probe import RosProbe

__all__ = ['RosProbe']
