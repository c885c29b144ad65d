"""rclpy plumbing shared by the nodes: QoS, stamps, parameters, executor, CDR decoding.

Every use of rclpy internals lives in this package."""
