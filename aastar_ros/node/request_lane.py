"""The node's plan services on an executor of their own: a request wakes only a wait set of a few entities.

rclpy's MultiThreadedExecutor rebuilds its wait set from every entity of its nodes in Python each time it wakes,
and a plan request wakes it two or three times (the request, the guard condition when a pool thread takes it and
when the task ends). With the move_group interfaces that was about 1 ms per rebuild, 2.7-3.5 ms of the main
thread's CPU per free-line request, holding the GIL beside the plan (docs/tuning.md, "The node's CPU per request,
by thread"), and a controller's joint states (100 Hz or more) woke it as often, about 3.4 rebuilds a message. The
services asked most (`~/plan`, `~/plan_to_pose`) and the `joint_states` subscription live instead on a second
rclpy node in the same process and context, `<node name>_requests` in the node's namespace, spun by an executor
and thread of its own; everything else (scene, admin, actions, MoveIt's interfaces) stays on the planner node.

The services and the topic keep their names: each is the planner node's own name (`~/plan` of `aastar_planner` is
`/aastar_planner/plan`), resolved with the planner node's remap rules, and created under that absolute name on the
lane's node, which takes no command-line arguments itself (a `__node:=` remap would otherwise rename it too).
The lane's node has no parameter services and no /rosout logger of its own: the planner node's logger writes the
plan lines.
"""

from __future__ import annotations

import threading


class RequestLane:
    """A node and executor beside `owner` (a PlannerNode) for its plan services; call start(), later destroy()."""

    def __init__(self, owner, threads: int):
        import rclpy
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
        from rclpy.executors import MultiThreadedExecutor

        self.owner = owner
        self.node = rclpy.create_node(f"{owner.get_name()}_requests", namespace=owner.get_namespace(),
                                      context=owner.context, use_global_arguments=False,
                                      start_parameter_services=False, enable_rosout=False)
        self.group = ReentrantCallbackGroup()
        self._serial = MutuallyExclusiveCallbackGroup()
        self.executor = MultiThreadedExecutor(num_threads=max(1, int(threads)), context=owner.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="aastar-requests", daemon=True)

    def create_service(self, srv_type, name: str, callback):
        """Serve `name` (as the planner node would resolve it, e.g. `~/plan`) on the lane."""
        return self.node.create_service(srv_type, self.owner.resolve_service_name(name), callback,
                                        callback_group=self.group)

    def create_subscription(self, msg_type, topic: str, callback, qos):
        """Subscribe to `topic` (as the planner node would resolve it) on the lane; its messages one at a time."""
        return self.node.create_subscription(msg_type, self.owner.resolve_topic_name(topic), callback, qos,
                                             callback_group=self._serial)

    def start(self) -> None:
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        from .ros_env import spin_while

        context = self.owner.context
        try:
            spin_while(self.executor, lambda: context.ok() and not self._stop.is_set())
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        except Exception:  # noqa: BLE001 - a context shut down under the spin (rclpy raises several kinds)
            if context.ok() and not self._stop.is_set():
                raise

    def destroy(self, timeout_s: float = 1.0) -> None:
        """Stop the spin (answers in progress finish first, within timeout_s) and destroy the lane's node."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        self.executor.shutdown(timeout_sec=timeout_s)
        self.node.destroy_node()
