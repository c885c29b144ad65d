"""The PyBullet world behind a small interface (reset / step / read); no rclpy."""
