# JointLimits: Position, velocity, acceleration and jerk limits of a joint.
string joint_name
bool has_position_limits
float64 min_position
float64 max_position
bool has_velocity_limits
float64 max_velocity
bool has_acceleration_limits
float64 max_acceleration
bool has_jerk_limits
float64 max_jerk
