"""Path constraints (moveit_msgs/Constraints) on the node's own ~/plan and ~/plan_to_pose, services and actions, over
DDS: every replayed state of a plan keeps an orientation constraint; a start or a goal outside the constraints is
refused with MoveIt's code; a malformed constraint is refused naming its field."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from moveit_msgs.msg import JointConstraint, OrientationConstraint

from aastar_interfaces.action import PlanPath as PlanPathAction
from aastar_interfaces.action import PlanToPose as PlanToPoseAction
from aastar_interfaces.srv import PlanPath, PlanToPose
from aastar_ros.node.client import action_client
from aastar_ros.node.conversions import trajectory_arrays
from aastar_ros.robot.constraints import PathConstraints, orientation_constraint
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.trajectory import Trajectory, replay
from node_harness import EASY_START, ActionCall, plan_request, pose_request

R = PlanPath.Response
TOOL = "load_point"
#: Tool tilt about x and y [rad] the constraint allows; about z anything.
TOLERANCES = (0.2, 0.2, math.pi)
#: A joint goal that keeps the tool's orientation within 0.2 rad of EASY_START's about x and y, whose straight
#: joint-space line leaves it (checked below).
CONSTRAINED_GOAL = (1.01, 0.57, 1.3, -1.14, 0.86, 1.07)
#: EASY_START with the wrist tilted out of the constraint.
TILTED = tuple(np.array(EASY_START) + np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0]))


@pytest.fixture(scope="module")
def robot():
    return RobotModel.manutec_r2()


@pytest.fixture(scope="module")
def planner(ros, tmp_path_factory):
    folder = tmp_path_factory.mktemp("path_constraints")
    node = ros.start_planner(namespace="pc", scene_file="free.yaml", timeout=10.0,
                             matrix_file=str(folder / "matrix.json"), **{"roadmap.enabled": False})
    return (node, ros.client(PlanPath, "/pc/aastar_planner/plan"),
            ros.client(PlanToPose, "/pc/aastar_planner/plan_to_pose"))


def _upright(robot, q=EASY_START, tolerances=TOLERANCES, parameterization=0):
    """An OrientationConstraint keeping the tool as at q, and its check by the robot layer."""
    rotation = robot.frame_placement(np.asarray(q), TOOL).rotation
    oc = OrientationConstraint(link_name=TOOL, parameterization=parameterization)
    oc.header.frame_id = "base_link"
    quat = pin.Quaternion(rotation)
    oc.orientation.x, oc.orientation.y, oc.orientation.z, oc.orientation.w = quat.x, quat.y, quat.z, quat.w
    oc.absolute_x_axis_tolerance, oc.absolute_y_axis_tolerance, oc.absolute_z_axis_tolerance = tolerances
    check = PathConstraints(robot, [orientation_constraint(robot, TOOL, rotation, tolerances, parameterization)])
    return oc, check


def _worst_tilt(check, trajectory_msg) -> float:
    """The largest tilt about x and y [rad] over the trajectory's dense replay (what a controller passes through)."""
    times, positions, velocities = trajectory_arrays(trajectory_msg)
    states = replay(Trajectory(times, positions, velocities), 0.002).positions
    return max(float(np.max(check.angles(q)[:2])) for q in states)


def test_inputs_of_this_module_are_what_they_claim(robot):
    _, check = _upright(robot)
    assert check.satisfied(np.array(EASY_START)) and check.satisfied(np.array(CONSTRAINED_GOAL))
    assert not check.satisfied(np.array(TILTED))
    line = np.linspace(EASY_START, CONSTRAINED_GOAL, 100)
    assert not all(check.satisfied(q) for q in line), "the straight line must violate the constraint"


@pytest.mark.parametrize("parameterization", [0, 1])
def test_a_plan_keeps_the_orientation_constraint_at_every_replayed_state(ros, planner, robot, parameterization):
    _, plan, _ = planner
    oc, check = _upright(robot, parameterization=parameterization)
    request = plan_request(goal=CONSTRAINED_GOAL, timeout=10.0)
    request.path_constraints.orientation_constraints = [oc]
    response = ros.call(plan, request, timeout=60.0)
    assert response.error_code == R.SUCCESS, response.message
    worst = _worst_tilt(check, response.trajectory)
    assert worst <= 0.2 + 1e-9, f"a replayed state tilts {worst:.4f} rad"
    _, positions, _ = trajectory_arrays(response.trajectory)
    np.testing.assert_allclose(positions[-1], CONSTRAINED_GOAL, atol=1e-6)


def test_without_constraints_the_plan_is_as_before(ros, planner, robot):
    """Empty path_constraints: the plan is free to tilt the tool (the same task leaves the constraint)."""
    _, plan, _ = planner
    _, check = _upright(robot)
    response = ros.call(plan, plan_request(goal=CONSTRAINED_GOAL, timeout=10.0), timeout=60.0)
    assert response.error_code == R.SUCCESS, response.message
    assert _worst_tilt(check, response.trajectory) > 0.2


