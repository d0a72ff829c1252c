cmake_minimum_required(VERSION 3.10)
project(control_msgs)

include("${CMAKE_CURRENT_SOURCE_DIR}/../cmake/aastar_msgs.cmake")

# Where another installation already has control_msgs (a ROS install or an underlay), that package
# is the one to use: generate nothing. -DAASTAR_MSGS_FORCE_BUILD=ON builds ours regardless.
aastar_msgs_skip_if_provided_elsewhere()
if(AASTAR_MSGS_SKIPPED)
  return()
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
aastar_msgs_python_only()

set(interface_files
  "action/ExecuteMotionPrimitiveSequence.action"
  "action/FollowJointTrajectory.action"
  "action/GripperCommand.action"
  "action/JointTrajectory.action"
  "action/ParallelGripperCommand.action"
  "action/PointHead.action"
  "action/SingleJointPosition.action"
  "msg/AdmittanceControllerState.msg"
  "msg/BatteryStateArray.msg"
  "msg/DynamicInterfaceGroupValues.msg"
  "msg/DynamicInterfaceValues.msg"
  "msg/DynamicJointState.msg"
  "msg/Float64Values.msg"
  "msg/GripperCommand.msg"
  "msg/InterfaceValue.msg"
  "msg/JointComponentTolerance.msg"
  "msg/JointControllerState.msg"
  "msg/JointJog.msg"
  "msg/JointTolerance.msg"
  "msg/JointTrajectoryControllerState.msg"
  "msg/Keys.msg"
  "msg/MecanumDriveControllerState.msg"
  "msg/MotionArgument.msg"
  "msg/MotionPrimitive.msg"
  "msg/MotionPrimitiveSequence.msg"
  "msg/MultiDOFCommand.msg"
  "msg/MultiDOFStateStamped.msg"
  "msg/PidState.msg"
  "msg/SingleDOFState.msg"
  "msg/SingleDOFStateStamped.msg"
  "msg/SpeedScalingFactor.msg"
  "msg/SteeringControllerStatus.msg"
  "msg/VDA5050SafetyState.msg"
  "srv/QueryCalibrationState.srv"
  "srv/QueryTrajectoryState.srv"
  "srv/SetOdometry.srv"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${interface_files}
  DEPENDENCIES
    action_msgs
    builtin_interfaces
    geometry_msgs
    sensor_msgs
    std_msgs
    trajectory_msgs
)
aastar_msgs_drop_missing_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
