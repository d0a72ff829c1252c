# CartesianTrajectory: A trajectory of one frame in Cartesian space.
std_msgs/Header header
string tracked_frame
CartesianTrajectoryPoint[] points
