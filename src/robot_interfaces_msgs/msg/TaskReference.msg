# Task-space set-point of the end effector, in header.frame_id (default: world).
std_msgs/Header header
geometry_msgs/Pose pose
geometry_msgs/Twist twist       # m/s, rad/s
geometry_msgs/Accel accel       # m/s^2, rad/s^2
geometry_msgs/Wrench wrench     # desired wrench the end effector applies to the environment
# Per-axis selection x y z rx ry rz: true = motion controlled, false = force controlled.
bool[6] motion_axes
