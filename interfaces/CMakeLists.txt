cmake_minimum_required(VERSION 3.10)
project(aastar_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/PlanPath.srv"
  "srv/PlanToPose.srv"
  "srv/SetObstacles.srv"
  "action/PlanPath.action"
  "action/PlanToPose.action"
  DEPENDENCIES sensor_msgs trajectory_msgs shape_msgs geometry_msgs action_msgs
)

# The message packages from PyPI export an include directory of the machine
# that built the wheels, which does not exist here; CMake then fails the
# generate step. Drop include directories that do not exist from every
# imported target (generator expressions are kept as they are). With a
# regular ROS install every entry exists and this changes nothing.
get_directory_property(_aastar_imported_targets IMPORTED_TARGETS)
foreach(_target IN LISTS _aastar_imported_targets)
  get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _includes)
    continue()
  endif()
  set(_kept "")
  set(_dropped FALSE)
  foreach(_dir IN LISTS _includes)
    if(_dir MATCHES "\\$<" OR EXISTS "${_dir}")
      list(APPEND _kept "${_dir}")
    else()
      set(_dropped TRUE)
    endif()
  endforeach()
  if(_dropped)
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
