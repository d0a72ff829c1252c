# Float64Values: A stamped list of float64 values.
std_msgs/Header header
float64[] values
