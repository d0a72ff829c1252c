"""Trajectory execution through the mock controller over real DDS, with MoveIt's checks and codes: executed from
an executor thread, refused away from the start, without a controller, for a bad trajectory or an old state,
stopped by should_stop or stop(), timed out by MoveIt's duration rule."""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest

from node_harness import JOINTS, wait_for

from aastar_ros.pipeline import codes

ACTION = "/joint_trajectory_controller/follow_joint_trajectory"
INITIAL = (0.0, 0.3, 1.2, 0.0, 0.5, 0.0)


def trajectory_msg(times, positions, velocities=None, names=JOINTS):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(names))
    for i, t in enumerate(times):
        point = JointTrajectoryPoint(positions=[float(x) for x in positions[i]])
        if velocities is not None:
            point.velocities = [float(x) for x in velocities[i]]
        point.time_from_start.sec = int(t)
        point.time_from_start.nanosec = int(round((t - int(t)) * 1e9))
        msg.points.append(point)
    return msg


class Host:
    """A node like the planner: a JointStateCache on /joint_states and a TrajectoryExecution it owns."""

    def __init__(self, ros, **options):
        import rclpy
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import JointState

        from aastar_ros.node.execution import TrajectoryExecution
        from aastar_ros.node.joint_states import JointStateCache

        self.node = rclpy.create_node(f"execution_host_{len(ros.nodes)}", context=ros.context)
        self.group = ReentrantCallbackGroup()
        self.node.names = JOINTS
        self.node.joint_states = JointStateCache(JOINTS, self.node.get_clock().now, lambda text: None)
        self.node.create_subscription(JointState, "/joint_states", self.node.joint_states.on_message,
                                      qos_profile_sensor_data, callback_group=self.group)
        self.execution = TrajectoryExecution(self.node, options.pop("action", ACTION), self.group, **options)
        ros.executor.add_node(self.node)
        ros.nodes.append(self.node)
        assert wait_for(lambda: self.node.joint_states.received > 0, 5.0), "no /joint_states"

    def current(self) -> np.ndarray:
        return self.node.joint_states.current(1.0).q

    def execute_in_executor(self, trajectory, should_stop=lambda: False, timeout=10.0):
        """Run execute() in a callback of the node's executor (as the MoveIt front end does); return the outcome
        and the feedback states."""
        out, states, done = {}, [], threading.Event()

        def run():
            timer.cancel()
            out["outcome"] = self.execution.execute(trajectory, should_stop, states.append)
            done.set()

        timer = self.node.create_timer(0.001, run, callback_group=self.group)
        assert done.wait(timeout), "execute() did not return"
        self.node.destroy_timer(timer)
        return out["outcome"], states


@pytest.fixture(scope="module")
def arm(ros):
    from rclpy.parameter import Parameter

    from aastar_ros.node.mock_controller import MockController

    controller = MockController(context=ros.context,
                                parameter_overrides=[Parameter("initial_positions", value=list(INITIAL))])
    ros.executor.add_node(controller)
    ros.nodes.append(controller)
    host = Host(ros)
    assert host.execution._client.wait_for_server(timeout_sec=10.0)
    return controller, host


@contextmanager
def no_time_bound(host, margin_s: float = 10.0):
    """Widen MoveIt's duration bound (duration x 1.2 + 0.5 s), which a loaded machine misses for short moves, for
    tests about something else; the timeout itself is tested below."""
    kept = host.execution.goal_duration_margin
    host.execution.goal_duration_margin = margin_s
    try:
        yield
    finally:
        host.execution.goal_duration_margin = kept


def move_from(q0, delta, duration):
    """A cubic move from q0 by delta [rad] over duration [s], at rest at both ends, through its middle point."""
    q0 = np.asarray(q0, dtype=float)
    mid = q0 + 0.5 * delta
    return trajectory_msg([0.0, duration / 2, duration], [q0, mid, q0 + delta],
                          [np.zeros(6), 1.5 * delta / duration, np.zeros(6)])


def test_a_trajectory_is_executed_from_an_executor_thread_and_the_robot_arrives(arm):
    controller, host = arm
    q0 = host.current()
    delta = np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.2])
    with no_time_bound(host):    # this test is about arriving, not timing
        outcome, states = host.execute_in_executor(move_from(q0, delta, 0.6))
    assert outcome.code == codes.SUCCESS and outcome.ok, outcome.message
    assert states == ["MONITOR"]
    assert wait_for(lambda: np.max(np.abs(host.current() - (q0 + delta))) <= 0.01, 2.0), host.current()
    assert np.allclose(controller.positions(), q0 + delta, atol=1e-12)


def test_refused_when_the_robot_is_away_from_the_start_naming_the_joint(arm):
    controller, host = arm
    q0 = host.current()
    start = q0.copy()
    start[2] += 0.05
    goals = controller.goals_received
    outcome, _ = host.execute_in_executor(move_from(start, np.full(6, 0.1), 0.4))
    assert outcome.code == codes.CONTROL_FAILED
    assert f"joint_3 is at {q0[2]:.4f} rad, the start at {start[2]:.4f} rad" in outcome.message, outcome.message
    assert controller.goals_received == goals             # nothing was sent
    # Within the tolerance (0.01 rad) it goes.
    start[2] = q0[2] + 0.005
    with no_time_bound(host):    # this test is about the start check, not timing
        outcome, _ = host.execute_in_executor(move_from(start, np.zeros(6), 0.2))
    assert outcome.ok, outcome.message


