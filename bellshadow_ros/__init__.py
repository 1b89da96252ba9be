"""bellshadow: Bell violation shadows of a satellite constellation, as a ROS 2 node graph.

``bellshadow_ros.core`` is the physics (no rclpy); ``bellshadow_ros.nodes`` are
thin rclpy adapters over it; ``bellshadow_ros.viz`` streams to Rerun.
"""

__version__ = "0.1.0"
