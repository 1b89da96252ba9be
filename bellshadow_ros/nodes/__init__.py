"""rclpy nodes: thin adapters that declare parameters, wire topics and call the core."""
