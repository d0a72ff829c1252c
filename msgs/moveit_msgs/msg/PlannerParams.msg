# PlannerParams: Planner parameters as key/value/description lists.
string[] keys
string[] values
string[] descriptions
