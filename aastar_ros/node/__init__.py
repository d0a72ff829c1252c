"""ROS 2 adapter of aastar_ros: the aastar_planner node, its conversions, trajectory timing and matrix file."""
