# JointTolerance: Position, velocity and acceleration tolerance of one joint.
string name
float64 position
float64 velocity
float64 acceleration
