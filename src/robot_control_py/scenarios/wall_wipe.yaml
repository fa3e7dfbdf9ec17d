# Wipe a wall: touch a vertical wall at x = 0.615 m, wipe a figure eight on it while pressing
# with 8 N, then release and back away. The wall's normal is -x, so the end effector pushes
# along +x (wrench fx = +8 N: the force it applies to the wall), with x force-controlled and
# y, z and the orientation moved (Modern Robotics 11.6: the natural constraint of the wall
# is x = const). Run it with the contact transitions of robot_control_py.laws.contact
# (guarded approach from 5 mm, force ramps, hand-back at the measured position).
name: wall_wipe
description: Approach a wall, wipe a figure eight on it with 8 N, release, back away.
robot: panda
controller: hybrid_force_controller
kind: task
start: home
environment:
  surface: wall
  surface_offset: 0.615             # the wall's plane x = 0.615 m
  surface_friction: 0.3             # a painted wall
segments:
  - profile: line                   # to 5 mm off the wall, the tool pointing at it 45
    position: [0.60, 0.0, 0.40]     # degrees down (straight at it is past joint 6's range)
    rpy: [3.14159265, -0.78539816, 0.0]
    duration: 3.0
  - profile: hold                   # touch down and press with 8 N
    duration: 2.0
    wrench: [8.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    wrench_ramp: 1.0
    motion_axes: [false, true, true, true, true, true]
  - profile: figure_eight           # wipe in the wall's plane (y, z), still pressing
    a: 0.08
    b: 0.05
    period: 6.0
    plane: yz
    wrench: [8.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    motion_axes: [false, true, true, true, true, true]
  - profile: hold                   # release the force, x still force-controlled
    duration: 1.0
    wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    wrench_ramp: 0.5
    motion_axes: [false, true, true, true, true, true]
  - profile: line                   # back away 5 cm: x back to motion control
    offset: [-0.05, 0.0, 0.0]
    duration: 2.0
