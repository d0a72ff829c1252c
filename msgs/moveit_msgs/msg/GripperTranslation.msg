# GripperTranslation: A gripper motion along a direction.
geometry_msgs/Vector3Stamped direction
float32 desired_distance
float32 min_distance
