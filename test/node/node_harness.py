"""Helpers of the node tests: a ROS context per test module (own domain), nodes spun in a thread, service calls,
and the module fixtures several test modules share (a planner of their own, the robot model, a MoveIt cell)."""

from __future__ import annotations

import os
import threading
import time

import pytest
import ros_domains


# Joint names of the manutec r2 in planning order.
JOINTS = tuple(f"joint_{i}" for i in range(1, 7))
# An easy task in the free and table cells (checked valid by test_node_plan).
EASY_START = (0.0, 0.3, 1.2, 0.0, 0.5, 0.0)
EASY_GOAL = (0.6, 0.5, 1.0, 0.0, 0.8, 0.0)


def module_domain_id(module_name: str) -> int:
    """Return a ROS_DOMAIN_ID for one test module: the run's domain plus an offset from the module name (or the
    next domain no other test run holds; test/ros_domains.py)."""
    return ros_domains.claim(module_name)


class RosHarness:
    """A context on its own domain, a multi-threaded executor spinning in a thread, and a client node."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import MultiThreadedExecutor

        assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = MultiThreadedExecutor(num_threads=6, context=self.context)
        self.client_node = rclpy.create_node(f"test_client_{os.getpid()}", context=self.context)
        self.executor.add_node(self.client_node)
        self.nodes = []
        self._kept = []
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def start_planner(self, namespace: str = "", **overrides):
        """Build a PlannerNode in this context (in `namespace`) with parameter overrides and spin it."""
        from rclpy.parameter import Parameter

        from aastar_ros.node.planner_node import PlannerNode

        params = [Parameter(name, value=value) for name, value in overrides.items()]
        node = PlannerNode(context=self.context, parameter_overrides=params, namespace=namespace)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def stop_planner(self, node) -> None:
        self.executor.remove_node(node)
        node.destroy_node()
        self.nodes.remove(node)

    def client(self, srv_type, name: str, timeout: float = 10.0):
        """Create a client and wait for its server; PlanPath and SetObstacles clients wait for an answered probe."""
        from aastar_interfaces.srv import PlanPath, SetObstacles

        from aastar_ros.node.client import connect, obstacles_probe_request

        client = self.client_node.create_client(srv_type, name)
        if srv_type is PlanPath:
            connect(client, timeout)
        elif srv_type is SetObstacles:
            connect(client, timeout, probe=obstacles_probe_request())
        else:
            assert client.wait_for_service(timeout_sec=timeout), f"service {name} did not appear"
        return client

    def keep(self, entity) -> None:
        """Hold a subscription (or client) until close(), instead of destroying it while the executor spins."""
        self._kept.append(entity)

    @staticmethod
    def call(client, request, timeout: float = 30.0):
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), f"no response from {client.srv_name} within {timeout} s"
        return future.result()

    def close(self) -> None:
        import rclpy

        for node in list(self.nodes):
            self.stop_planner(node)
        self.executor.shutdown()
        self.client_node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def planner_fixture(namespace: str, srv_type, service: str):
    """Return a module fixture: a planner in `namespace` on the free cell (timeout 5 s, a matrix file of its own)
    and a client of its service `service` (of type `srv_type`), as (node, client)."""

    @pytest.fixture(scope="module", name="planner")
    def planner(ros, tmp_path_factory):
        node = ros.start_planner(namespace=namespace, scene_file="free.yaml", timeout=5.0,
                                 matrix_file=str(tmp_path_factory.mktemp(namespace) / "matrix.json"))
        return node, ros.client(srv_type, f"/{namespace}/aastar_planner/{service}")

    return planner


def robot_fixture():
    """Return a module fixture: the manutec r2's RobotModel."""

    @pytest.fixture(scope="module", name="robot")
    def robot():
        from aastar_ros.robot.model import RobotModel

        return RobotModel.manutec_r2()

    return robot


TOOL = "load_point"
GROUP = "manipulator"


def moveit_cell_fixture(user_name: str, parameters: dict | None = None):
    """Return a module fixture: the planner as move_group (free cell, learning off, plus `parameters`), the mock
    controller at EASY_START, and a pymoveit2 MoveIt2 on its own node `user_name`, as
    (planner, controller, moveit2, user node)."""

    @pytest.fixture(scope="module", name="cell")
    def cell(ros):
        import rclpy
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.parameter import Parameter

        from aastar_ros.node.mock_controller import MockController
        from aastar_ros.node.pick_place import moveit2_class
        from aastar_ros.node.planner_node import PlannerNode

        controller = MockController(context=ros.context, parameter_overrides=[
            Parameter("initial_positions", value=list(EASY_START))])
        ros.executor.add_node(controller)
        values = {"scene_file": "free.yaml", "learning.enabled": False, **(parameters or {})}
        planner = PlannerNode(context=ros.context, cli_args=["--ros-args", "-r", "__node:=move_group"],
                              parameter_overrides=[Parameter(name, value=value) for name, value in values.items()])
        ros.executor.add_node(planner)
        ros.nodes.append(planner)
        user = rclpy.create_node(user_name, context=ros.context)
        ros.executor.add_node(user)
        moveit2 = moveit2_class()(node=user, joint_names=list(JOINTS), base_link_name="base_link",
                                    end_effector_name=TOOL, group_name=GROUP,
                                    callback_group=ReentrantCallbackGroup())
        assert wait_for(lambda: moveit2.joint_state is not None, timeout=10.0), "no /joint_states reached pymoveit2"
        yield planner, controller, moveit2, user
        ros.executor.remove_node(controller)
        controller.destroy_node()
        ros.executor.remove_node(user)
        user.destroy_node()

    return cell


