# DynamicInterfaceGroupValues: Values of the interfaces of named groups.
std_msgs/Header header
string[] interface_groups
InterfaceValue[] interface_values
