# OrientedBoundingBox: A box with a pose and extents.
geometry_msgs/Pose pose
geometry_msgs/Point32 extents
