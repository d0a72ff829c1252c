"""No action response is lost between a request's send and its bookkeeping (ros2/rclpy#1123), over real DDS.

rclpy 7.1.6's ActionClient sends a goal (or result) request and only then records its sequence number; a response
an executor thread takes in between is dropped as "unexpected" and the request's future never completes. On a
loaded machine the pick-and-place demo lost a move that way: the node's execution answered CONTROL_FAILED ("the
controller ... did not answer the goal") for a goal the mock controller had taken and was running, or pymoveit2
waited out its timeout for a motion that had ended. Here the sending thread is held up right after the send (a
sleep after the real rcl send, as a preempted thread): the response is then always taken before the request is
recorded. The node's execution (node/execution.py) and the demo's pymoveit2 (node/pick_place.py) still get their
answers; rclpy's own client, under the same hold-up, does not (the fault is real).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from node_harness import EASY_GOAL, EASY_START, JOINTS, arrived, wait_for

from aastar_ros.pipeline import codes

ACTION = "/joint_trajectory_controller/follow_joint_trajectory"
#: Seconds the sending thread is held up after the request left: a goal response comes back within milliseconds, a
#: result response when the 0.4 s move has ended.
HOLD_S = {"send_goal_request": 0.3, "send_result_request": 1.0}


class HeldSend:
    """An rcl action client handle whose `method` returns HOLD_S[method] after the request was sent (everything
    else as the handle)."""

    def __init__(self, handle, method: str):
        self._handle, self._method = handle, method
        self.sends = 0

    def __getattr__(self, name):
        attr = getattr(self._handle, name)
        if name != self._method:
            return attr

        def held(*args, **kwargs):
            sequence = attr(*args, **kwargs)
            self.sends += 1
            time.sleep(HOLD_S[self._method])
            return sequence

        return held

    def __enter__(self):
        return self._handle.__enter__()

    def __exit__(self, *exc):
        return self._handle.__exit__(*exc)


def hold(client, method: str) -> HeldSend:
    held = HeldSend(client._client_handle, method)
    client._client_handle = held
    return held


def release(client, held: HeldSend) -> None:
    client._client_handle = held._handle


def trajectory(q0, q1, duration: float):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(JOINTS))
    for t, q in ((0.0, q0), (duration, q1)):
        point = JointTrajectoryPoint(positions=[float(x) for x in q], velocities=[0.0] * len(JOINTS))
        point.time_from_start.sec = int(t)
        point.time_from_start.nanosec = int(round((t - int(t)) * 1e9))
        msg.points.append(point)
    return msg


@pytest.fixture(scope="module")
def arm(ros):
    """The mock controller at EASY_START and a node owning a TrajectoryExecution (as the planner node does)."""
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from aastar_ros.node.execution import TrajectoryExecution
    from aastar_ros.node.joint_states import JointStateCache
    from aastar_ros.node.mock_controller import MockController

    controller = MockController(context=ros.context,
                                parameter_overrides=[Parameter("initial_positions", value=list(EASY_START))])
    ros.executor.add_node(controller)
    ros.nodes.append(controller)
    host = rclpy.create_node("action_responses_host", context=ros.context)
    group = ReentrantCallbackGroup()
    host.names = JOINTS
    host.joint_states = JointStateCache(JOINTS, host.get_clock().now, lambda text: None)
    host.create_subscription(JointState, "/joint_states", host.joint_states.on_message, qos_profile_sensor_data,
                             callback_group=group)
    # A wide duration bound: these tests are about answers, not timing (a held-up send delays the goal).
    execution = TrajectoryExecution(host, ACTION, group, goal_duration_margin=30.0)
    ros.executor.add_node(host)
    ros.nodes.append(host)
    assert wait_for(lambda: host.joint_states.received > 0, 10.0), "no /joint_states"
    assert execution._client.wait_for_server(timeout_sec=10.0)
    return controller, host, group, execution


def execute_in_executor(host, group, execution, msg, timeout: float = 60.0):
    """Run execute() in a callback of the node's executor, as the MoveIt front end does; return the outcome."""
    out, done = {}, threading.Event()

    def run():
        timer.cancel()
        out["outcome"] = execution.execute(msg)
        done.set()

    timer = host.create_timer(0.001, run, callback_group=group)
    assert done.wait(timeout), "execute() did not return"
    host.destroy_timer(timer)
    return out["outcome"]


