# SingleDOFState: Controller state of one degree of freedom.
string name
float64 reference
float64 feedback
float64 feedback_dot
float64 error
float64 error_dot
float64 time_step
float64 output
