"""aastar_ros: Adaptive Advanced A* motion planning for ROS 2."""

__version__ = "0.1.0"
