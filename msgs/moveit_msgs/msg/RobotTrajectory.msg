# RobotTrajectory: A joint and a multi-DOF joint trajectory.
trajectory_msgs/JointTrajectory joint_trajectory
trajectory_msgs/MultiDOFJointTrajectory multi_dof_joint_trajectory
