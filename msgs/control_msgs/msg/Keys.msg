# Keys: A stamped list of keys.
std_msgs/Header header
string[] keys
