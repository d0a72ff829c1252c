# MotionPrimitiveSequence: An ordered list of motion primitives.
MotionPrimitive[] motions
