"""Thin rclpy nodes: messages <-> core types, call core, publish."""
