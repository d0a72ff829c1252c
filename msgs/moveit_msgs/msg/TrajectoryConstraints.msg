# TrajectoryConstraints: Constraints along a trajectory.
Constraints[] constraints
