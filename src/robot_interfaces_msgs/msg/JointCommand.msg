# Command from a controller to the sim, on the controller's own command topic
# (/<controller>/commands, given in its SwitchController request). The sim applies it only
# while `controller` is the active controller, `token` is the one of that activation and
# `mode` matches the sim's command_mode.
std_msgs/Header header          # stamp = stamp of the joint state the command answers
string controller
string mode                     # effort | velocity
string[] name                   # joint names; empty = the sim's documented joint order
float64[] data                  # N m or rad/s
uint64 token                    # from the SwitchController response of this activation
float64 max_age                 # s of sim time: applied only to states at most this much newer than
                                # the one it answers, else the safe hold (0 = the sim's command_timeout)
