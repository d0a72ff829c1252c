"""The mock joint_trajectory_controller over real DDS: it follows goals as the controller interpolates them,
publishes /joint_states, honours cancel and preemption, and refuses bad goals naming the fault."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from node_harness import JOINTS, ActionCall, wait_for

ACTION = "/joint_trajectory_controller/follow_joint_trajectory"
INITIAL = (0.1, -0.2, 0.3, 0.0, 0.5, -0.1)


def trajectory_msg(names, times, positions, velocities=None, accelerations=None):
    """Build a trajectory_msgs/JointTrajectory from times [s] and rows per point."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(names))
    for i, t in enumerate(times):
        point = JointTrajectoryPoint(positions=[float(x) for x in positions[i]])
        if velocities is not None:
            point.velocities = [float(x) for x in velocities[i]]
        if accelerations is not None:
            point.accelerations = [float(x) for x in accelerations[i]]
        point.time_from_start.sec = int(t)
        point.time_from_start.nanosec = int(round((t - int(t)) * 1e9))
        msg.points.append(point)
    return msg


def goal(trajectory):
    from control_msgs.action import FollowJointTrajectory

    return FollowJointTrajectory.Goal(trajectory=trajectory)


class StateLog:
    """Every /joint_states message received: (monotonic time, positions in JOINTS order)."""

    def __init__(self, ros):
        from sensor_msgs.msg import JointState

        self.rows = []
        self._lock = threading.Lock()
        ros.keep(ros.client_node.create_subscription(JointState, "/joint_states", self._on, 50))

    def _on(self, msg):
        index = {n: i for i, n in enumerate(msg.name)}
        if any(n not in index for n in JOINTS):
            return                            # another controller's (the parameter test's)
        with self._lock:
            self.rows.append((time.monotonic(), np.array([msg.position[index[n]] for n in JOINTS]),
                              msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))

    def latest(self):
        with self._lock:
            return self.rows[-1][1] if self.rows else None

    def stamps_since(self, t0):
        with self._lock:
            return [stamp for t, _, stamp in self.rows if t >= t0]


@pytest.fixture(scope="module")
def arm(ros):
    from control_msgs.action import FollowJointTrajectory
    from aastar_ros.node.client import action_client
    from rclpy.parameter import Parameter

    from aastar_ros.node.mock_controller import MockController

    node = MockController(context=ros.context,
                          parameter_overrides=[Parameter("initial_positions", value=list(INITIAL))])
    ros.executor.add_node(node)
    ros.nodes.append(node)
    client = action_client(ros.client_node, FollowJointTrajectory, ACTION)
    assert client.wait_for_server(timeout_sec=10.0), f"{ACTION} did not appear"
    log = StateLog(ros)
    assert wait_for(lambda: log.latest() is not None, 5.0), "no /joint_states"
    return node, client, log


def at_rest(log, q, tol=1e-9):
    return wait_for(lambda: log.latest() is not None and np.max(np.abs(log.latest() - q)) <= tol, 2.0)


def test_it_starts_at_the_initial_positions_and_publishes_at_100_hz(arm):
    node, _, log = arm
    assert node.publish_rate == 100.0
    assert np.allclose(log.latest(), INITIAL, atol=1e-12)
    # The rate of the stamps (the publisher's clock; the receiving side may batch under load).
    t0 = time.monotonic()
    time.sleep(1.0)
    stamps = log.stamps_since(t0)
    # Never faster than the rate; how close it comes on a loaded machine is a measurement, not a test.
    assert 20 <= len(stamps) <= 105, f"{len(stamps)} joint states in 1 s"


