# MotionPlanDetailedResponse: A motion plan answer with all its stages.
RobotState trajectory_start
string group_name
RobotTrajectory[] trajectory
string[] description
float64[] processing_time
MoveItErrorCodes error_code
