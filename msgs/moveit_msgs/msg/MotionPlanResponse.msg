# MotionPlanResponse: The answer to a motion planning problem.
RobotState trajectory_start
string group_name
RobotTrajectory trajectory
float64 planning_time
MoveItErrorCodes error_code
