"""Planning from the current state: the node's joint_states subscription, its age limit and what it ignores."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from aastar_interfaces.srv import PlanPath
from aastar_ros.node.conversions import joint_state, trajectory_arrays
from node_harness import EASY_GOAL, EASY_START, JOINTS, LogWatch, plan_request, wait_for

R = PlanPath.Response
CURRENT = (0.1, 0.35, 1.15, 0.05, 0.55, 0.02)   # collision-free in the free cell, near EASY_START


@pytest.fixture(scope="module")
def planner(ros, tmp_path_factory):
    """A node in namespace /cell, so its relative joint_states topic is /cell/joint_states."""
    logs = LogWatch(ros, "aastar_planner")
    node = ros.start_planner(namespace="cell", scene_file="free.yaml", timeout=5.0, joint_state_max_age=1.0,
                             matrix_file=str(tmp_path_factory.mktemp("state") / "matrix.json"))
    publisher = ros.client_node.create_publisher(JointState, "/cell/joint_states",
                                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    ros.keep(publisher)
    assert wait_for(lambda: publisher.get_subscription_count() > 0)
    return node, ros.client(PlanPath, "/cell/aastar_planner/plan"), publisher, logs


def _state(ros, q, names=JOINTS, age_s: float = 0.0, extra=()):
    msg = joint_state(list(names) + [n for n, _ in extra], list(q) + [v for _, v in extra])
    stamp = ros.client_node.get_clock().now().nanoseconds - int(age_s * 1e9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp // 10**9, stamp % 10**9
    return msg


def _publish_until_seen(ros, node, publisher, q, expect=None, **kwargs):
    """Publish a joint state until the node holds it (`expect`, in planned order; delivery takes a moment)."""
    msg = _state(ros, q, **kwargs)
    expect = np.asarray(q if expect is None else expect, float)

    def held():
        publisher.publish(msg)
        latest = node.joint_states._latest
        return latest is not None and np.array_equal(latest.q, expect)
    assert wait_for(held, timeout=5.0, period=0.05), "the node never took the published joint state"
    return msg


def _empty_start(goal=EASY_GOAL, **kwargs):
    request = plan_request(goal=goal, **kwargs)
    request.start = JointState()
    return request


def test_no_joint_state_yet_is_robot_state_stale(ros, planner):
    node, client, _publisher, _logs = planner
    response = ros.call(client, _empty_start())
    assert response.error_code == R.ROBOT_STATE_STALE, response.message
    assert "no joint state" in response.message and "none received" in response.message
    assert len(response.trajectory.points) == 0


def test_empty_start_plans_from_the_latest_joint_state(ros, planner):
    node, client, publisher, _logs = planner
    # Joints in another order, a joint that is not planned, as a real robot's joint_states carry them.
    order = list(reversed(JOINTS))
    q = dict(zip(JOINTS, CURRENT))
    msg = _publish_until_seen(ros, node, publisher, [q[n] for n in order], expect=CURRENT, names=order,
                              extra=[("gripper", 0.02)])
    response = ros.call(client, _empty_start())
    assert response.error_code == R.SUCCESS, response.message
    assert response.start_source == "joint_states"
    assert tuple(response.trajectory_start.position) == CURRENT
    assert list(response.trajectory_start.name) == list(JOINTS)
    assert (response.trajectory_start.header.stamp.sec, response.trajectory_start.header.stamp.nanosec) == \
        (msg.header.stamp.sec, msg.header.stamp.nanosec)
    _times, pos, _vel = trajectory_arrays(response.trajectory)
    assert tuple(pos[0]) == CURRENT and tuple(pos[-1]) == EASY_GOAL

    # A request that names its start still plans from it, and says so.
    response = ros.call(client, plan_request())
    assert response.error_code == R.SUCCESS, response.message
    assert response.start_source == "request" and tuple(response.trajectory_start.position) == EASY_START


def test_a_joint_state_older_than_the_limit_is_refused(ros, planner):
    node, client, publisher, _logs = planner
    _publish_until_seen(ros, node, publisher, EASY_START, age_s=3.0)
    response = ros.call(client, _empty_start())
    assert response.error_code == R.ROBOT_STATE_STALE, response.message
    assert "s old" in response.message and "joint_state_max_age 1" in response.message
    assert "waited 1 s" in response.message
    # Fresh again: planned from it.
    _publish_until_seen(ros, node, publisher, CURRENT)
    response = ros.call(client, _empty_start())
    assert response.error_code == R.SUCCESS and tuple(response.trajectory_start.position) == CURRENT


def test_a_request_waits_for_a_joint_state_that_arrives_while_it_is_asked(ros, planner):
    """As move_group, a request without a start waits up to joint_state_wait (1 s) for a current state."""
    node, client, publisher, _logs = planner
    _publish_until_seen(ros, node, publisher, EASY_START, age_s=3.0)   # only a stale one so far
    stop = threading.Event()

    def driver_starts():   # the robot's driver comes up while the request is on its way
        time.sleep(0.2)
        while not stop.is_set():
            publisher.publish(_state(ros, CURRENT))
            time.sleep(0.05)
    thread = threading.Thread(target=driver_starts, daemon=True)
    thread.start()
    try:
        response = ros.call(client, _empty_start())
    finally:
        stop.set()
        thread.join()
    assert response.error_code == R.SUCCESS, response.message
    assert response.start_source == "joint_states" and tuple(response.trajectory_start.position) == CURRENT


def test_an_unstamped_joint_state_ages_from_its_arrival(ros, planner):
    node, client, publisher, _logs = planner
    msg = joint_state(JOINTS, EASY_START)     # header stamp 0, as some drivers send
    assert wait_for(lambda: (publisher.publish(msg), node.joint_states._latest is not None
                             and tuple(node.joint_states._latest.q) == EASY_START)[1], timeout=5.0, period=0.05)
    response = ros.call(client, _empty_start())
    assert response.error_code == R.SUCCESS, response.message
    time.sleep(1.2)
    response = ros.call(client, _empty_start())
    assert response.error_code == R.ROBOT_STATE_STALE, response.message


def test_joint_states_lacking_a_planned_joint_are_ignored_with_a_throttled_warning(ros, planner):
    node, client, publisher, logs = planner
    _publish_until_seen(ros, node, publisher, CURRENT)
    before = node.joint_states.ignored
    partial = _state(ros, EASY_START[:5], names=JOINTS[:5])     # joint_6 missing: a gripper's own publisher
    for _ in range(30):
        publisher.publish(partial)
        time.sleep(0.01)
    assert wait_for(lambda: node.joint_states.ignored >= before + 30, timeout=5.0)
    assert tuple(node.joint_states._latest.q) == CURRENT, "an incomplete joint state must not replace the last one"
    assert wait_for(lambda: logs.matching("ignoring joint states without the planned joint joint_6"), timeout=5.0)
    warnings = logs.matching("ignoring joint states without the planned joint joint_6")
    assert len(warnings) == 1, f"30 messages in 0.3 s must give one warning, got {len(warnings)}"
    # The plan still starts from the complete state received before.
    response = ros.call(client, _empty_start())
    assert response.error_code == R.SUCCESS and tuple(response.trajectory_start.position) == CURRENT


def test_a_request_with_positions_but_no_names_is_refused(ros, planner):
    node, client, _publisher, _logs = planner
    request = _empty_start()
    request.start.position = list(EASY_START)
    response = ros.call(client, request)
    assert response.error_code == R.INVALID_ROBOT_STATE and "no joint names" in response.message
