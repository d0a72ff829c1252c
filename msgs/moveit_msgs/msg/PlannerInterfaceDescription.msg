# PlannerInterfaceDescription: A planning pipeline and its planners.
string name
string pipeline_id
string[] planner_ids
