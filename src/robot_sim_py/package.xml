<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>robot_sim_py</name>
  <version>0.1.0</version>
  <description>MuJoCo simulated-hardware node: joint states, force-torque sensor, effort and velocity commands, watchdog, lockstep, robot description and TF, diagnostics.</description>
  <maintainer email="dev@example.com">robot control team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>robot_interfaces_msgs</exec_depend>
  <exec_depend>robot_control_py</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>mujoco</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
