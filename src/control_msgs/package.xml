<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>control_msgs</name>
  <version>5.8.0</version>
  <description>
    Part of control_msgs of ROS 2 Jazzy (ros-controls/control_msgs 5.8.0), rebuilt from the
    unchanged upstream definitions because the ROS wheels on PyPI do not include it: the
    FollowJointTrajectory action, JointTolerance, JointComponentTolerance,
    JointTrajectoryControllerState and QueryTrajectoryState. Same package, type names,
    fields and types, so these are wire-compatible with the Jazzy release.
  </description>
  <maintainer email="dev@example.com">robot control team</maintainer>

  <license>BSD-3-Clause</license>

  <url type="website">https://control.ros.org</url>
  <url type="repository">https://github.com/ros-controls/control_msgs</url>
  <author email="sglaser@willowgarage.com">Stuart Glaser</author>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
