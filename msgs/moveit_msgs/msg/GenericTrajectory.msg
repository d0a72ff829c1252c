# GenericTrajectory: A reference trajectory in joint or Cartesian space.
std_msgs/Header header
trajectory_msgs/JointTrajectory[] joint_trajectory
moveit_msgs/CartesianTrajectory[] cartesian_trajectory
