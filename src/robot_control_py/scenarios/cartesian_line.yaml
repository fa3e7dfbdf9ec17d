# Straight lines of the end effector (panda_hand_tcp) with orientation slerp,
# world frame. Tool pointing down: rpy = [pi, 0, yaw].
name: cartesian_line
description: Quintic line to the left, trapezoidal line to the right with a 0.5 rad yaw, back.
robot: panda
controller: task_space_controller
kind: task
start: home
segments:
  - profile: hold
    duration: 1.0
  - profile: line
    position: [0.45, 0.15, 0.40]
    rpy: [3.14159265, 0.0, 0.0]
    duration: 3.0
  - profile: line
    position: [0.45, -0.15, 0.40]
    rpy: [3.14159265, 0.0, 0.5]
    scaling: trapezoidal
    v_max: 0.15
    a_max: 0.5
    w_max: 0.5
    alpha_max: 2.0
  - profile: line
    position: [0.40, 0.0, 0.45]
    rpy: [3.14159265, 0.0, 0.0]
    duration: 3.0
  - profile: hold
    duration: 1.0
