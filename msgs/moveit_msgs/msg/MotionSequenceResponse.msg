# MotionSequenceResponse: The answer to a motion sequence request.
MoveItErrorCodes error_code
RobotState sequence_start
RobotTrajectory[] planned_trajectories
float64 planning_time
