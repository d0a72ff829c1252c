"""pymoveit2 5.0.0 drives the planner node as move_group over DDS, with the mock controller executing.

pymoveit2 runs unchanged but for its two action clients, which node/pick_place.py's moveit2_class builds with
node/client.py's action_client: rclpy 7.1.6's ActionClient can drop a goal or result response (ros2/rclpy#1123,
test_action_responses.py), which made these tests fail now and then for a reason that is not the node's.

The loop a MoveIt user runs: joint and pose goals planned and executed (the robot arrives: /joint_states of the
mock controller), plan() then execute(), a collision box across the path avoided, compute_ik/compute_fk, cancel
during execution, an unreachable pose refused with MoveIt's code.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pinocchio as pin
import pytest

from node_harness import (EASY_GOAL, EASY_START, GROUP, JOINTS, TOOL, arrived, go_home, moveit_cell_fixture,
                          wait_for)

pymoveit2 = pytest.importorskip("pymoveit2")
from aastar_ros.node.pick_place import moveit2_class  # noqa: E402 - after the skip: it needs pymoveit2

#: The planner as move_group (roadmap off), the mock controller at EASY_START, and a pymoveit2 MoveIt2 on its own
#: node.
cell = moveit_cell_fixture("pymoveit2_user", {"roadmap.enabled": False})


def test_the_node_offers_the_robot_description_parameters_pymoveit2_reads(cell, ros):
    from rcl_interfaces.srv import GetParameters

    from aastar_ros.robot.srdf import parse_srdf

    planner, *_ = cell
    client = ros.client_node.create_client(GetParameters, "/move_group/get_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    answer = ros.call(client, GetParameters.Request(names=["robot_description", "robot_description_semantic"]))
    urdf, srdf = (v.string_value for v in answer.values)
    assert "<robot" in urdf and "joint_6" in urdf
    semantic = parse_srdf(srdf)
    assert GROUP in semantic.group_names
    assert {"home", "ready"} <= {s.name for s in semantic.states}


def test_move_to_a_joint_goal_through_the_mock_controller(cell):
    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    moveit2.move_to_configuration(list(EASY_GOAL))
    assert moveit2.wait_until_executed(timeout_sec=30.0)
    assert arrived(controller, EASY_GOAL), f"the robot stands at {controller.positions()}, not at the goal"


def test_plan_then_execute(cell):
    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    trajectory = moveit2.plan(joint_positions=list(EASY_GOAL))
    assert trajectory is not None and len(trajectory.points) >= 2
    assert np.allclose(trajectory.points[0].positions, EASY_START, atol=0.01)
    assert moveit2.execute(trajectory)
    assert moveit2.wait_until_executed(timeout_sec=30.0)
    assert arrived(controller, EASY_GOAL)


def test_move_to_a_pose_goal_reaches_the_pose(cell):
    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    target = planner.robot.frame_placement(np.array(EASY_GOAL), TOOL)
    quat = pin.Quaternion(target.rotation)
    moveit2.move_to_pose(position=tuple(float(v) for v in target.translation),
                         quat_xyzw=(quat.x, quat.y, quat.z, quat.w), tolerance_position=0.001,
                         tolerance_orientation=0.01)
    assert moveit2.wait_until_executed(timeout_sec=30.0)
    time.sleep(0.3)
    reached = planner.robot.frame_placement(controller.positions(), TOOL)
    assert np.linalg.norm(reached.translation - target.translation) < 0.001 + 0.002
    angle = np.linalg.norm(pin.log3(reached.rotation.T @ target.rotation))
    assert angle < 0.01 + 0.01


def test_compute_ik_and_fk_agree_with_the_robot_model(cell):
    planner, controller, moveit2, _ = cell
    q = np.array(EASY_GOAL)
    pose = moveit2.compute_fk(joint_state=list(q))
    pose = pose[0] if isinstance(pose, list) else pose
    expected = planner.robot.frame_placement(q, TOOL)
    p = pose.pose.position
    assert np.allclose([p.x, p.y, p.z], expected.translation, atol=1e-9)
    o = pose.pose.orientation
    solution = moveit2.compute_ik(position=(p.x, p.y, p.z), quat_xyzw=(o.x, o.y, o.z, o.w),
                                  start_joint_state=list(q + 0.05))
    assert solution is not None
    names = list(solution.name)
    sq = np.array([solution.position[names.index(j)] for j in JOINTS])
    reached = planner.robot.frame_placement(sq, TOOL)
    assert np.linalg.norm(reached.translation - expected.translation) < 2e-3


def test_a_collision_box_across_the_path_is_avoided(cell):
    from aastar_ros.robot.checker import CollisionChecker
    from aastar_ros.robot.trajectory import Trajectory, verify_trajectory  # noqa: F401 - the replay check below

    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    robot = planner.robot
    middle = robot.frame_placement((np.array(EASY_START) + np.array(EASY_GOAL)) / 2, TOOL).translation
    moveit2.add_collision_box(id="crate", size=(0.12, 0.12, 0.12), position=tuple(float(v) for v in middle),
                              quat_xyzw=(0.0, 0.0, 0.0, 1.0), frame_id="base_link")
    try:
        assert wait_for(lambda: "crate" in planner.world.scene.names, timeout=5.0)
        checker = CollisionChecker(robot, planner.world.scene, margin=0.0)
        line = np.linspace(EASY_START, EASY_GOAL, 200)
        assert not all(checker.is_state_valid(q) for q in line), "the box must block the straight line"
        trajectory = moveit2.plan(joint_positions=list(EASY_GOAL))
        assert trajectory is not None
        times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in trajectory.points])
        positions = np.array([list(p.positions) for p in trajectory.points])
        dense = np.vstack([np.linspace(a, b, 40) for a, b in zip(positions[:-1], positions[1:])])
        assert all(checker.is_state_valid(q) for q in dense), "a planned waypoint segment touches the box"
        assert times[-1] > 0
    finally:
        moveit2.remove_collision_object("crate")
        assert wait_for(lambda: "crate" not in planner.world.scene.names, timeout=5.0)


def test_cancel_during_execution_stops_the_robot(cell):
    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    far = np.array(EASY_START) + np.array([1.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    moveit2.move_to_configuration(list(far))
    assert wait_for(lambda: float(np.max(np.abs(controller.positions() - np.asarray(EASY_START)))) > 0.02,
                    timeout=10.0), "the robot never started moving"
    moveit2.cancel_execution()
    assert not moveit2.wait_until_executed(timeout_sec=10.0)
    time.sleep(0.5)
    stopped = controller.positions()
    time.sleep(0.5)
    assert np.allclose(controller.positions(), stopped, atol=1e-6), "the robot still moves after the cancel"
    assert float(np.max(np.abs(stopped - far))) > 0.05, "the motion ran to its end despite the cancel"


def test_an_unreachable_pose_is_refused_with_no_ik_solution(cell, ros):
    from geometry_msgs.msg import Quaternion
    from moveit_msgs.msg import Constraints, MoveItErrorCodes, OrientationConstraint, PositionConstraint
    from moveit_msgs.srv import GetMotionPlan
    from shape_msgs.msg import SolidPrimitive
    from geometry_msgs.msg import Pose

    planner, controller, moveit2, _ = cell
    assert moveit2.plan(position=(5.0, 0.0, 0.5), quat_xyzw=(0.0, 0.0, 0.0, 1.0)) is None

    client = ros.client_node.create_client(GetMotionPlan, "/plan_kinematic_path")
    assert client.wait_for_service(timeout_sec=10.0)
    request = GetMotionPlan.Request()
    mpr = request.motion_plan_request
    mpr.group_name = GROUP
    mpr.allowed_planning_time = 2.0
    position = PositionConstraint(link_name=TOOL)
    position.header.frame_id = "base_link"
    position.constraint_region.primitives.append(SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[0.001]))
    centre = Pose()
    centre.position.x, centre.position.z = 5.0, 0.5
    position.constraint_region.primitive_poses.append(centre)
    orientation = OrientationConstraint(link_name=TOOL, orientation=Quaternion(w=1.0), absolute_x_axis_tolerance=0.01,
                                        absolute_y_axis_tolerance=0.01, absolute_z_axis_tolerance=0.01)
    orientation.header.frame_id = "base_link"
    mpr.goal_constraints.append(Constraints(position_constraints=[position], orientation_constraints=[orientation]))
    answer = ros.call(client, request).motion_plan_response
    assert answer.error_code.val == MoveItErrorCodes.NO_IK_SOLUTION, answer.error_code.message
    assert "residual" in answer.error_code.message
    assert answer.error_code.source == "aastar_planner"


def test_move_action_plans_and_executes(cell):
    """pymoveit2's use_move_group_action=True path: one MoveGroup goal plans and executes."""
    from rclpy.callback_groups import ReentrantCallbackGroup

    planner, controller, moveit2, user = cell
    go_home(moveit2, controller)
    through_action = moveit2_class()(node=user, joint_names=list(JOINTS), base_link_name="base_link",
                                       end_effector_name=TOOL, group_name=GROUP, use_move_group_action=True,
                                       callback_group=ReentrantCallbackGroup())
    assert wait_for(lambda: through_action.joint_state is not None, timeout=10.0)
    through_action.move_to_configuration(list(EASY_GOAL))
    assert through_action.wait_until_executed(timeout_sec=30.0)
    assert arrived(controller, EASY_GOAL)


