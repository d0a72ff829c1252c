# InterfaceValue: Names of interfaces with one value each.
string[] interface_names
float64[] values
