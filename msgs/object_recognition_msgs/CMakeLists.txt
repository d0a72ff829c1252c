cmake_minimum_required(VERSION 3.10)
project(object_recognition_msgs)

include("${CMAKE_CURRENT_SOURCE_DIR}/../cmake/aastar_msgs.cmake")

# Where another installation already has object_recognition_msgs (a ROS install or an underlay), that package
# is the one to use: generate nothing. -DAASTAR_MSGS_FORCE_BUILD=ON builds ours regardless.
aastar_msgs_skip_if_provided_elsewhere()
if(AASTAR_MSGS_SKIPPED)
  return()
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
aastar_msgs_python_only()

set(interface_files
  "action/ObjectRecognition.action"
  "msg/ObjectInformation.msg"
  "msg/ObjectType.msg"
  "msg/RecognizedObject.msg"
  "msg/RecognizedObjectArray.msg"
  "msg/Table.msg"
  "msg/TableArray.msg"
  "srv/GetObjectInformation.srv"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${interface_files}
  DEPENDENCIES
    action_msgs
    std_msgs
    geometry_msgs
    sensor_msgs
    shape_msgs
)
aastar_msgs_drop_missing_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
