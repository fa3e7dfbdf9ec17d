# Chalkboard task (Modern Robotics 11.6): draw a line on a table at z = 0.30 m
# while pressing down with 10 N. Natural constraints: no motion along the table
# normal z; artificial constraints: force fz, motion in x, y and the rotations.
# The wrench is what the end effector applies to the table, so pressing down is
# fz = -10 N. The approach ends 5 mm above the table (the contact sphere's bottom
# at 0.305 m); run it with the contact transitions of robot_control_py.laws.contact,
# which touch down at a bounded speed, ramp the force in and out, and hand z back
# to motion control at the measured position (the z set-point of the force-
# controlled segments, 0.30 m, is the TCP 1 cm inside the table: unused along z).
name: chalkboard
description: Approach, press with 10 N, draw 0.22 m on the table, release, lift.
robot: panda
controller: hybrid_force_controller
kind: task
start: home
environment:
  surface: table
  surface_offset: 0.30
  surface_friction: 0.3             # chalk on a board: 0.3-0.5
segments:
  - profile: line                 # approach, motion on every axis
    position: [0.40, -0.10, 0.315]
    rpy: [3.14159265, 0.0, 0.0]
    duration: 3.0
  - profile: line                 # z to force control, ramp the force in
    position: [0.40, -0.10, 0.30]
    duration: 2.0
    wrench: [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]
    wrench_ramp: 1.5
    motion_axes: [true, true, false, true, true, true]
  - profile: line                 # draw, pressing with 10 N
    position: [0.50, 0.10, 0.30]
    duration: 4.0
    wrench: [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]
    motion_axes: [true, true, false, true, true, true]
  - profile: hold                 # release the force, still force-controlled in z
    duration: 1.5
    wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    wrench_ramp: 1.0
    motion_axes: [true, true, false, true, true, true]
  - profile: line                 # lift, motion on every axis
    offset: [0.0, 0.0, 0.10]
    duration: 2.0
