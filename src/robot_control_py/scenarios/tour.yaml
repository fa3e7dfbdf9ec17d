# A long joint-space motion (C2 spline through via points, 50 s) for switching
# live through the five controllers, 10 s each, in the order listed.
name: tour
description: 50 s spline through eight via points and back home, for a live controller tour.
robot: panda
controller: [joint_pid_controller, computed_torque_controller, task_space_controller,
             hybrid_force_controller, impedance_controller]
kind: joint
start: home
segments:
  - profile: hold
    duration: 1.0
  - profile: via_points
    method: spline
    points:
      - {time: 5.0, positions: [0.4, -0.6, 0.0, -2.2, 0.0, 1.6, 0.785]}
      - {time: 10.0, positions: [0.6, -0.3, 0.3, -1.9, 0.2, 1.7, 1.0]}
      - {time: 15.0, positions: [0.2, -0.1, 0.0, -1.7, 0.0, 1.6, 0.785]}
      - {time: 20.0, positions: [-0.3, -0.4, -0.2, -2.1, -0.2, 1.8, 0.5]}
      - {time: 25.0, positions: [-0.6, -0.6, 0.0, -2.4, 0.0, 1.9, 0.785]}
      - {time: 30.0, positions: [-0.2, -0.9, 0.2, -2.6, 0.3, 1.7, 1.2]}
      - {time: 35.0, positions: [0.3, -0.7, 0.0, -2.3, 0.0, 1.5, 0.785]}
      - {time: 42.0, positions: [0.1, -0.5, 0.0, -2.0, 0.0, 1.5, 0.785]}
      - {time: 49.0, positions: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
  - profile: hold
    duration: 1.0
