# PipelineState: Request and response at a stage of a planning pipeline.
MotionPlanRequest request
MotionPlanResponse response
string pipeline_stage
