<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.4</version>
  <description>
    tf2_msgs of ROS 2 Jazzy (ros2/geometry2 0.36.4): TFMessage, TF2Error, FrameGraph and
    LookupTransform, rebuilt from the unchanged upstream definitions because the ROS wheels
    on PyPI do not include it. Same package, type names, fields and types, so it is
    wire-compatible with the Jazzy release.
  </description>

  <maintainer email="dev@example.com">robot control team</maintainer>

  <license>BSD</license>
  <url type="website">http://www.ros.org/wiki/tf2_msgs</url>
  <url type="repository">https://github.com/ros2/geometry2</url>

  <author>Eitan Marder-Eppstein</author>
  <author email="tfoote@osrfoundation.org">Tully Foote</author>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
