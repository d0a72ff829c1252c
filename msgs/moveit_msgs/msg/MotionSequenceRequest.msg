# MotionSequenceRequest: A sequence of motion plan requests.
MotionSequenceItem[] items
