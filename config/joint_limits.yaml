# Joint limits for the manutec r2 in the ROS joint_limits format (URDF has no accelerations).
# Velocities mirror urdf/manutec_r2.urdf. Sources as in the URDF comments:
#   joint_1..3 velocity [r3-DFVLR]; joint_4..6 velocity 3.1 [r3-MSL refSpeedMax / EST motor bound 315/|gear ratio|].
#   Accelerations [EST]: joints 1-3 = (torque limit - gravity torque) / diagonal inertia, arm stretched horizontally
#   with a 15 kg load, DFVLR model-2 constants (10.4, 8.8, 10.3 rad/s^2, rounded down);
#   joints 4-6 = MSL demo reference 60 rad/s^2 derated by 50 % (no wrist torque data).
joint_limits:
  joint_1:
    has_velocity_limits: true
    max_velocity: 3.0        # rad/s [r3-DFVLR]
    has_acceleration_limits: true
    max_acceleration: 10.0   # rad/s^2 [EST]
  joint_2:
    has_velocity_limits: true
    max_velocity: 1.5        # rad/s [r3-DFVLR]
    has_acceleration_limits: true
    max_acceleration: 8.5    # rad/s^2 [EST]
  joint_3:
    has_velocity_limits: true
    max_velocity: 5.2        # rad/s [r3-DFVLR]
    has_acceleration_limits: true
    max_acceleration: 10.0   # rad/s^2 [EST]
  joint_4:
    has_velocity_limits: true
    max_velocity: 3.1        # rad/s [r3-MSL]
    has_acceleration_limits: true
    max_acceleration: 30.0   # rad/s^2 [EST]
  joint_5:
    has_velocity_limits: true
    max_velocity: 3.1        # rad/s [r3-MSL]
    has_acceleration_limits: true
    max_acceleration: 30.0   # rad/s^2 [EST]
  joint_6:
    has_velocity_limits: true
    max_velocity: 3.1        # rad/s [EST]
    has_acceleration_limits: true
    max_acceleration: 30.0   # rad/s^2 [EST]
