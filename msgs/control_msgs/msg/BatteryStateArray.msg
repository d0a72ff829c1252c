# BatteryStateArray: Several battery states in one message.
sensor_msgs/BatteryState[] battery_states
