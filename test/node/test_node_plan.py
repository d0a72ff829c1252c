"""The ~/plan service of an in-process aastar_planner node over real DDS: answers, trajectories, error codes."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from aastar_interfaces.srv import PlanPath
from aastar_ros import paths
from aastar_ros.node.conversions import joint_state, trajectory_arrays
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.scene import load_scene
from node_harness import EASY_GOAL, EASY_START, JOINTS, plan_request, wait_for

R = PlanPath.Response
IN_FLOOR = (0.0, 1.9, 1.5, 0.0, 0.0, 0.0)   # link_4 in the floor


@pytest.fixture(scope="module")
def planner(ros, tmp_path_factory):
    node = ros.start_planner(scene_file="free.yaml", timeout=5.0,
                             matrix_file=str(tmp_path_factory.mktemp("plan") / "matrix.json"))
    return node, ros.client(PlanPath, "/aastar_planner/plan")


@pytest.fixture(scope="module")
def free_checker():
    robot = RobotModel.manutec_r2()
    return CollisionChecker(robot, load_scene(paths.config_dir() / "scenes" / "free.yaml"))


def test_inputs_of_this_module_are_what_they_claim(free_checker):
    assert free_checker.explain(EASY_START) is None
    assert free_checker.explain(EASY_GOAL) is None
    assert "floor" in free_checker.explain(IN_FLOOR)


def test_plan_answered_and_trajectory_published(ros, planner):
    node, client = planner
    received = []
    got = threading.Event()
    sub = ros.client_node.create_subscription(
        JointTrajectory, "/aastar_planner/trajectory", lambda m: (received.append(m), got.set()),
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    try:
        assert wait_for(lambda: node.trajectory_pub.get_subscription_count() > 0)
        # Joints in another order, plus a joint that is not planned: both must be accepted.
        order = list(reversed(JOINTS)) + ["gripper_finger"]
        start = dict(zip(JOINTS, EASY_START))
        goal = dict(zip(JOINTS, EASY_GOAL))
        request = PlanPath.Request(start=joint_state(order, [start.get(n, 0.04) for n in order]),
                                   goal=joint_state(order, [goal.get(n, -7.0) for n in order]), timeout=5.0)
        response = ros.call(client, request)
        assert response.error_code == R.SUCCESS, response.message
        assert got.wait(5.0), "no trajectory on ~/trajectory"
    finally:
        # Left to the harness's shutdown: destroying a subscription while the executor spins it
        # in other threads can wedge that executor (seen: every later call of the module timed out).
        ros.keep(sub)
    msg = received[-1]
    traj = response.trajectory
    assert list(traj.joint_names) == list(JOINTS)
    assert traj.header.frame_id == "base_link"
    assert traj.header.stamp.sec > 0
    assert msg.points == traj.points and list(msg.joint_names) == list(traj.joint_names)
    times, pos, vel = trajectory_arrays(traj)
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    assert tuple(pos[0]) == EASY_START, "first point must be exactly the start"
    assert tuple(pos[-1]) == EASY_GOAL, "last point must be exactly the goal"
    assert np.all(vel[0] == 0.0) and np.all(vel[-1] == 0.0)
    # Limits: positions inside the URDF limits, velocities within the scaled limits, and the mean velocity of
    # every interval too (an independent check from positions and times alone).
    limits = node.limits
    assert np.all(pos >= limits.lower) and np.all(pos <= limits.upper)
    assert np.all(np.abs(vel) <= limits.velocity * 1.02)
    mean_vel = np.abs(np.diff(pos, axis=0)) / np.diff(times)[:, None]
    assert np.all(mean_vel <= limits.velocity * 1.02)
    assert response.expansions > 0 and response.reference_points >= response.path_points >= 2
    assert response.path_cost > 0 and response.planning_time > 0 and response.epsilon >= 1.0
    assert response.matrix_used == "adaptive" and response.validity_checks > 0
    assert response.learning_step == 0   # learn was false


def test_trajectory_is_collision_free_when_replayed_densely(planner, free_checker):
    """Replay the answer as a controller would (cubic Hermite) and check every state at a fine step."""
    node, client = planner
    from node_harness import RosHarness

    response = RosHarness.call(client, plan_request(start=(-1.0, 0.2, 1.5, 0.5, 0.5, 0.5),
                                                    goal=(1.2, 0.6, 0.8, -0.5, 1.0, -0.5)))
    assert response.error_code == R.SUCCESS, response.message
    _assert_replays_collision_free(response.trajectory, free_checker)


def _assert_replays_collision_free(trajectory, checker):
    """Replay a trajectory by cubic Hermite interpolation, 9 states per interval, and check each state."""
    times, pos, vel = trajectory_arrays(trajectory)
    for i in range(len(times) - 1):
        h = times[i + 1] - times[i]
        for s in np.linspace(0.0, 1.0, 9):
            q = ((2 * s**3 - 3 * s**2 + 1) * pos[i] + (s**3 - 2 * s**2 + s) * h * vel[i]
                 + (-2 * s**3 + 3 * s**2) * pos[i + 1] + (s**3 - s**2) * h * vel[i + 1])
            assert checker.explain(q) is None, (i, s)


CASES = [
    # (label, request changes, expected code, words the message must contain)
    ("missing joint", dict(start_names=JOINTS[:5], start=EASY_START[:5]), R.INVALID_ROBOT_STATE, ["joint_6", "missing"]),
    ("duplicate joint", dict(goal_names=JOINTS + ("joint_3",), goal=EASY_GOAL + (0.1,)), R.INVALID_ROBOT_STATE,
     ["joint_3", "twice"]),
    ("length mismatch", dict(start_positions=EASY_START[:4]), R.INVALID_ROBOT_STATE, ["6 joint names", "4 positions"]),
    ("NaN", dict(goal=(0.6, math.nan, 1.0, 0.0, 0.8, 0.0)), R.INVALID_ROBOT_STATE, ["joint_2", "nan"]),
    ("infinity", dict(start=(0.0, 0.3, 1.2, -math.inf, 0.5, 0.0)), R.INVALID_ROBOT_STATE, ["joint_4", "inf"]),
    ("empty goal", dict(goal_names=(), goal=()), R.INVALID_ROBOT_STATE, ["goal", "missing"]),
    # An empty start means the current state: none was published on this module's domain.
    ("empty start, no joint state", dict(start_names=(), start=()), R.ROBOT_STATE_STALE, ["no joint state"]),
    ("start positions without names", dict(start_names=(), start=EASY_START[:0], start_positions=EASY_START),
     R.INVALID_ROBOT_STATE, ["no joint names"]),
    ("start above limit", dict(start=(0.0, 0.3, 1.2, 0.0, 2.5, 0.0)), R.START_STATE_INVALID,
     ["joint_5", "upper limit", "1.920"]),
    ("goal below limit", dict(goal=(-3.1, 0.5, 1.0, 0.0, 0.8, 0.0)), R.GOAL_STATE_INVALID,
     ["joint_1", "lower limit", "-2.970"]),
    ("start in collision", dict(start=IN_FLOOR), R.START_STATE_IN_COLLISION, ["link_4", "floor"]),
    ("goal in collision", dict(goal=IN_FLOOR), R.GOAL_IN_COLLISION, ["link_4", "floor"]),
    ("negative timeout", dict(timeout=-1.0), R.INVALID_REQUEST, ["timeout", "-1"]),
    ("NaN timeout", dict(timeout=math.nan), R.INVALID_REQUEST, ["timeout"]),
    ("timeout above max_timeout", dict(timeout=1e300), R.INVALID_REQUEST, ["max_timeout"]),
    ("tiny budget", dict(timeout=1e-6, start=(-2.5, 0.2, 1.5, 1.0, 0.5, 1.0), goal=(2.5, 0.6, 0.8, -1.0, 1.0, -1.0)),
     R.TIMED_OUT, ["budget"]),
]


@pytest.mark.parametrize("label,change,code,words", CASES, ids=[c[0] for c in CASES])
def test_error_codes(planner, label, change, code, words):
    node, client = planner
    from node_harness import RosHarness

    start, goal = change.get("start", EASY_START), change.get("goal", EASY_GOAL)
    request = PlanPath.Request(start=joint_state(change.get("start_names", JOINTS), start),
                               goal=joint_state(change.get("goal_names", JOINTS), goal),
                               timeout=change.get("timeout", 5.0))
    if "start_positions" in change:
        request.start.position = list(change["start_positions"])
    response = RosHarness.call(client, request)
    assert response.error_code == code, f"{label}: {response.error_code} {response.message}"
    for word in words:
        assert word.lower() in response.message.lower(), f"{label}: {word!r} not in {response.message!r}"
    assert len(response.trajectory.points) == 0


def test_identical_start_and_goal_succeeds(planner):
    node, client = planner
    from node_harness import RosHarness

    response = RosHarness.call(client, plan_request(goal=EASY_START))
    assert response.error_code == R.SUCCESS, response.message
    times, pos, vel = trajectory_arrays(response.trajectory)
    assert tuple(pos[0]) == EASY_START and tuple(pos[-1]) == EASY_START and np.all(vel == 0)


def test_node_still_plans_after_the_errors(planner):
    node, client = planner
    from node_harness import RosHarness

    assert RosHarness.call(client, plan_request()).error_code == R.SUCCESS


def test_goal_region_parameter_reaches_the_planner_and_is_validated(ros, planner, tmp_path):
    from aastar_ros.node.planner_node import ConfigError
    from aastar_ros.robot.planner import PlannerOptions

    default, _client = planner
    assert math.isinf(default.planner_options.connect_steps)       # 0.0 = every expanded point tries the goal
    assert default.planner_options.search_options().guide_turns == 2
    assert default.planner_options.guide_options.lever == 0.2
    assert default.planner_options.search_options().bidirectional is True
    assert default.planner_options.search_options().bidirectional_slice == 100
    assert default.planner_options.search_options().bidirectional_after == PlannerOptions().bidirectional_after
    node = ros.start_planner(namespace="region", scene_file="free.yaml", goal_connect_steps=2.0,
                             guide_lever=0.35, bidirectional=False, bidirectional_slice=25, bidirectional_after=0,
                             matrix_file=str(tmp_path / "region.json"))
    try:
        assert node.planner_options.connect_steps == 2.0
        assert node.planner_options.search_options().connect_steps == 2.0
        assert node.planner_options.guide_options.lever == 0.35
        assert node.planner_options.search_options().bidirectional is False
        assert node.planner_options.search_options().bidirectional_slice == 25
        assert node.planner_options.search_options().bidirectional_after == 0
    finally:
        ros.stop_planner(node)
    with pytest.raises(ConfigError, match="goal_connect_steps must be >= 0"):
        ros.start_planner(namespace="bad_region", scene_file="free.yaml", goal_connect_steps=-1.0,
                          matrix_file=str(tmp_path / "bad.json"))
    with pytest.raises(ConfigError, match="bidirectional_after must be >= 0 expansions, got -5"):
        ros.start_planner(namespace="bad_after", scene_file="free.yaml", bidirectional_after=-5,
                          matrix_file=str(tmp_path / "bad_after.json"))
    with pytest.raises(ConfigError, match="bidirectional_slice must be >= 1 expansion, got 0"):
        ros.start_planner(namespace="bad_slice", scene_file="free.yaml", bidirectional_slice=0,
                          matrix_file=str(tmp_path / "bad_slice.json"))
    with pytest.raises(ConfigError, match="guide_lever must be a finite length > 0 m/rad, got 0.0"):
        ros.start_planner(namespace="bad_lever", scene_file="free.yaml", guide_lever=0.0,
                          matrix_file=str(tmp_path / "bad_lever.json"))


def test_a_path_found_from_the_goal_is_sent_from_the_start(ros, tmp_path):
    """With the search from the goal taking turns from the first expansion on the fine lattice of 0.1 rad, window
    through_from_right is answered by it (the same plan in-process says so); the node's trajectory still starts
    exactly at the start, ends exactly at the goal and replays collision-free."""
    from aastar_ros.robot.checker import SAFE_MARGIN
    from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
    from aastar_ros.robot.tasks import load_tasks

    tasks = load_tasks(paths.config_dir() / "tasks" / "window.yaml", RobotModel.manutec_r2())
    task = next(t for t in tasks if t.name == "through_from_right")
    robot = RobotModel.manutec_r2()
    checker = CollisionChecker(robot, tasks.scene(), margin=SAFE_MARGIN)
    fine = PlannerOptions(bidirectional_after=0, timeout=10.0, joint_step=0.1, epsilon=3.0)
    expected = JointSpacePlanner(robot, checker, options=fine).plan(task.start, task.goal)
    assert expected.direction == "reverse"
    node = ros.start_planner(namespace="both", scene_file="window.yaml", bidirectional_after=0, resolution=0.1,
                             epsilon=3.0, matrix_file=str(tmp_path / "both.json"))
    try:
        client = ros.client(PlanPath, "/both/aastar_planner/plan")
        response = ros.call(client, plan_request(start=tuple(task.start), goal=tuple(task.goal), timeout=10.0))
    finally:
        ros.stop_planner(node)
    assert response.error_code == R.SUCCESS, response.message
    assert (response.expansions, response.path_points) == (expected.expansions, expected.path_points)
    _times, pos, _vel = trajectory_arrays(response.trajectory)
    np.testing.assert_array_equal(pos[0], task.start)
    np.testing.assert_array_equal(pos[-1], task.goal)
    _assert_replays_collision_free(response.trajectory, CollisionChecker(robot, tasks.scene()))


def test_the_action_result_is_the_service_answer(ros, planner):
    """~/plan_path takes the request as its goal and gives the response as its result: the same plan."""
    from action_msgs.msg import GoalStatus
    from aastar_ros.node.client import action_client

    from aastar_interfaces.action import PlanPath as PlanPathAction
    from node_harness import ActionCall

    node, client = planner
    request = plan_request(start=(-1.0, 0.2, 1.5, 0.5, 0.5, 0.5), goal=(1.2, 0.6, 0.8, -0.5, 1.0, -0.5))
    answer = ros.call(client, request)
    action = action_client(ros.client_node, PlanPathAction, "/aastar_planner/plan_path")
    ros.keep(action)
    assert action.wait_for_server(timeout_sec=10.0)
    goal = PlanPathAction.Goal(**{f: getattr(request, f) for f in PlanPathAction.Goal.get_fields_and_field_types()})
    call = ActionCall(action, goal)
    status, result = call.result()
    assert answer.error_code == R.SUCCESS and status == GoalStatus.STATUS_SUCCEEDED, (answer.message, result.message)
    for field in ("error_code", "expansions", "reference_points", "path_points", "path_cost", "epsilon",
                  "matrix_used", "validity_checks", "learning_step", "start_source"):
        assert getattr(result, field) == getattr(answer, field), field
    assert [p.positions for p in result.trajectory.points] == [p.positions for p in answer.trajectory.points]
