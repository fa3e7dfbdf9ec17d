# The trajectory generator's set-point stream, latched (transient local) on
# /trajectory_generator/stream. Published when the generator starts streaming set-points
# (a goal, a hold) and when it stops (it yields: set-points published by others are then
# not overridden). A controller that waits for the set-point of each state in lockstep
# (reference_sync_period > 0) waits only for the states the stream covers.
std_msgs/Header header          # stamp: node time of the change (frame_id empty)
bool streaming                  # true: set-points are being published; false: idle
float64 first                   # s, stamp of the stream's first set-point
float64 last                    # s, stamp of its last set-point when streaming is false, else 0
float64 period                  # s between set-points (1 / rate)
bool synchronized               # sync_to_states: sampled at and stamped with state stamps
