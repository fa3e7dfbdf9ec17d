cmake_minimum_required(VERSION 3.16)
project(control_msgs)

# control_msgs of ROS 2 Jazzy (ros-controls/control_msgs 5.8.0), rebuilt here because the
# ROS wheels on PyPI do not ship it. The interface files are the upstream ones, unchanged.

find_package(action_msgs REQUIRED)
find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

# Only FollowJointTrajectory, what it uses and the other two interfaces of
# ros2_controllers' joint_trajectory_controller: the whole package (36 interfaces) takes
# about four times as long to build (see README.md).
set(msg_files
  msg/JointComponentTolerance.msg
  msg/JointTolerance.msg
  msg/JointTrajectoryControllerState.msg
)

set(action_files
  action/FollowJointTrajectory.action
)

set(srv_files
  srv/QueryTrajectoryState.srv
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${action_files}
  ${msg_files}
  ${srv_files}
  DEPENDENCIES
    action_msgs
    builtin_interfaces
    std_msgs
    trajectory_msgs
)

# The ROS wheels from PyPI export *__rosidl_generator_py targets whose include
# directories point at the wheel build machine (/opt/python/...). Replace them
# with this machine's Python and NumPy headers.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target ${_imported})
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs)
    set(_fixed "")
    set(_changed FALSE)
    foreach(_dir ${_dirs})
      if(_dir MATCHES "^/opt/python/")
        set(_changed TRUE)
      else()
        list(APPEND _fixed "${_dir}")
      endif()
    endforeach()
    if(_changed)
      list(APPEND _fixed ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
    endif()
  endif()
endforeach()

install(FILES README.md DESTINATION share/${PROJECT_NAME})

ament_export_dependencies(rosidl_default_runtime)
ament_package()
