# SteeringControllerStatus: Status of a steering (vehicle) controller.
std_msgs/Header header
float64[] traction_wheels_position
float64[] traction_wheels_velocity
float64[] steer_positions
float64[] linear_velocity_command
float64[] steering_angle_command
