# Health and timing of the sim, published about once per second and on every change.
std_msgs/Header header
string robot
string command_mode
string active_controller
bool paused
bool lockstep
bool holding                    # watchdog safe hold (gravity compensation + damping)
bool diverged                   # stopped after a divergence; call reset
bool protective_stop            # latched: the sim brakes and holds, applies no command until /sim/recover or /sim/reset
string stop_reason              # why: the joint (or EE, contact), the value, the limit, the active controller
uint64 protective_stops         # stops since start-up
uint64 activation               # switch counter: +1 at every change of the active controller
string sim_id                   # different for every sim start (a restarted sim has a new one)
uint64 resets                   # /sim/reset calls that reset the sim since start-up
float64 last_reset_time         # stamp of the first state after the latest reset, s of sim time (0: none)
string message
float64 sim_time
float64 target_rate             # Hz
float64 achieved_rate           # Hz, over the last window
float64 real_time_factor
uint64 steps
uint64 rejected_commands
uint64 ignored_commands         # well-formed commands from an inactive controller
uint64 overruns                 # real time: times it fell over max_catch_up behind (periods skipped)
uint64 stale_commands           # lockstep: commands answering an older state (dropped)
# State-to-command latency over the last window, s: /joint_states published -> the command
# echoing its stamp received by the sim. NaN when no command arrived in the window.
float64 latency_p50
float64 latency_p99
float64 latency_max
float64 commands_in_time        # fraction of the window's states answered before the next one
