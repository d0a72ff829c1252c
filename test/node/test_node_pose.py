"""Pose goals: ~/plan_to_pose as a service and an action; reached within tolerance by forward kinematics; the codes."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from action_msgs.msg import GoalStatus
from aastar_ros.node.client import action_client

from aastar_interfaces.action import PlanToPose as PlanToPoseAction
from aastar_interfaces.srv import PlanToPose
from aastar_ros.node.conversions import trajectory_arrays
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.ik import IKOptions, IKSolver, pose_error
from node_harness import EASY_GOAL, EASY_START, ActionCall, planner_fixture, pose_request, robot_fixture

R = PlanToPose.Response

planner = planner_fixture("pose", PlanToPose, "plan_to_pose")
robot = robot_fixture()


def _reached(robot, response, frame="load_point"):
    """Return the tool frame's pose at the trajectory's last point (forward kinematics here, not the node's)."""
    _t, pos, _v = trajectory_arrays(response.trajectory)
    return robot.frame_placement(pos[-1], frame), pos


def test_a_pose_goal_is_reached_within_tolerance_and_every_ik_solution_is_a_goal(ros, planner, robot):
    node, client = planner
    request = pose_request(robot, EASY_GOAL)
    response = ros.call(client, request)
    assert response.error_code == R.SUCCESS, response.message
    target = robot.frame_placement(EASY_GOAL, "load_point")
    reached, pos = _reached(robot, response)
    distance, angle = pose_error(reached, target)
    assert distance <= 1e-3 and angle <= 1e-2, (distance, angle)
    assert (response.position_error, response.orientation_error) == pytest.approx((distance, angle))
    np.testing.assert_array_equal(pos[0], EASY_START)
    np.testing.assert_array_equal(pos[-1], np.array(response.goal.position))
    assert response.start_source == "request"
    # The same seeds solved here (the start, then the node's random seeds; no stored solution yet): the node handed
    # every distinct valid solution to the search, more than one.
    free = CollisionChecker(robot, node.world.scene, margin=node.params["margin"])
    expected = IKSolver(robot, "load_point").solve(target, [("start", np.array(EASY_START))], IKOptions(),
                                                   explain=free.explain, rng=np.random.default_rng(0))
    assert response.ik_solutions == len(expected.solutions) >= 2
    assert any(np.max(np.abs(pos[-1] - s.q)) < 1e-12 for s in expected.solutions)


def test_the_action_variant_reports_the_ik_phase_first(ros, planner, robot):
    node, _client = planner
    action = action_client(ros.client_node, PlanToPoseAction, "/pose/aastar_planner/plan_to_pose")
    ros.keep(action)
    assert action.wait_for_server(timeout_sec=10.0)
    q = (-0.5, 0.4, 1.3, 0.0, 0.6, 0.3)
    service_request = pose_request(robot, q)
    goal = PlanToPoseAction.Goal(**{f: getattr(service_request, f) for f in
                                    PlanToPoseAction.Goal.get_fields_and_field_types()})
    call = ActionCall(action, goal)
    assert call.accepted
    status, result = call.result()
    assert status == GoalStatus.STATUS_SUCCEEDED and result.error_code == R.SUCCESS, result.message
    phases = [f.phase for _t, f in call.feedback]
    assert phases[0] == "ik" and phases.index("search") > 0 and phases[-1] == "timing", phases
    distance, angle = pose_error(_reached(robot, result)[0], robot.frame_placement(q, "load_point"))
    assert distance <= 1e-3 and angle <= 1e-2


def test_tolerances_a_position_goal_and_a_pose_in_a_link_frame(ros, planner, robot):
    node, client = planner
    target = robot.frame_placement(EASY_GOAL, "load_point")
    # Any orientation: only the position counts, at the request's own tolerance.
    tilted = pose_request(robot, EASY_GOAL, position_tolerance=0.005, orientation_tolerance=math.pi)
    rotation = pin.rpy.rpyToMatrix(0.0, 2.0, 0.0) @ target.rotation
    quat = pin.Quaternion(rotation)
    o = tilted.pose.pose.orientation
    o.x, o.y, o.z, o.w = quat.x, quat.y, quat.z, quat.w
    response = ros.call(client, tilted)
    assert response.error_code == R.SUCCESS, response.message
    distance, _angle = pose_error(_reached(robot, response)[0], target)
    assert distance <= 0.005
    # The same pose given in link_1's frame (taken at the start): link_1 turns with joint 1.
    in_link = robot.frame_placement(EASY_START, "link_1").inverse() * target
    request = pose_request(robot, EASY_GOAL, header_frame="link_1")
    p = request.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in in_link.translation)
    quat = pin.Quaternion(in_link.rotation)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quat.x, quat.y, quat.z, quat.w
    response = ros.call(client, request)
    assert response.error_code == R.SUCCESS, response.message
    distance, angle = pose_error(_reached(robot, response)[0], target)
    assert distance <= 1e-3 and angle <= 1e-2
    # Another tool frame: the flange at its own pose.
    response = ros.call(client, pose_request(robot, EASY_GOAL, frame="flange", tool_frame="flange"))
    assert response.error_code == R.SUCCESS, response.message
    distance, angle = pose_error(_reached(robot, response, "flange")[0], robot.frame_placement(EASY_GOAL, "flange"))
    assert distance <= 1e-3 and angle <= 1e-2


