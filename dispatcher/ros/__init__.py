"""The ROS 2 side, the only rclpy importer: the node, its environment, conversions, the simulated car."""