def test_a_move_action_scene_diff_holds_for_that_goal_only(cell, ros):
    """planning_options.planning_scene_diff: planned around, as move_group, and the world stays as it was."""
    from geometry_msgs.msg import Pose
    from moveit_msgs.action import MoveGroup
    from moveit_msgs.msg import CollisionObject, Constraints, JointConstraint, MoveItErrorCodes
    from aastar_ros.node.client import action_client
    from shape_msgs.msg import SolidPrimitive

    from aastar_ros.robot.checker import CollisionChecker
    from aastar_ros.robot.scene import Obstacle, Scene
    from node_harness import ActionCall

    planner, controller, moveit2, _ = cell
    robot = planner.robot
    middle = robot.frame_placement((np.array(EASY_START) + np.array(EASY_GOAL)) / 2, TOOL).translation
    goal = MoveGroup.Goal()
    goal.request.group_name = GROUP
    goal.request.allowed_planning_time = 5.0
    goal.request.start_state.joint_state.name = list(JOINTS)
    goal.request.start_state.joint_state.position = list(EASY_START)
    goal.request.goal_constraints.append(Constraints(joint_constraints=[
        JointConstraint(joint_name=j, position=float(v), tolerance_above=1e-3, tolerance_below=1e-3, weight=1.0)
        for j, v in zip(JOINTS, EASY_GOAL)]))
    goal.planning_options.plan_only = True
    goal.planning_options.planning_scene_diff.is_diff = True
    box = CollisionObject(id="diff_box", operation=CollisionObject.ADD)
    box.header.frame_id = "base_link"
    box.primitives.append(SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.12, 0.12, 0.12]))
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in middle)
    pose.orientation.w = 1.0
    box.primitive_poses.append(pose)
    goal.planning_options.planning_scene_diff.world.collision_objects.append(box)

    client = action_client(ros.client_node, MoveGroup, "/move_action")
    ros.keep(client)
    assert client.wait_for_server(timeout_sec=10.0)
    call = ActionCall(client, goal)
    status, result = call.result(timeout=30.0)
    assert result.error_code.val == MoveItErrorCodes.SUCCESS, result.error_code.message
    assert "diff_box" not in planner.world.scene.names, "the diff must not change the world"
    states = [f.state for _, f in call.feedback]
    assert "PLANNING" in states
    checker = CollisionChecker(robot, Scene(planner.world.scene.obstacles + (
        Obstacle("diff_box", "box", (0.12, 0.12, 0.12), tuple(float(v) for v in middle), (0.0, 0.0, 0.0)),)),
        margin=0.0)
    positions = np.array([list(p.positions) for p in result.planned_trajectory.joint_trajectory.points])
    dense = np.vstack([np.linspace(a, b, 40) for a, b in zip(positions[:-1], positions[1:])])
    assert all(checker.is_state_valid(q) for q in dense), "the planned trajectory touches the diff's box"
    assert not all(checker.is_state_valid(q) for q in np.linspace(EASY_START, EASY_GOAL, 200))


