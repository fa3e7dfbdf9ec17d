# Joint-space spline through four via points and back home (Modern Robotics 9.3):
# cubic pieces, via-point velocities by Craig's heuristic, rest at both ends.
name: joint_via_points
description: Cubic spline through four via points in 10 s, then hold.
robot: panda
controller: computed_torque_controller
kind: joint
start: home
segments:
  - profile: hold
    duration: 0.5
  - profile: via_points
    method: cubic
    points:
      - {time: 2.5, positions: [0.5, -0.5, 0.3, -2.0, 0.3, 1.8, 1.0]}
      - {time: 5.0, positions: [0.0, -0.3, 0.0, -1.8, 0.0, 1.6, 0.785]}
      - {time: 7.5, positions: [-0.5, -0.5, -0.3, -2.0, -0.3, 1.8, 0.5]}
      - {time: 10.0, positions: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
  - profile: hold
    duration: 1.0
