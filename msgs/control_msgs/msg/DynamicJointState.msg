# DynamicJointState: Interface values per joint, for any set of interfaces.
std_msgs/Header header
string[] joint_names
InterfaceValue[] interface_values