def test_a_trajectory_is_followed_as_the_controller_interpolates_and_ends_at_its_last_point(arm):
    from aastar_ros.robot.controller_trajectory import ControllerTrajectory

    node, client, log = arm
    q0 = node.positions()
    # Points in another joint order than the controller's, with velocities: cubic Hermite between them; the
    # first point lies at 0.2 s, so the controller starts from where the arm is.
    order = [5, 4, 3, 2, 1, 0]
    q1 = q0 + np.array([0.2, -0.1, 0.15, 0.3, -0.2, 0.25])
    q2 = q0 + np.array([0.4, -0.3, 0.2, 0.5, -0.1, 0.35])
    v1 = (q2 - q0) / 0.6
    times, pos, vel = [0.2, 0.6], [q1, q2], [v1, np.zeros(6)]
    msg = trajectory_msg([JOINTS[i] for i in order], times, [p[order] for p in pos], [v[order] for v in vel])
    call = ActionCall(client, goal(msg))
    assert call.accepted
    status, result = call.result(10.0)
    from action_msgs.msg import GoalStatus

    assert status == GoalStatus.STATUS_SUCCEEDED and result.error_code == 0, result.error_string
    assert at_rest(log, q2, 0.01), f"/joint_states at {log.latest()}, the last point is {q2}"
    assert np.allclose(node.positions(), q2, atol=1e-12)
    # The feedback's desired states are the robot layer's interpolation at their times.
    expected = ControllerTrajectory(np.array(times), np.array(pos), np.array(vel)).starting_from(q0)
    fb = [f for _, f in call.feedback]
    # Feedback comes at the publish rate; how many arrive on a loaded machine is a measurement, not a test.
    assert len(fb) >= 3, f"{len(fb)} feedback messages in a 0.6 s motion at 100 Hz"
    for f in fb:
        t = f.desired.time_from_start.sec + f.desired.time_from_start.nanosec * 1e-9
        assert list(f.joint_names) == list(JOINTS)
        assert np.allclose(f.desired.positions, expected.sample(t).positions, atol=1e-6)
        assert np.allclose(f.desired.velocities, expected.sample(t).velocities, atol=1e-5)
        assert np.allclose(f.actual.positions, f.desired.positions) and not np.any(f.error.positions)
    # The motion is under way between the points: the cubic from rest reaches q1 at 0.2 s, not before.
    mid = [f for f in fb if 0.05 < f.desired.time_from_start.nanosec * 1e-9 < 0.15]
    assert mid and all(np.all(np.abs(np.array(f.desired.positions) - q0) < np.abs(q1 - q0) + 1e-9) for f in mid)


def test_positions_only_are_followed_linearly(arm):
    node, client, log = arm
    q0 = node.positions()
    q1 = q0 + 0.3
    call = ActionCall(client, goal(trajectory_msg(JOINTS, [0.5], [q1])))
    status, result = call.result(10.0)
    assert result.error_code == 0, result.error_string
    for f in (f for _, f in call.feedback):
        t = f.desired.time_from_start.nanosec * 1e-9
        assert np.allclose(f.desired.positions, q0 + 0.3 * t / 0.5, atol=1e-6)
        assert np.allclose(f.desired.velocities, 0.6, atol=1e-9)
    assert at_rest(log, q1, 0.01)


MOVE_S = 10.0     # s, the move the cancel test interrupts


def test_cancel_mid_motion_holds_where_the_arm_was(arm):
    from action_msgs.msg import GoalStatus

    node, client, log = arm
    q0 = node.positions()
    q1 = q0 - 0.5
    # A long move, so the cancel lands mid-motion however slow the machine is.
    call = ActionCall(client, goal(trajectory_msg(JOINTS, [MOVE_S], [q1])))
    accepted = time.monotonic()             # the motion began between call.sent and now
    time.sleep(0.5)
    sent = call.cancel()
    replied = time.monotonic()              # and it stopped between the cancel's sending and its reply
    status, _ = call.result(5.0)
    assert status == GoalStatus.STATUS_CANCELED
    held = node.positions()
    fraction = (held - q0) / (q1 - q0)      # of the straight move, the same for every joint
    assert np.allclose(fraction, fraction[0], atol=1e-9)
    assert (sent - accepted) / MOVE_S - 0.02 <= fraction[0] <= (replied - call.sent) / MOVE_S + 0.02, \
        f"held at {fraction[0]:.3f} of the move; the cancel left {sent - call.sent:.3f} s after the goal"
    time.sleep(0.3)
    assert np.allclose(node.positions(), held) and np.allclose(log.latest(), held, atol=1e-12)


def test_a_new_goal_replaces_the_running_one(arm):
    from action_msgs.msg import GoalStatus

    node, client, log = arm
    q0 = node.positions()
    first = ActionCall(client, goal(trajectory_msg(JOINTS, [3.0], [q0 + 1.0])))
    time.sleep(0.3)
    target = q0 - 0.1
    second = ActionCall(client, goal(trajectory_msg(JOINTS, [0.4], [target])))
    status, result = first.result(5.0)
    assert status == GoalStatus.STATUS_ABORTED and "preempted" in result.error_string
    assert result.error_code == result.INVALID_GOAL
    status, result = second.result(5.0)
    assert status == GoalStatus.STATUS_SUCCEEDED and result.error_code == 0
    assert at_rest(log, target, 0.01)


