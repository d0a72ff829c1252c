"""Helpers of the node tests: a ROS context per test module (own domain), nodes spun in a thread, service calls."""

from __future__ import annotations

import os
import threading
import time
import zlib


# Joint names of the manutec r2 in planning order.
JOINTS = tuple(f"joint_{i}" for i in range(1, 7))
# An easy task in the free and table cells (checked valid by test_node_plan).
EASY_START = (0.0, 0.3, 1.2, 0.0, 0.5, 0.0)
EASY_GOAL = (0.6, 0.5, 1.0, 0.0, 0.8, 0.0)


def module_domain_id(module_name: str) -> int:
    """Return a ROS_DOMAIN_ID for one test module: the run's domain plus an offset from the module name."""
    base = int(os.environ.get("ROS_DOMAIN_ID", "10"))
    return (base + zlib.crc32(module_name.encode()) % 37) % 90 + 10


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
