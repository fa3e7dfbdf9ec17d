# State of one controller, published on ~/controller_state every control period.
std_msgs/Header header
string controller           # node name
string law                  # control law in use, e.g. computed_torque, pd_gravity
bool active                 # true while the sim applies this controller's commands
string command_mode         # effort | velocity
string[] axis_names         # names of the entries of reference/feedback/error (joints or task axes)
float64[] reference
float64[] feedback
float64[] error             # reference - feedback
float64[] error_rate
string[] joint_names        # names of the entries of command
float64[] command           # N m (effort) or rad/s (velocity), before the sim's saturation
# Running metrics since the last activation.
float64 error_rms
float64 error_max
float64 saturation_fraction # fraction of cycles with a command at an effort limit
float64 loop_rate           # achieved control rate, Hz
uint64 cycles
uint64 rejected_inputs      # inputs rejected (wrong size, non-finite, beyond the robot's limits)
string last_rejection       # the reason of the last rejected input ('' = none)
bool protective_stop        # the sim is in a protective stop (it applies no command)
