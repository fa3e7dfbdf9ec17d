# Impedance test: hold the home pose while the sim pushes the end effector
# (environment.push, applied with /sim/apply_wrench); watch the displacement
# and the return to the set-point.
name: impedance_push
description: Hold the home pose for 10 s; the sim pushes the end effector with 20 N along y at 3 s.
robot: panda
controller: impedance_controller
kind: task
start: home
environment:
  surface: none
  push: {time: 3.0, duration: 0.2, wrench: [0.0, 20.0, 0.0, 0.0, 0.0, 0.0]}
segments:
  - profile: hold
    duration: 10.0
