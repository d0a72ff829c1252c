# MultiDOFStateStamped: Stamped controller state of several degrees of freedom.
std_msgs/Header header
SingleDOFState[] dof_states
