# SpeedScalingFactor: Speed scaling factor of a controller.
float64 factor