def test_a_start_or_goal_outside_the_constraints_is_refused_with_moveits_code(ros, planner, robot):
    _, plan, _ = planner
    oc, _ = _upright(robot)
    request = plan_request(start=TILTED, goal=CONSTRAINED_GOAL)
    request.path_constraints.orientation_constraints = [oc]
    response = ros.call(plan, request)
    assert response.error_code == R.START_STATE_VIOLATES_PATH_CONSTRAINTS == -11, response.message
    assert "orientation constraint" in response.message
    request = plan_request(goal=CONSTRAINED_GOAL)
    request.path_constraints.joint_constraints = [JointConstraint(joint_name="joint_1", position=0.0,
                                                                  tolerance_above=0.1, tolerance_below=0.1)]
    response = ros.call(plan, request)
    assert response.error_code == R.GOAL_VIOLATES_PATH_CONSTRAINTS == -13, response.message
    assert "joint_1" in response.message


@pytest.mark.parametrize("fault, code, words", [
    ("nan_tolerance", R.INVALID_GOAL_CONSTRAINTS, "path_constraints.orientation_constraints[0]"),
    ("zero_tolerance", R.INVALID_GOAL_CONSTRAINTS, "absolute_x/y/z_axis_tolerance"),
    ("unknown_link", R.INVALID_LINK_NAME, "path_constraints.orientation_constraints[0].link_name"),
    ("unknown_joint", R.INVALID_GOAL_CONSTRAINTS, "path_constraints.joint_constraints[0] ('joint_9')"),
])
def test_a_malformed_constraint_is_refused_naming_its_field(ros, planner, robot, fault, code, words):
    _, plan, _ = planner
    oc, _ = _upright(robot)
    request = plan_request(goal=CONSTRAINED_GOAL)
    if fault == "nan_tolerance":
        oc.absolute_y_axis_tolerance = math.nan
    elif fault == "zero_tolerance":
        oc.absolute_z_axis_tolerance = 0.0
    elif fault == "unknown_link":
        oc.link_name = "no_such_link"
    if fault == "unknown_joint":
        request.path_constraints.joint_constraints = [JointConstraint(joint_name="joint_9", position=0.0,
                                                                      tolerance_above=0.1, tolerance_below=0.1)]
    else:
        request.path_constraints.orientation_constraints = [oc]
    response = ros.call(plan, request)
    assert response.error_code == code, response.message
    assert words in response.message, response.message


def test_plan_to_pose_keeps_the_constraint(ros, planner, robot):
    _, _, plan_to_pose = planner
    oc, check = _upright(robot)
    request = pose_request(robot, np.array(CONSTRAINED_GOAL), frame=TOOL, timeout=10.0)
    request.path_constraints.orientation_constraints = [oc]
    response = ros.call(plan_to_pose, request, timeout=60.0)
    assert response.error_code == PlanToPose.Response.SUCCESS, response.message
    worst = _worst_tilt(check, response.trajectory)
    assert worst <= 0.2 + 1e-9, f"a replayed state tilts {worst:.4f} rad"
    assert response.position_error <= 1e-3
    # The start outside it: refused as on ~/plan.
    request = pose_request(robot, np.array(CONSTRAINED_GOAL), frame=TOOL, start=TILTED)
    request.path_constraints.orientation_constraints = [oc]
    response = ros.call(plan_to_pose, request)
    assert response.error_code == PlanToPose.Response.START_STATE_VIOLATES_PATH_CONSTRAINTS, response.message


def test_the_actions_take_the_constraints(ros, planner, robot):
    oc, check = _upright(robot)
    path_action = action_client(ros.client_node, PlanPathAction, "/pc/aastar_planner/plan_path")
    pose_action = action_client(ros.client_node, PlanToPoseAction, "/pc/aastar_planner/plan_to_pose")
    for client in (path_action, pose_action):
        assert client.wait_for_server(timeout_sec=10.0)
        ros.keep(client)
    goal = PlanPathAction.Goal(**{name: getattr(plan_request(goal=CONSTRAINED_GOAL, timeout=10.0), name)
                                  for name in ("start", "goal", "learn", "timeout")})
    goal.path_constraints.orientation_constraints = [oc]
    _, result = ActionCall(path_action, goal).result()
    assert result.error_code == R.SUCCESS, result.message
    assert _worst_tilt(check, result.trajectory) <= 0.2 + 1e-9
    request = pose_request(robot, np.array(CONSTRAINED_GOAL), frame=TOOL, start=TILTED)
    goal = PlanToPoseAction.Goal(start=request.start, pose=request.pose, timeout=request.timeout)
    goal.path_constraints.orientation_constraints = [oc]
    _, result = ActionCall(pose_action, goal).result()
    assert result.error_code == R.START_STATE_VIOLATES_PATH_CONSTRAINTS, result.message
