"""Calling the planner's services from a program: a spun client node, connect with a probe, call with a deadline.

``wait_for_service`` alone is not enough with Fast DDS: it is true once the server's request reader is
matched, but the server's response writer may not yet have matched the client's response reader, and a
response sent then is dropped, leaving the call waiting for ever. The same happens after a server restart,
while the dead server's endpoints linger in discovery. ``connect`` therefore waits until a harmless probe
(a request with a NaN start, answered at once without planning) comes back; ``connect_action`` does the same
for an action (its goal and result services), with a goal of a NaN timeout. Every helper here expects an
executor spinning the client's node in another thread.
"""

from __future__ import annotations

import math
import threading
import time
from contextlib import contextmanager
from typing import Callable, Sequence

JOINTS = tuple(f"joint_{i}" for i in range(1, 7))


@contextmanager
def spinning_node(name: str, domain_id: int):
    """Yield an rclpy node in its own context on `domain_id`, spun by an executor thread; shut all down after."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        yield node
    finally:
        executor.shutdown()
        # A spin thread still inside rclpy when the interpreter exits aborts the process.
        spinner.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def call(client, request, timeout: float, abort: threading.Event | None = None):
    """Send `request`; return the response, or None when none came within `timeout` [s] (or `abort` was set).

    A request that timed out is removed from the client's pending list, so a late answer is discarded.
    """
    done = threading.Event()
    future = client.call_async(request)
    future.add_done_callback(lambda _: done.set())
    end = time.monotonic() + timeout
    while not done.wait(min(0.05, max(0.0, end - time.monotonic()))):
        if time.monotonic() >= end or (abort is not None and abort.is_set()):
            client.remove_pending_request(future)
            return None
    return future.result()


def probe_request(names: Sequence[str] = JOINTS):
    """A PlanPath request the node refuses at once (NaN start, INVALID_ROBOT_STATE): it changes nothing."""
    from aastar_interfaces.srv import PlanPath

    from .conversions import joint_state

    q = [math.nan] + [0.0] * (len(names) - 1)
    return PlanPath.Request(start=joint_state(names, q), goal=joint_state(names, q), learn=False, timeout=1.0)


def obstacles_probe_request():
    """A SetObstacles request the node refuses at once (a name without a shape): the scene stays as it is."""
    from aastar_interfaces.srv import SetObstacles

    return SetObstacles.Request(names=["probe"], primitives=[], poses=[])


def connect(client, timeout: float = 60.0, alive: Callable[[], str | None] | None = None,
            probe_timeout: float = 2.0, probe=None) -> float:
    """Wait until the server answers a probe through `client`; return the seconds waited.

    Args:
        client: an rclpy client of ~/plan (or of another service, with `probe`).
        timeout: give up after this many seconds [s] (raises TimeoutError).
        alive: optional callable returning None while the server's process lives, or a description of why it
            ended (raised as RuntimeError at once).
        probe_timeout: how long one probe waits for its answer [s] before it is sent again.
        probe: the request to send (default: probe_request(), for ~/plan; obstacles_probe_request() for
            ~/set_obstacles). It must change nothing on the server.
    """
    request = probe_request() if probe is None else probe
    t0 = time.monotonic()
    while True:
        if alive is not None:
            why = alive()
            if why is not None:
                raise RuntimeError(why)
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(f"no answer from {client.srv_name} within {timeout:.0f} s")
        if client.wait_for_service(timeout_sec=0.2) and call(client, request, probe_timeout) is not None:
            return time.monotonic() - t0


def action_client(node, action_type, name: str, **kwargs):
    """Return an rclpy ActionClient that never loses a goal, cancel or result response (ros2/rclpy#1123).

    rclpy's ActionClient sends a request and only then records its sequence number; a response that an executor
    thread takes in between is dropped, and the future never completes (seen here: a goal response lost about
    once in a few hundred goals sent to the node from another process). This client holds a lock from each send
    until it is recorded, and the executor's handling of a response waits for that lock.
    """
    from rclpy.action import ActionClient

    class _Client(ActionClient):
        def __init__(self, *args, **kw):
            self._send_lock = threading.Lock()
            super().__init__(*args, **kw)

        def send_goal_async(self, *args, **kw):
            with self._send_lock:
                return super().send_goal_async(*args, **kw)

        def _cancel_goal_async(self, *args, **kw):
            with self._send_lock:
                return super()._cancel_goal_async(*args, **kw)

        def _get_result_async(self, *args, **kw):
            with self._send_lock:
                return super()._get_result_async(*args, **kw)

        async def execute(self, taken_data):
            with self._send_lock:   # a send in progress records its sequence number first
                pass
            await super().execute(taken_data)

    return _Client(node, action_type, name, **kwargs)


def action_probe_goal(action_type):
    """A goal the node answers at once (NaN timeout: accepted, then aborted with INVALID_REQUEST): it changes nothing."""
    return action_type.Goal(timeout=math.nan)


def connect_action(client, probe_goal, timeout: float = 60.0, probe_timeout: float = 2.0) -> float:
    """Wait until the action server answers `probe_goal` (goal response and result); return the seconds waited.

    client: an rclpy ActionClient; probe_goal: a goal that changes nothing (action_probe_goal). Raises TimeoutError.
    """
    t0 = time.monotonic()
    while True:
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(f"no answer from action {client._action_name} within {timeout:.0f} s")
        if not client.wait_for_server(timeout_sec=0.2):
            continue
        sent = threading.Event()
        future = client.send_goal_async(probe_goal)
        future.add_done_callback(lambda _: sent.set())
        if not sent.wait(probe_timeout):
            continue
        handle = future.result()
        if not handle.accepted:
            return time.monotonic() - t0
        finished = threading.Event()
        handle.get_result_async().add_done_callback(lambda _: finished.set())
        if finished.wait(probe_timeout):
            return time.monotonic() - t0
