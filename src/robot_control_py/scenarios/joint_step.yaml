# Seed step response: hold home, then step the joint set-point of joints 1, 4
# and 7 by +0.2 rad (a true step: the reference jumps), hold, and step back.
# Read the rise time, overshoot and 2% settling time from the response.
name: joint_step
description: Hold home 1 s, step joints 1, 4, 7 by +0.2 rad, hold 4 s, step back, hold 4 s.
robot: panda
controller: joint_pid_controller
kind: joint
start: home
segments:
  - profile: hold
    duration: 1.0
  - profile: step
    offset: [0.2, 0.0, 0.0, 0.2, 0.0, 0.0, 0.2]
    duration: 4.0
  - profile: step
    target: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    duration: 4.0
