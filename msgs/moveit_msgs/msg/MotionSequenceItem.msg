# MotionSequenceItem: One request of a motion sequence with its blend radius.
MotionPlanRequest req
float64 blend_radius
