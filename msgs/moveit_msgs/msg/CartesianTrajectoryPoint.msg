# CartesianTrajectoryPoint: A Cartesian point with its time from start.
CartesianPoint point
builtin_interfaces/Duration time_from_start
