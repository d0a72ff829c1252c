# DynamicInterfaceValues: State and command interface values of one item.
std_msgs/Header header
InterfaceValue states
InterfaceValue commands