def _unreachable(robot):
    request = pose_request(robot, EASY_GOAL)
    request.pose.pose.position.x, request.pose.pose.position.z = 3.0, 0.4
    return request


def _into_floor(robot):
    request = pose_request(robot, EASY_GOAL)
    request.pose.pose.position.z = -0.05      # the tool point 5 cm inside the floor: reachable, never valid
    return request


def _bad_quaternion(robot):
    request = pose_request(robot, EASY_GOAL)
    o = request.pose.pose.orientation
    o.x = o.y = o.z = o.w = 0.0
    return request


CASES = [
    ("unreachable", _unreachable, R.NO_IK_SOLUTION, ["tool frame 'load_point'", "closest residual", "m /"]),
    ("every solution collides", _into_floor, R.NO_IK_SOLUTION, ["every one is invalid", "floor"]),
    ("unknown frame", lambda r: pose_request(r, EASY_GOAL, header_frame="map"), R.FRAME_TRANSFORM_FAILURE,
     ["'map'", "planning frame 'base_link'", "link_6"]),
    ("unknown tool frame", lambda r: pose_request(r, EASY_GOAL, tool_frame="gripper"), R.INVALID_LINK_NAME,
     ["'gripper'", "load_point"]),
    ("zero quaternion", _bad_quaternion, R.INVALID_GOAL_CONSTRAINTS, ["quaternion", "zero"]),
    ("negative tolerance", lambda r: pose_request(r, EASY_GOAL, position_tolerance=-0.01),
     R.INVALID_GOAL_CONSTRAINTS, ["position_tolerance", "-0.01"]),
    ("NaN timeout", lambda r: pose_request(r, EASY_GOAL, timeout=math.nan), R.INVALID_REQUEST, ["timeout"]),
    ("no start, no joint state", lambda r: pose_request(r, EASY_GOAL, start=None), R.ROBOT_STATE_STALE,
     ["no joint state"]),
    ("start out of limits", lambda r: pose_request(r, EASY_GOAL, start=(0.0, 0.3, 1.2, 0.0, 2.5, 0.0)),
     R.START_STATE_INVALID, ["joint_5", "upper limit"]),
    ("start in collision", lambda r: pose_request(r, EASY_GOAL, start=(0.0, 1.9, 1.5, 0.0, 0.0, 0.0)),
     R.START_STATE_IN_COLLISION, ["link_4", "floor"]),
]


@pytest.mark.parametrize("label,build,code,words", CASES, ids=[c[0] for c in CASES])
def test_error_codes(ros, planner, robot, label, build, code, words):
    _node, client = planner
    response = ros.call(client, build(robot))
    assert response.error_code == code, f"{label}: {response.error_code} {response.message}"
    for word in words:
        assert word in response.message, (label, word, response.message)
    assert len(response.trajectory.points) == 0
