# CostSource: A box region with a cost density.
float64 cost_density
geometry_msgs/Vector3 aabb_min
geometry_msgs/Vector3 aabb_max
