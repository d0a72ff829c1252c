# DisplayTrajectory: Trajectories to show, with their start state.
string model_id
RobotTrajectory[] trajectory
RobotState trajectory_start
