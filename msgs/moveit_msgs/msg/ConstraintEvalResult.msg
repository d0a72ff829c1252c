# ConstraintEvalResult: Outcome of evaluating one constraint.
bool result
float64 distance
