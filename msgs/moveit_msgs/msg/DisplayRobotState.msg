# DisplayRobotState: A robot state to show, with highlighted links.
RobotState state
ObjectColor[] highlight_links
bool hide
