# GripperCommand: Gripper target position and effort limit.
float64 position
float64 max_effort