def test_display_planned_path_carries_every_plan(cell, ros):
    from moveit_msgs.msg import DisplayTrajectory

    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    seen = []
    sub = ros.client_node.create_subscription(DisplayTrajectory, "/display_planned_path", seen.append, 10)
    ros.keep(sub)
    assert wait_for(lambda: planner.count_subscribers("/display_planned_path") > 0, timeout=5.0)
    trajectory = moveit2.plan(joint_positions=list(EASY_GOAL))
    assert trajectory is not None
    assert wait_for(lambda: len(seen) > 0, timeout=5.0), "no DisplayTrajectory after the plan"
    shown = seen[-1]
    assert shown.model_id == planner.robot.name
    assert len(shown.trajectory) == 1
    assert np.allclose(shown.trajectory[0].joint_trajectory.points[-1].positions, EASY_GOAL, atol=1e-6)
    assert np.allclose(shown.trajectory_start.joint_state.position, EASY_START, atol=0.01)


def test_a_stop_event_stops_the_execution(cell, ros):
    """trajectory_execution_event "stop": the controller's goal is canceled, the execution answers PREEMPTED."""
    from moveit_msgs.action import ExecuteTrajectory
    from moveit_msgs.msg import MoveItErrorCodes, RobotTrajectory
    from aastar_ros.node.client import action_client
    from std_msgs.msg import String

    from node_harness import ActionCall

    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    far = np.array(EASY_START) + np.array([1.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    trajectory = moveit2.plan(joint_positions=list(far))
    assert trajectory is not None
    client = action_client(ros.client_node, ExecuteTrajectory, "/execute_trajectory")
    events = ros.client_node.create_publisher(String, "/trajectory_execution_event", 10)
    ros.keep(client)
    ros.keep(events)
    assert client.wait_for_server(timeout_sec=10.0)
    assert wait_for(lambda: events.get_subscription_count() > 0, timeout=5.0)
    call = ActionCall(client, ExecuteTrajectory.Goal(trajectory=RobotTrajectory(joint_trajectory=trajectory)))
    assert call.accepted
    assert wait_for(lambda: float(np.max(np.abs(controller.positions() - np.asarray(EASY_START)))) > 0.02,
                    timeout=10.0), "the robot never started moving"
    events.publish(String(data="stop"))
    status, result = call.result(timeout=15.0)
    assert result.error_code.val == MoveItErrorCodes.PREEMPTED, result.error_code.message
    stopped = controller.positions()
    time.sleep(0.3)
    assert np.allclose(controller.positions(), stopped, atol=1e-6)
    assert float(np.max(np.abs(stopped - far))) > 0.05
