cmake_minimum_required(VERSION 3.10)
project(aastar_interfaces)

# The helpers of the message packages of msgs/ (moveit_msgs is one of them): the same C-and-Python-only build.
include("${CMAKE_CURRENT_SOURCE_DIR}/../msgs/cmake/aastar_msgs.cmake")

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(moveit_msgs REQUIRED)
# The requests carry moveit_msgs/Constraints. C and Python code only with -DAASTAR_MSGS_PYTHON_ONLY=ON
# (scripts/setup_env.sh), or where the moveit_msgs found has no C++ code (the venv's build of msgs/): a C++
# build against it would fail. Against a full moveit_msgs (a ROS installation) the package builds in full.
option(AASTAR_MSGS_PYTHON_ONLY "Generate the C and Python code only (no C++ headers or typesupports)" OFF)
if(NOT AASTAR_MSGS_PYTHON_ONLY AND NOT TARGET moveit_msgs::moveit_msgs__rosidl_generator_cpp)
  message(STATUS "aastar_interfaces: the moveit_msgs found has no C++ code; generating the C and Python code only")
  set(AASTAR_MSGS_PYTHON_ONLY ON)
endif()
aastar_msgs_python_only()

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/PlanPath.srv"
  "srv/PlanToPose.srv"
  "srv/SetObstacles.srv"
  "srv/AttachObject.srv"
  "srv/DetachObject.srv"
  "srv/CartesianPath.srv"
  "action/PlanPath.action"
  "action/PlanToPose.action"
  DEPENDENCIES sensor_msgs trajectory_msgs shape_msgs geometry_msgs action_msgs moveit_msgs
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
