cmake_minimum_required(VERSION 3.10)
project(moveit_msgs)

include("${CMAKE_CURRENT_SOURCE_DIR}/../cmake/aastar_msgs.cmake")

# Where another installation already has moveit_msgs (a ROS install or an underlay), that package
# is the one to use: generate nothing. -DAASTAR_MSGS_FORCE_BUILD=ON builds ours regardless.
aastar_msgs_skip_if_provided_elsewhere()
if(AASTAR_MSGS_SKIPPED)
  return()
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
find_package(object_recognition_msgs REQUIRED)
find_package(octomap_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
aastar_msgs_python_only()

set(interface_files
  "action/ExecuteTrajectory.action"
  "action/GlobalPlanner.action"
  "action/HybridPlanner.action"
  "action/LocalPlanner.action"
  "action/MoveGroup.action"
  "action/MoveGroupSequence.action"
  "action/Pickup.action"
  "action/Place.action"
  "msg/AllowedCollisionEntry.msg"
  "msg/AllowedCollisionMatrix.msg"
  "msg/AttachedCollisionObject.msg"
  "msg/BoundingVolume.msg"
  "msg/CartesianPoint.msg"
  "msg/CartesianTrajectory.msg"
  "msg/CartesianTrajectoryPoint.msg"
  "msg/CollisionObject.msg"
  "msg/ConstraintEvalResult.msg"
  "msg/Constraints.msg"
  "msg/ContactInformation.msg"
  "msg/CostSource.msg"
  "msg/DisplayRobotState.msg"
  "msg/DisplayTrajectory.msg"
  "msg/GenericTrajectory.msg"
  "msg/Grasp.msg"
  "msg/GripperTranslation.msg"
  "msg/JointConstraint.msg"
  "msg/JointLimits.msg"
  "msg/KinematicSolverInfo.msg"
  "msg/LinkPadding.msg"
  "msg/LinkScale.msg"
  "msg/MotionPlanDetailedResponse.msg"
  "msg/MotionPlanRequest.msg"
  "msg/MotionPlanResponse.msg"
  "msg/MotionSequenceItem.msg"
  "msg/MotionSequenceRequest.msg"
  "msg/MotionSequenceResponse.msg"
  "msg/MoveItErrorCodes.msg"
  "msg/ObjectColor.msg"
  "msg/OrientationConstraint.msg"
  "msg/OrientedBoundingBox.msg"
  "msg/PipelineState.msg"
  "msg/PlaceLocation.msg"
  "msg/PlannerInterfaceDescription.msg"
  "msg/PlannerParams.msg"
  "msg/PlanningOptions.msg"
  "msg/PlanningScene.msg"
  "msg/PlanningSceneComponents.msg"
  "msg/PlanningSceneWorld.msg"
  "msg/PositionConstraint.msg"
  "msg/PositionIKRequest.msg"
  "msg/RobotState.msg"
  "msg/RobotTrajectory.msg"
  "msg/ServoStatus.msg"
  "msg/TrajectoryConstraints.msg"
  "msg/VisibilityConstraint.msg"
  "msg/WorkspaceParameters.msg"
  "srv/ApplyPlanningScene.srv"
  "srv/CheckIfRobotStateExistsInWarehouse.srv"
  "srv/DeleteRobotStateFromWarehouse.srv"
  "srv/GetCartesianPath.srv"
  "srv/GetGroupUrdf.srv"
  "srv/GetMotionPlan.srv"
  "srv/GetMotionSequence.srv"
  "srv/GetPlannerParams.srv"
  "srv/GetPlanningScene.srv"
  "srv/GetPositionFK.srv"
  "srv/GetPositionIK.srv"
  "srv/GetRobotStateFromWarehouse.srv"
  "srv/GetStateValidity.srv"
  "srv/GraspPlanning.srv"
  "srv/ListRobotStatesInWarehouse.srv"
  "srv/LoadGeometryFromFile.srv"
  "srv/LoadMap.srv"
  "srv/QueryPlannerInterfaces.srv"
  "srv/RenameRobotStateInWarehouse.srv"
  "srv/SaveGeometryToFile.srv"
  "srv/SaveMap.srv"
  "srv/SaveRobotStateToWarehouse.srv"
  "srv/ServoCommandType.srv"
  "srv/SetPlannerParams.srv"
  "srv/UpdatePointcloudOctomap.srv"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${interface_files}
  DEPENDENCIES
    action_msgs
    builtin_interfaces
    std_msgs
    geometry_msgs
    sensor_msgs
    shape_msgs
    object_recognition_msgs
    octomap_msgs
    trajectory_msgs
)
aastar_msgs_drop_missing_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
