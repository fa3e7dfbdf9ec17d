# Draw a line on a plane tilted by 20 degrees about y (it rises towards +x), pressing with
# 8 N along its normal n = [-sin 20, 0, cos 20] (the plane n . x = 0.128 m passes through
# [0.45, 0, 0.30]). The force is along the normal, not along a coordinate axis: run the
# hybrid controller with the natural constraint from the surface normal (hybrid
# surface_normal = environment.surface_normal; motion_axes then only say which segments are
# in contact), with the contact transitions of robot_control_py.laws.contact. The tool is
# tilted with the plane; the set-points stay 5 mm off the contact (along the normal the
# force decides, not the set-point); the sphere's centre is 1 cm along n from the plane.
name: tilted_plane
description: Touch a 20-degree slope, draw a line on it with 8 N along its normal, lift.
robot: panda
controller: hybrid_force_controller
kind: task
start: home
environment:
  surface: plane
  surface_normal: [-0.34202014, 0.0, 0.93969262]
  surface_offset: 0.12799872        # n . x of the plane's points, m
  surface_friction: 0.3
segments:
  - profile: line                   # 5 mm above the slope at [0.45, 0, 0.30], tool along -n
    position: [0.44486970, 0.0, 0.31409539]
    rpy: [3.14159265, -0.34906585, 0.0]
    duration: 3.0
  - profile: hold                   # touch down and press with 8 N along -n
    duration: 2.0
    wrench: [2.73616115, 0.0, -7.51754097, 0.0, 0.0, 0.0]
    wrench_ramp: 1.0
    motion_axes: [true, true, false, true, true, true]
  - profile: line                   # draw 4 cm up the slope and 15 cm along y
    offset: [0.03758770, 0.15, 0.01368081]
    duration: 4.0
    wrench: [2.73616115, 0.0, -7.51754097, 0.0, 0.0, 0.0]
    motion_axes: [true, true, false, true, true, true]
  - profile: hold                   # release the force, still in contact
    duration: 1.0
    wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    wrench_ramp: 0.5
    motion_axes: [true, true, false, true, true, true]
  - profile: line                   # lift 5 cm along n: back to motion control
    offset: [-0.01710101, 0.0, 0.04698463]
    duration: 2.0
