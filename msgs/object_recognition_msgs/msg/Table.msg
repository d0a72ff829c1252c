# Table: A table top: pose and convex hull.
std_msgs/Header header
geometry_msgs/Pose pose
geometry_msgs/Point[] convex_hull
