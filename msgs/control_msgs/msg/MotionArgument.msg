# MotionArgument: A named numeric argument of a motion primitive.
string name
float64 value
