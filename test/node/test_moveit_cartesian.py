"""Straight tool moves and path constraints over DDS: pymoveit2 5.0.0 (its action clients race-free, as in
test_moveit_pymoveit2.py) and raw moveit_msgs clients
against the planner node as move_group (compute_cartesian_path, path_constraints of plan_kinematic_path), the mock
controller executing."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from node_harness import EASY_START, GROUP, JOINTS, TOOL, go_home, moveit_cell_fixture, wait_for

pymoveit2 = pytest.importorskip("pymoveit2")

#: The straight move's bound on the tool's distance from the line (pipeline/cartesian.py: step deviation 1 mm,
#: blends 0.5 mm, IK tolerance 0.1 mm).
DEVIATION_BOUND = 0.0016


#: The planner as move_group (roadmap on), the mock controller at EASY_START, and a pymoveit2 MoveIt2 on its own
#: node.
cell = moveit_cell_fixture("pymoveit2_cartesian_user")


def _dense(trajectory_msg):
    """Return the states a controller passes through (the replay of the trajectory's cubic interpolation)."""
    from aastar_ros.node.conversions import trajectory_arrays
    from aastar_ros.robot.trajectory import Trajectory, replay

    times, positions, velocities = trajectory_arrays(trajectory_msg)
    return replay(Trajectory(times, positions, velocities), 0.002).positions


def _distance_to_segment(points, a, b):
    d = b - a
    t = np.clip((points - a) @ d / float(d @ d), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


def _quat(rotation):
    q = pin.Quaternion(rotation)
    return (q.x, q.y, q.z, q.w)


def _cartesian_client(ros):
    from moveit_msgs.srv import GetCartesianPath

    client = ros.client_node.create_client(GetCartesianPath, "/compute_cartesian_path")
    assert client.wait_for_service(timeout_sec=10.0)
    return client


def _cartesian_request(robot, start, offset, max_step=0.005):
    from geometry_msgs.msg import Pose
    from moveit_msgs.srv import GetCartesianPath

    from aastar_ros.node.conversions import joint_state

    here = robot.frame_placement(np.asarray(start), TOOL)
    request = GetCartesianPath.Request()
    request.header.frame_id = "base_link"
    request.group_name = GROUP
    request.link_name = TOOL
    request.start_state.joint_state = joint_state(JOINTS, start)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in here.translation + np.asarray(offset))
    x, y, z, w = _quat(here.rotation)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = x, y, z, w
    request.waypoints = [pose]
    request.max_step = max_step
    request.avoid_collisions = True
    return request


def test_pymoveit2_moves_the_tool_straight_and_it_stays_on_the_line(cell):
    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    robot = planner.robot
    here = robot.frame_placement(np.array(EASY_START), TOOL)
    target = here.translation + np.array([0.0, 0.3, 0.0])
    trajectory = moveit2.plan(position=tuple(float(v) for v in target), quat_xyzw=_quat(here.rotation),
                              cartesian=True, cartesian_max_step=0.005, cartesian_fraction_threshold=0.99)
    assert trajectory is not None, "pymoveit2 got no Cartesian plan"
    states = _dense(trajectory)
    tool = np.array([robot.frame_placement(q, TOOL).translation for q in states])
    deviation = float(np.max(_distance_to_segment(tool, here.translation, target)))
    assert deviation <= DEVIATION_BOUND, f"the tool leaves the line by {deviation * 1e3:.3f} mm"
    assert np.linalg.norm(tool[-1] - target) < 1e-4
    assert moveit2.execute(trajectory)
    assert moveit2.wait_until_executed(timeout_sec=30.0)
    assert wait_for(lambda: np.linalg.norm(robot.frame_placement(controller.positions(), TOOL).translation - target)
                    < 2e-3, timeout=10.0)


def test_compute_cartesian_path_answers_its_fraction_and_stops_before_an_obstacle(cell, ros):
    from moveit_msgs.msg import MoveItErrorCodes

    from aastar_ros.robot.scene import Obstacle

    planner, controller, moveit2, _ = cell
    robot = planner.robot
    client = _cartesian_client(ros)
    response = ros.call(client, _cartesian_request(robot, EASY_START, [0.0, 0.3, 0.0]))
    assert response.error_code.val == MoveItErrorCodes.SUCCESS, response.error_code.message
    assert response.fraction == 1.0
    here = robot.frame_placement(np.array(EASY_START), TOOL).translation
    # A wall across the line 0.15 m along it: the path stops before the tool's margin reaches it.
    wall = Obstacle("wall", "box", (0.4, 0.02, 0.4), tuple(float(v) for v in here + [0.0, 0.15 + 0.01, 0.0]),
                    (0.0, 0.0, 0.0))
    planner.world_model.update(lambda scene: type(scene)(obstacles=scene.obstacles + (wall,)))
    try:
        response = ros.call(client, _cartesian_request(robot, EASY_START, [0.0, 0.3, 0.0]))
        assert response.error_code.val == MoveItErrorCodes.SUCCESS, response.error_code.message
        assert 0.0 < response.fraction < 0.5, response.fraction
        last = response.solution.joint_trajectory.points[-1].positions
        reached = robot.frame_placement(np.array(last), TOOL).translation
        assert reached[1] - here[1] == pytest.approx(response.fraction * 0.3, abs=1e-4)
    finally:
        planner.world_model.update(lambda scene: type(scene)(
            obstacles=tuple(o for o in scene.obstacles if o.name != "wall")))


@pytest.mark.parametrize("fault, code, words", [
    ("empty", "FAILURE", "waypoints is empty"),
    ("step", "FAILURE", "max_step"),
    ("link", "INVALID_LINK_NAME", "no_such_link"),
    ("nan", "INVALID_GOAL_CONSTRAINTS", "tolerance"),
    ("zero", "INVALID_GOAL_CONSTRAINTS", "tolerance"),
    ("position", "INVALID_GOAL_CONSTRAINTS", "position constraints on the path"),
])
def test_bad_cartesian_requests_are_refused_naming_the_fault(cell, ros, fault, code, words):
    from moveit_msgs.msg import MoveItErrorCodes, OrientationConstraint, PositionConstraint

    planner, *_ = cell
    request = _cartesian_request(planner.robot, EASY_START, [0.0, 0.1, 0.0])
    if fault == "empty":
        request.waypoints = []
    elif fault == "step":
        request.max_step = 0.0
    elif fault == "link":
        request.link_name = "no_such_link"
    elif fault in ("nan", "zero"):
        oc = OrientationConstraint(link_name=TOOL)
        oc.orientation.w = 1.0
        oc.absolute_x_axis_tolerance = math.nan if fault == "nan" else 0.0
        oc.absolute_y_axis_tolerance = oc.absolute_z_axis_tolerance = 0.1
        request.path_constraints.orientation_constraints = [oc]
    else:
        request.path_constraints.position_constraints = [PositionConstraint(link_name=TOOL)]
    response = ros.call(_cartesian_client(ros), request)
    assert response.error_code.val == getattr(MoveItErrorCodes, code), response.error_code.message
    assert words in response.error_code.message
    assert response.fraction == 0.0


def _upright(robot, q, tolerances=(0.2, 0.2, math.pi)):
    from moveit_msgs.msg import OrientationConstraint

    rotation = robot.frame_placement(np.asarray(q), TOOL).rotation
    oc = OrientationConstraint(link_name=TOOL)
    oc.header.frame_id = "base_link"
    x, y, z, w = _quat(rotation)
    oc.orientation.x, oc.orientation.y, oc.orientation.z, oc.orientation.w = x, y, z, w
    oc.absolute_x_axis_tolerance, oc.absolute_y_axis_tolerance, oc.absolute_z_axis_tolerance = tolerances
    return oc, rotation


#: A joint goal that keeps the tool's orientation within 0.2 rad of EASY_START's about x and y, whose straight
#: joint-space line leaves it (checked in the test).
CONSTRAINED_GOAL = (1.01, 0.57, 1.3, -1.14, 0.86, 1.07)


@pytest.mark.parametrize("parameterization", [0, 1])
def test_a_plan_with_an_orientation_path_constraint_keeps_it_at_every_replayed_state(cell, parameterization):
    from aastar_ros.robot.constraints import PathConstraints, orientation_constraint

    planner, controller, moveit2, _ = cell
    go_home(moveit2, controller)
    robot = planner.robot
    oc, rotation = _upright(robot, EASY_START)
    tolerances = (0.2, 0.2, math.pi)
    check = PathConstraints(robot, [orientation_constraint(robot, TOOL, rotation, tolerances, parameterization)])
    goal = np.array(CONSTRAINED_GOAL)
    assert check.satisfied(goal) and check.satisfied(np.array(EASY_START))
    line = np.linspace(EASY_START, goal, 100)
    assert not all(check.satisfied(q) for q in line), "the straight line must violate the constraint"
    moveit2.set_path_orientation_constraint(quat_xyzw=_quat(rotation), frame_id="base_link", target_link=TOOL,
                                            tolerance=tolerances, parameterization=parameterization)
    try:
        trajectory = moveit2.plan(joint_positions=list(goal))
    finally:
        moveit2.clear_path_constraints()
    assert trajectory is not None, "no constrained plan"
    states = _dense(trajectory)
    worst = max(float(np.max(check.angles(q)[:2])) for q in states)
    assert worst <= 0.2 + 1e-9, f"a replayed state tilts {worst:.4f} rad"
    assert np.allclose(states[-1], goal, atol=1e-6)


def test_a_start_that_violates_the_path_constraint_is_refused_with_moveits_code(cell, ros):
    from moveit_msgs.msg import Constraints, JointConstraint, MoveItErrorCodes
    from moveit_msgs.srv import GetMotionPlan

    from aastar_ros.node.conversions import joint_state

    planner, *_ = cell
    client = ros.client_node.create_client(GetMotionPlan, "/plan_kinematic_path")
    assert client.wait_for_service(timeout_sec=10.0)
    tilted = np.array(EASY_START) + np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])
    oc, _ = _upright(planner.robot, EASY_START)
    request = GetMotionPlan.Request()
    mpr = request.motion_plan_request
    mpr.group_name = GROUP
    mpr.allowed_planning_time = 2.0
    mpr.start_state.joint_state = joint_state(JOINTS, tilted)
    goal = Constraints(joint_constraints=[JointConstraint(joint_name=n, position=float(v), tolerance_above=0.01,
                                                          tolerance_below=0.01, weight=1.0)
                                          for n, v in zip(JOINTS, EASY_START)])
    mpr.goal_constraints = [goal]
    mpr.path_constraints.orientation_constraints = [oc]
    answer = ros.call(client, request).motion_plan_response
    assert answer.error_code.val == MoveItErrorCodes.START_STATE_VIOLATES_PATH_CONSTRAINTS, answer.error_code.message
    assert "orientation constraint" in answer.error_code.message
    # The goal outside a joint constraint of the path: GOAL_VIOLATES_PATH_CONSTRAINTS.
    mpr.start_state.joint_state = joint_state(JOINTS, EASY_START)
    mpr.path_constraints.orientation_constraints = []
    mpr.path_constraints.joint_constraints = [JointConstraint(joint_name="joint_1", position=0.0,
                                                              tolerance_above=0.1, tolerance_below=0.1)]
    goal.joint_constraints[0].position = 0.5
    answer = ros.call(client, request).motion_plan_response
    assert answer.error_code.val == MoveItErrorCodes.GOAL_VIOLATES_PATH_CONSTRAINTS, answer.error_code.message
    assert "joint_1" in answer.error_code.message
