"""rclpy nodes: each turns messages into core calls and back, nothing more."""
