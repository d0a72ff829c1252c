# KinematicSolverInfo: Joints, limits and links a kinematics solver handles.
string[] joint_names
moveit_msgs/JointLimits[] limits
string[] link_names
