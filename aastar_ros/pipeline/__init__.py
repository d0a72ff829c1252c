"""The request pipeline: what one plan does, from a front end's request to its timed trajectory (ROS-free)."""
