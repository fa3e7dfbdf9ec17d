# Figure eight (Lissajous 1:2) in the vertical y-z plane in front of the robot:
# y = a sin(phi), z = b sin(2 phi), phase rate ramped with a quintic so that the
# figure starts and ends at rest at its centre.
name: figure_eight
description: Move to (0.45, 0, 0.45), draw two figure eights of 0.24 m x 0.12 m, hold.
robot: panda
controller: task_space_controller
kind: task
start: home
segments:
  - profile: line
    position: [0.45, 0.0, 0.45]
    rpy: [3.14159265, 0.0, 0.0]
    duration: 3.0
  - profile: hold
    duration: 0.5
  - profile: figure_eight
    a: 0.12
    b: 0.06
    period: 5.0
    cycles: 2
    ramp: 2.5
    plane: yz
  - profile: hold
    duration: 1.0
