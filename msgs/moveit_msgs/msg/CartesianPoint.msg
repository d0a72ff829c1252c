# CartesianPoint: Pose, twist and acceleration of a frame.
geometry_msgs/Pose pose
geometry_msgs/Twist velocity
geometry_msgs/Accel acceleration
