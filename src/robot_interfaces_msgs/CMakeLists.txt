cmake_minimum_required(VERSION 3.16)
project(robot_interfaces_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ControllerState.msg"
  "msg/JointCommand.msg"
  "msg/ReferenceStream.msg"
  "msg/SimStatus.msg"
  "msg/TaskReference.msg"
  "srv/ApplyWrench.srv"
  "srv/LoadScenario.srv"
  "srv/PoseGoal.srv"
  "srv/ResetSim.srv"
  "srv/SwitchController.srv"
  "srv/JointGoal.srv"
  DEPENDENCIES std_msgs geometry_msgs trajectory_msgs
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

ament_export_dependencies(rosidl_default_runtime)
ament_package()