@pytest.mark.parametrize("method", ["send_goal_request", "send_result_request"])
def test_the_execution_hears_the_controller_when_its_response_comes_before_the_request_is_recorded(arm, method):
    controller, host, group, execution = arm
    q0 = controller.positions()
    q1 = np.asarray(EASY_GOAL) if np.allclose(q0, EASY_START, atol=1e-3) else np.asarray(EASY_START)
    held = hold(execution._client, method)
    try:
        outcome = execute_in_executor(host, group, execution, trajectory(q0, q1, 0.4))
    finally:
        release(execution._client, held)
    assert held.sends == 1
    # Without the recorded sequence number: CONTROL_FAILED "did not answer the goal" (a goal response lost), or
    # TIMED_OUT after the duration bound (a result lost), for a goal the controller ran to its end.
    assert outcome.code == codes.SUCCESS, outcome.message
    assert arrived(controller, q1, tolerance=1e-6, timeout=5.0)


def test_rclpys_own_action_client_loses_the_response_under_the_same_hold_up(ros, arm):
    """The fault the tests above guard against: with rclpy's ActionClient the held-up goal's response is dropped.
    (Should an rclpy release record the sequence number first, this fails: node/client.py's action_client may then
    give way to rclpy's own.)"""
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionClient
    from rclpy.callback_groups import ReentrantCallbackGroup

    controller, host, _group, _execution = arm
    client = ActionClient(ros.client_node, FollowJointTrajectory, ACTION, callback_group=ReentrantCallbackGroup())
    try:
        assert client.wait_for_server(timeout_sec=10.0)
        q0 = controller.positions()
        goal = FollowJointTrajectory.Goal(trajectory=trajectory(q0, q0, 0.1))   # stays where it is
        held = hold(client, "send_goal_request")
        try:
            answered = threading.Event()
            future = client.send_goal_async(goal)
            future.add_done_callback(lambda _f: answered.set())
        finally:
            release(client, held)
        received = controller.goals_received
        assert not answered.wait(3.0), "rclpy's ActionClient kept the goal response (ros2/rclpy#1123 fixed?)"
        assert received >= 1, "the controller took no goal"
    finally:
        client.destroy()


def test_the_pick_and_place_user_plans_with_its_budget_and_hears_every_execution(ros, arm):
    """The demo's pymoveit2 (PickPlace) asks for its own planning budget (pymoveit2 plans with 0.5 s unless
    allowed_planning_time is set), and its execute_trajectory client keeps a response that comes back before the
    request is recorded."""
    pytest.importorskip("pymoveit2")
    import rclpy
    from rclpy.parameter import Parameter

    from aastar_ros.node.pick_place import PickPlace, cell_poses
    from aastar_ros.node.planner_node import PlannerNode

    controller, _host, _group, _execution = arm
    planner = PlannerNode(context=ros.context, cli_args=["--ros-args", "-r", "__node:=move_group"],
                          parameter_overrides=[Parameter("scene_file", value="free.yaml"),
                                               Parameter("learning.enabled", value=False),
                                               Parameter("roadmap.enabled", value=False)])
    ros.executor.add_node(planner)
    ros.nodes.append(planner)
    user = rclpy.create_node("pick_place_user_test", context=ros.context)
    ros.executor.add_node(user)
    moveit2 = None
    try:
        demo = PickPlace(user, cell_poses(), max_step=0.005, upright=True, timeout=7.5)
        moveit2 = demo.moveit2
        assert moveit2.allowed_planning_time == 7.5
        assert wait_for(lambda: moveit2.joint_state is not None, 10.0), "no /joint_states reached pymoveit2"
        for target in (EASY_GOAL, EASY_START):
            planned = moveit2.plan(joint_positions=list(target), joint_names=list(JOINTS), timeout_sec=60.0)
            assert planned is not None and planned.points, "no plan"
            held = hold(moveit2._execute_trajectory_action_client, "send_goal_request")
            try:
                assert moveit2.execute(planned)
            finally:
                release(moveit2._execute_trajectory_action_client, held)
            assert held.sends == 1
            # With rclpy's client the goal response is dropped and this waits out its timeout.
            assert moveit2.wait_until_executed(timeout_sec=20.0)
            assert arrived(controller, target, tolerance=0.01, timeout=5.0)
    finally:
        if moveit2 is not None:
            moveit2.destroy()
        ros.executor.remove_node(user)
        user.destroy_node()
