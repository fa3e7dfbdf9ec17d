# Command from a controller to the sim. The sim applies it only while `controller`
# is the active controller and `mode` matches the sim's command_mode.
std_msgs/Header header          # stamp = stamp of the joint state the command answers
string controller
string mode                     # effort | velocity
string[] name                   # joint names; empty = the sim's documented joint order
float64[] data                  # N m or rad/s
