"""~/cartesian_path (aastar_interfaces/srv/CartesianPath) over DDS: a straight move followed whole with the tool on
the line, a path constraint kept, the fault of bad requests named."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import Pose

from aastar_interfaces.srv import CartesianPath
from aastar_ros.node.conversions import joint_state, trajectory_arrays
from aastar_ros.robot.constraints import PathConstraints, orientation_constraint
from aastar_ros.robot.trajectory import Trajectory, replay
from node_harness import EASY_START, JOINTS, TOOL, planner_fixture, robot_fixture

R = CartesianPath.Response

planner = planner_fixture("straight", CartesianPath, "cartesian_path")
robot = robot_fixture()


def _request(robot, offset, max_step=0.005):
    here = robot.frame_placement(np.array(EASY_START), TOOL)
    request = CartesianPath.Request()
    request.start = joint_state(JOINTS, EASY_START)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in here.translation + np.asarray(offset))
    q = pin.Quaternion(here.rotation)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q.x, q.y, q.z, q.w
    request.waypoints = [pose]
    request.max_step = max_step
    return request, here


def test_a_straight_move_is_followed_whole_with_the_tool_on_the_line(ros, planner, robot):
    _, client = planner
    request, here = _request(robot, [0.0, 0.0, -0.3])
    response = ros.call(client, request)
    assert response.error_code == R.SUCCESS, response.message
    assert response.fraction == 1.0 and response.steps == 60
    assert 0 < response.tool_deviation <= response.deviation_bound
    times, positions, velocities = trajectory_arrays(response.trajectory)
    np.testing.assert_allclose(positions[0], EASY_START)
    dense = replay(Trajectory(times, positions, velocities), 0.002).positions
    tool = np.array([robot.frame_placement(q, TOOL).translation for q in dense])
    a, b = here.translation, here.translation + [0.0, 0.0, -0.3]
    t = np.clip((tool - a) @ (b - a) / float((b - a) @ (b - a)), 0.0, 1.0)
    assert float(np.max(np.linalg.norm(tool - (a + t[:, None] * (b - a)), axis=1))) <= response.deviation_bound


def test_an_orientation_constraint_on_the_move_is_kept_or_the_move_stops(ros, planner, robot):
    _, client = planner
    request, here = _request(robot, [0.0, 0.2, 0.0])
    # The orientation the move keeps anyway: the whole line.
    q = pin.Quaternion(here.rotation)
    request.orientation.x, request.orientation.y, request.orientation.z, request.orientation.w = q.x, q.y, q.z, q.w
    request.orientation_tolerance = [0.05, 0.05, 0.05]
    response = ros.call(client, request)
    assert response.error_code == R.SUCCESS, response.message
    assert response.fraction == 1.0
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, here.rotation, (0.05, 0.05, 0.05))])
    times, positions, velocities = trajectory_arrays(response.trajectory)
    assert all(pc.satisfied(s) for s in replay(Trajectory(times, positions, velocities), 0.005).positions)
    # A joint constraint the move must leave: it stops where joint_1 reaches the band's edge.
    request.orientation_tolerance = [0.0, 0.0, 0.0]
    request.constrained_joints, request.joint_positions, request.joint_tolerances = ["joint_1"], [0.0], [0.05]
    response = ros.call(client, request)
    assert response.error_code == R.SUCCESS, response.message
    assert 0.0 < response.fraction < 1.0 and "joint_1" in response.message
    _, positions, _ = trajectory_arrays(response.trajectory)
    assert float(np.max(np.abs(positions[:, 0]))) <= 0.05 + 1e-12


@pytest.mark.parametrize("fault, code, words", [
    ("empty", R.INVALID_REQUEST, "waypoints is empty"),
    ("step", R.INVALID_REQUEST, "max_step"),
    ("link", R.INVALID_LINK_NAME, "no_such_link"),
    ("nan", R.INVALID_GOAL_CONSTRAINTS, "orientation_tolerance"),
    ("zero", R.INVALID_GOAL_CONSTRAINTS, "tolerance_above"),
    ("start", R.START_STATE_VIOLATES_PATH_CONSTRAINTS, "orientation constraint"),
])
def test_bad_requests_are_refused_naming_the_fault(ros, planner, robot, fault, code, words):
    _, client = planner
    request, here = _request(robot, [0.0, 0.1, 0.0])
    if fault == "empty":
        request.waypoints = []
    elif fault == "step":
        request.max_step = -0.005
    elif fault == "link":
        request.link = "no_such_link"
    elif fault == "nan":
        request.orientation.w = 1.0
        request.orientation_tolerance = [math.nan, 0.1, 0.1]
    elif fault == "zero":
        request.constrained_joints, request.joint_positions, request.joint_tolerances = ["joint_1"], [0.0], [0.0]
    else:
        request.orientation.w = 1.0      # the identity: the tool at the start is far from it
        request.orientation_tolerance = [0.1, 0.1, 0.1]
    response = ros.call(client, request)
    assert response.error_code == code, response.message
    assert words in response.message
    assert response.fraction == 0.0 and len(response.trajectory.points) == 0


def test_a_straight_move_stays_on_the_line_when_planned_paths_are_smoothed(ros, robot, tmp_path):
    """Corner cutting and time shortcuts are for planned paths: a node with both on still follows a straight move's
    line within its bound (the move keeps its own corners)."""
    node = ros.start_planner("smoothed", scene_file="free.yaml", matrix_file=str(tmp_path / "m.json"),
                             **{"trajectory.smooth_rounds": 2, "trajectory.time_shortcuts": 50})
    request, here = _request(robot, [0.0, 0.0, -0.3])
    response = ros.call(ros.client(CartesianPath, "/smoothed/aastar_planner/cartesian_path"), request)
    assert response.error_code == R.SUCCESS, response.message
    assert response.fraction == 1.0 and 0 < response.tool_deviation <= response.deviation_bound
    times, positions, velocities = trajectory_arrays(response.trajectory)
    dense = replay(Trajectory(times, positions, velocities), 0.002).positions
    tool = np.array([robot.frame_placement(q, TOOL).translation for q in dense])
    a, b = here.translation, here.translation + [0.0, 0.0, -0.3]
    t = np.clip((tool - a) @ (b - a) / float((b - a) @ (b - a)), 0.0, 1.0)
    assert float(np.max(np.linalg.norm(tool - (a + t[:, None] * (b - a)), axis=1))) <= response.deviation_bound
    ros.stop_planner(node)