@pytest.mark.parametrize("names, rows, text", [
    (JOINTS[:5] + ("joint_7",), 6, "'joint_7' is not a joint of the controller"),
    (JOINTS, 5, "point 0 has 5 positions for 6 joints"),
])
def test_a_trajectory_with_wrong_joints_or_sizes_is_an_invalid_motion_plan(arm, names, rows, text):
    _, host = arm
    q0 = host.current()
    outcome = host.execution.execute(trajectory_msg([0.0, 0.2], [q0[:rows], q0[:rows]], names=names))
    assert outcome.code == codes.INVALID_MOTION_PLAN and text in outcome.message, outcome.message


def test_control_failed_when_no_controller_serves_the_action(ros, arm):
    _, host = arm
    from aastar_ros.node.execution import TrajectoryExecution

    missing = TrajectoryExecution(host.node, "/no_controller/follow_joint_trajectory", host.group,
                                  server_timeout=0.3)
    q0 = host.current()
    started = time.monotonic()
    outcome = missing.execute(move_from(q0, np.zeros(6), 0.2))
    assert outcome.code == codes.CONTROL_FAILED
    assert "/no_controller/follow_joint_trajectory" in outcome.message and time.monotonic() - started < 2.0


def test_a_missing_or_old_joint_state_is_refused(arm):
    _, host = arm
    from aastar_ros.node.execution import TrajectoryExecution

    q0 = host.current()
    old = TrajectoryExecution(host.node, ACTION, host.group, lambda: (q0, 5.0), JOINTS)
    outcome = old.execute(move_from(q0, np.zeros(6), 0.2))
    assert outcome.code == codes.CONTROL_FAILED and "5.00 s old" in outcome.message
    none = TrajectoryExecution(host.node, ACTION, host.group, lambda: None, JOINTS)
    outcome = none.execute(move_from(q0, np.zeros(6), 0.2))
    assert outcome.code == codes.CONTROL_FAILED and "no joint state" in outcome.message


def test_should_stop_cancels_the_controller_goal_and_answers_preempted(arm):
    controller, host = arm
    q0 = host.current()
    delta = np.full(6, 0.4)
    t0 = time.monotonic()
    outcome, _ = host.execute_in_executor(move_from(q0, delta, 2.0), should_stop=lambda: time.monotonic() - t0 > 0.4)
    assert outcome.code == codes.PREEMPTED, outcome.message
    held = controller.positions()
    assert 0.0 < np.max(np.abs(held - q0)) < 0.5 * np.max(np.abs(delta))     # stopped early on the way
    time.sleep(0.2)
    assert np.allclose(controller.positions(), held)


def test_stop_cancels_the_running_execution(arm):
    controller, host = arm
    q0 = host.current()
    threading.Timer(0.3, host.execution.stop).start()
    outcome, _ = host.execute_in_executor(move_from(q0, np.full(6, -0.3), 2.0))
    assert outcome.code == codes.PREEMPTED, outcome.message
    assert np.max(np.abs(controller.positions() - q0)) < 0.15


def test_an_execution_longer_than_moveits_bound_is_canceled_and_timed_out(arm):
    controller, host = arm
    from aastar_ros.node.execution import TrajectoryExecution

    hasty = TrajectoryExecution(host.node, ACTION, host.group, duration_scaling=0.25, goal_duration_margin=0.0)
    q0 = host.current()
    started = time.monotonic()
    outcome = hasty.execute(move_from(q0, np.full(6, 0.2), 1.2))
    assert outcome.code == codes.TIMED_OUT and "longer than 0.30 s" in outcome.message, outcome.message
    assert time.monotonic() - started < 10.0     # answered, not hung (the held position below is the check)
    held = controller.positions()
    time.sleep(0.2)
    assert np.allclose(controller.positions(), held) and not np.allclose(held, q0 + 0.2)


def test_the_controllers_answers_map_to_moveits_codes():
    from action_msgs.msg import GoalStatus
    from control_msgs.action import FollowJointTrajectory

    from aastar_ros.node.execution import TrajectoryExecution

    Result = FollowJointTrajectory.Result
    Response = FollowJointTrajectory.Impl.GetResultService.Response
    answer = TrajectoryExecution._answer
    ok = answer(None, Response(status=GoalStatus.STATUS_SUCCEEDED, result=Result()), 1.0)
    assert ok.code == codes.SUCCESS == 1
    aborted = answer(None, Response(status=GoalStatus.STATUS_ABORTED, result=Result(
        error_code=Result.PATH_TOLERANCE_VIOLATED, error_string="joint_2 off by 0.2 rad")), 1.0)
    assert aborted.code == codes.CONTROL_FAILED == -4
    assert "PATH_TOLERANCE_VIOLATED: joint_2 off by 0.2 rad" in aborted.message
    canceled = answer(None, Response(status=GoalStatus.STATUS_CANCELED, result=Result()), 1.0)
    assert canceled.code == codes.PREEMPTED == -7 and codes.TIMED_OUT == -6