def arrived(controller, goal, tolerance: float = 0.01, timeout: float = 20.0) -> bool:
    """Wait until the mock controller stands within `tolerance` [rad] of `goal` on every joint."""
    import numpy as np

    return wait_for(lambda: float(np.max(np.abs(controller.positions() - np.asarray(goal)))) < tolerance,
                    timeout=timeout, period=0.05)


def go_home(moveit2, controller) -> None:
    """Bring the robot back to EASY_START through pymoveit2, so each test starts from there."""
    import numpy as np

    if float(np.max(np.abs(controller.positions() - np.asarray(EASY_START)))) < 0.005:
        return
    moveit2.move_to_configuration(list(EASY_START))
    assert moveit2.wait_until_executed(timeout_sec=30.0)
    assert arrived(controller, EASY_START)


def plan_request(start=EASY_START, goal=EASY_GOAL, learn=False, timeout=5.0, names=JOINTS):
    """Build a PlanPath request from joint vectors [rad]."""
    from aastar_interfaces.srv import PlanPath

    from aastar_ros.node.conversions import joint_state

    return PlanPath.Request(start=joint_state(names, start), goal=joint_state(names, goal), learn=learn,
                            timeout=float(timeout))


def wait_for(predicate, timeout: float = 5.0, period: float = 0.02) -> bool:
    """Poll predicate until it is true or timeout [s] passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())


def pose_request(robot, q, frame: str = "load_point", start=EASY_START, timeout: float = 5.0, names=JOINTS,
                 header_frame: str = "base_link", **fields):
    """Build a PlanToPose request for the pose of `frame` at configuration q [rad] (its forward kinematics)."""
    import pinocchio as pin

    from aastar_interfaces.srv import PlanToPose

    from aastar_ros.node.conversions import joint_state

    target = robot.frame_placement(q, frame)
    request = PlanToPose.Request(start=joint_state(names, start) if start is not None else joint_state((), ()),
                                 timeout=float(timeout), **fields)
    request.pose.header.frame_id = header_frame
    p = request.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in target.translation)
    quat = pin.Quaternion(target.rotation)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quat.x, quat.y, quat.z, quat.w
    return request


class ActionCall:
    """One action goal sent through an rclpy ActionClient: its feedback, its status and its result."""

    def __init__(self, client, goal, timeout: float = 10.0):
        self.feedback = []          # (monotonic time, Feedback)
        self.sent = time.monotonic()
        done = threading.Event()
        future = client.send_goal_async(goal, feedback_callback=lambda m: self.feedback.append(
            (time.monotonic(), m.feedback)))
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), "no goal response"
        self.handle = future.result()
        self.accepted = self.handle.accepted
        self._result = None
        self._done = threading.Event()
        if self.accepted:
            self._result_future = self.handle.get_result_async()
            self._result_future.add_done_callback(self._on_result)

    def _on_result(self, future):
        self.finished = time.monotonic()
        self._result = future.result()
        self._done.set()

    def cancel(self, timeout: float = 5.0):
        """Send a cancel request; return the monotonic time it was sent."""
        sent = time.monotonic()
        done = threading.Event()
        future = self.handle.cancel_goal_async()
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), "no cancel response"
        return sent

    def result(self, timeout: float = 60.0):
        """Return (status, result) once the goal has ended."""
        assert self._done.wait(timeout), f"no result within {timeout} s"
        return self._result.status, self._result.result


class LogWatch:
    """Collect the /rosout messages of one node (rcl_interfaces/Log) through a real subscription."""

    def __init__(self, ros, node_name: str):
        from rcl_interfaces.msg import Log
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        self.lines = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        sub = ros.client_node.create_subscription(
            Log, "/rosout", lambda m: self.lines.append((m.level, m.name, m.msg)) if m.name.endswith(node_name)
            else None, qos)
        ros.keep(sub)

    def matching(self, text: str, level: int | None = None):
        return [m for lv, _n, m in list(self.lines) if text in m and (level is None or lv == level)]
