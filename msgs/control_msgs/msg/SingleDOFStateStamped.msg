# SingleDOFStateStamped: Stamped controller state of one degree of freedom.
std_msgs/Header header
SingleDOFState dof_state