@pytest.mark.parametrize("names, times, code, text", [
    (JOINTS[:5] + ("joint_9",), [0.5], "INVALID_JOINTS", "'joint_9' is not a joint of the controller"),
    (JOINTS[:5] + ("joint_1",), [0.5], "INVALID_JOINTS", "'joint_1' is named twice"),
    (JOINTS[:5], [0.5], "INVALID_JOINTS", "lacks the controller joint joint_6"),
    (JOINTS, [0.5, 0.5], "INVALID_GOAL", "not strictly increasing: point 0 at 0.5 s, point 1 at 0.5 s"),
])
def test_a_bad_goal_is_refused_naming_the_fault(arm, names, times, code, text):
    from action_msgs.msg import GoalStatus

    node, client, _ = arm
    q0 = node.positions()
    rows = [q0[: len(names)] for _ in times]
    call = ActionCall(client, goal(trajectory_msg(names, times, rows)))
    status, result = call.result(5.0)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == getattr(result, code) and text in result.error_string, result.error_string
    assert np.allclose(node.positions(), q0)


def test_a_point_of_the_wrong_size_and_a_nan_are_refused(arm):
    node, client, _ = arm
    q0 = node.positions()
    call = ActionCall(client, goal(trajectory_msg(JOINTS, [0.5], [q0[:4]])))
    _, result = call.result(5.0)
    assert result.error_code == result.INVALID_GOAL and "point 0 has 4 positions for 6 joints" in result.error_string
    bad = q0.copy()
    bad[2] = float("nan")
    _, result = ActionCall(client, goal(trajectory_msg(JOINTS, [0.5], [bad]))).result(5.0)
    assert result.error_code == result.INVALID_GOAL and "position of joint_3 is nan" in result.error_string


@pytest.mark.parametrize("signum", ["SIGINT", "SIGTERM"])
def test_the_command_stops_on_a_signal_answering_the_running_goal(ros, signum):
    import os
    import signal
    import subprocess
    import sys

    from action_msgs.msg import GoalStatus
    from control_msgs.action import FollowJointTrajectory
    from aastar_ros.node.client import action_client

    namespace = f"/cmd_{signum.lower()}"
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id))
    proc = subprocess.Popen([sys.executable, "-m", "aastar_ros.cli", "mock-controller", "--publish-rate", "50",
                             "--ros-args", "-r", f"__ns:={namespace}"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        client = action_client(ros.client_node, FollowJointTrajectory,
                              f"{namespace}/joint_trajectory_controller/follow_joint_trajectory")
        assert client.wait_for_server(timeout_sec=15.0), "the command's action did not appear"
        call = ActionCall(client, goal(trajectory_msg(JOINTS, [5.0], [np.full(6, 0.5)])))
        assert call.accepted
        time.sleep(0.2)
        stopped = time.monotonic()
        proc.send_signal(getattr(signal, signum))
        assert proc.wait(timeout=5.0) == 0
        assert time.monotonic() - stopped < 5.0
        status, result = call.result(3.0)
        assert status == GoalStatus.STATUS_ABORTED and "shutting down" in result.error_string
        client.destroy()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_joints_and_initial_positions_come_from_the_parameters_or_the_robot_description(ros):
    from rclpy.parameter import Parameter

    from aastar_ros.node.mock_controller import MockController
    from aastar_ros.robot.model import MANUTEC_URDF

    def build(**params):
        node = MockController(context=ros.context, namespace="/params",
                              parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        try:
            return node.joints, node.positions()
        finally:
            node.destroy_node()

    joints, q = build(robot_description=MANUTEC_URDF.read_text())
    assert joints == JOINTS and np.all(q == 0.0)          # no SRDF given: zeros
    joints, q = build(joints=["joint_3", "joint_1"], initial_positions=[0.5, -0.5])
    assert joints == ("joint_3", "joint_1") and q.tolist() == [0.5, -0.5]
    with pytest.raises(ValueError, match=r"initial_positions must hold 6 finite values \(joint_1, .*got \[0.1\]"):
        build(initial_positions=[0.1])
    with pytest.raises(ValueError, match="publish_rate must be in"):
        build(publish_rate=0.0)
    with pytest.raises(ValueError, match="distinct joints"):
        build(joints=["joint_1", "joint_1"], initial_positions=[0.0, 0.0])
