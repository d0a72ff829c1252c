"""Execute a joint trajectory through a control_msgs/FollowJointTrajectory controller, as move_group does.

What move_group's trajectory execution manager checks and answers, with MoveIt's codes (pipeline/codes.py):
the trajectory's joints and point sizes (INVALID_MOTION_PLAN), a controller action server to send it to, a
current joint state and the robot at the trajectory's first point within allowed_start_tolerance (else
CONTROL_FAILED, as MoveIt aborts such an execution), then the controller's answer: succeeded -> SUCCESS, canceled
-> PREEMPTED, aborted or rejected -> CONTROL_FAILED with the controller's error_string. An execution lasting longer
than duration * allowed_execution_duration_scaling + allowed_goal_duration_margin is canceled (TIMED_OUT); a stop
(the caller's should_stop, or stop() for trajectory_execution_event "stop") cancels the controller's goal
(PREEMPTED).
"""

from __future__ import annotations

import copy
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory
from rclpy.callback_groups import ReentrantCallbackGroup

from ..pipeline import codes
from ..robot.controller_trajectory import GoalError, check_goal
from .client import action_client

#: A function returning the robot's current joint positions [rad] (in the executor's joint order) and their
#: age [s], or None when no joint state has arrived.
CurrentState = Callable[[], "tuple[Sequence[float], float] | None"]

#: How often [s] a running execution looks at should_stop() and its deadline.
POLL_S = 0.005

#: Names of the controller's error codes, for messages.
_CONTROLLER_CODES = {getattr(FollowJointTrajectory.Result, n): n for n in
                     ("SUCCESSFUL", "INVALID_GOAL", "INVALID_JOINTS", "OLD_HEADER_TIMESTAMP",
                      "PATH_TOLERANCE_VIOLATED", "GOAL_TOLERANCE_VIOLATED")}


@dataclass(frozen=True)
class ExecutionOutcome:
    """How an execution ended: a MoveIt error code (pipeline/codes.py) and a message a person can act on."""

    code: int
    message: str

    @property
    def ok(self) -> bool:
        return self.code == codes.SUCCESS


def cache_state(cache, now_s: Callable[[], float]) -> CurrentState:
    """Return a CurrentState reading a JointStateCache (node/joint_states.py); now_s gives the node clock [s]."""
    from .joint_states import StaleStateError

    def current():
        try:
            state = cache.current(math.inf)
        except StaleStateError:
            return None
        return state.q, now_s() - state.stamp_s

    return current


def _wait(future, timeout: float) -> bool:
    """Wait up to `timeout` [s] for an rclpy future completed by another executor thread."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return done.wait(timeout)


class TrajectoryExecution:
    """Send trajectories to one FollowJointTrajectory action server on behalf of `node`, one at a time.

    controller_action: the action's name (e.g. /joint_trajectory_controller/follow_joint_trajectory).
    callback_group: the group of the action client; it must let the client's responses be handled while
    execute() blocks a thread of a MultiThreadedExecutor (a reentrant group, or any group but the caller's;
    default: a reentrant group of its own). current_state: see CurrentState (default: the node's
    `joint_states` cache). joint_names: the robot's joints, the order of current_state (default: the node's
    `names`). start_tolerance [rad], duration_scaling, goal_duration_margin [s]: MoveIt's
    trajectory_execution parameters; max_state_age [s]: oldest joint state the start is compared with;
    server_timeout [s]: how long to wait for the action server.
    """

    def __init__(self, node, controller_action: str, callback_group=None, current_state: CurrentState | None = None,
                 joint_names: Sequence[str] | None = None, *, start_tolerance: float = 0.01,
                 duration_scaling: float = 1.2, goal_duration_margin: float = 0.5, max_state_age: float = 1.0,
                 server_timeout: float = 1.0):
        if current_state is None:
            current_state = cache_state(node.joint_states, lambda: node.get_clock().now().nanoseconds * 1e-9)
        self.joint_names = tuple(joint_names if joint_names is not None else node.names)
        self.controller_action = controller_action
        self.start_tolerance = float(start_tolerance)
        self.duration_scaling = float(duration_scaling)
        self.goal_duration_margin = float(goal_duration_margin)
        self.max_state_age = float(max_state_age)
        self.server_timeout = float(server_timeout)
        self._node = node
        self._current_state = current_state
        # rclpy's own ActionClient drops a goal or result response an executor thread takes before the request's
        # sequence number is recorded (ros2/rclpy#1123): the goal ran, but the execution answered CONTROL_FAILED
        # ("did not answer the goal") or TIMED_OUT. action_client() records it first.
        self._client = action_client(node, FollowJointTrajectory, controller_action,
                                     callback_group=callback_group or ReentrantCallbackGroup())
        self._lock = threading.Lock()
        self._active = None            # the controller's goal handle while one runs
        self._stop = threading.Event()

    def destroy(self) -> None:
        """Cancel what runs and destroy the action client."""
        self.stop()
        self._client.destroy()

    def stop(self) -> None:
        """Stop the running execution (it answers PREEMPTED): cancel the controller's goal."""
        self._stop.set()
        with self._lock:
            handle = self._active
        if handle is not None:
            handle.cancel_goal_async()

    # -- checks before sending -----------------------------------------------------------------------------------

    def _check(self, trajectory) -> ExecutionOutcome | None:
        points = trajectory.points
        try:
            check_goal(self.joint_names, trajectory.joint_names,
                       [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in points],
                       [p.positions for p in points], [p.velocities for p in points],
                       [p.accelerations for p in points], [p.effort for p in points])
        except GoalError as exc:
            return ExecutionOutcome(codes.INVALID_MOTION_PLAN, f"the trajectory cannot be executed: {exc}")
        if not self._client.wait_for_server(timeout_sec=self.server_timeout):
            return ExecutionOutcome(codes.CONTROL_FAILED, f"no controller serves the action {self.controller_action} "
                                                          f"(waited {self.server_timeout:g} s)")
        try:
            current = self._current_state()
        except Exception as exc:  # noqa: BLE001 - whatever the state source raises is the refusal's reason
            return ExecutionOutcome(codes.CONTROL_FAILED, f"no current joint state to check the start against: {exc}")
        if current is None:
            return ExecutionOutcome(codes.CONTROL_FAILED, "no current joint state to check the start against: no "
                                                          "joint state of every joint received yet")
        q, age = current
        if not age <= self.max_state_age:
            return ExecutionOutcome(codes.CONTROL_FAILED, f"the current joint state is {age:.2f} s old, older than "
                                                          f"{self.max_state_age:g} s: is the controller running?")
        index = {n: i for i, n in enumerate(trajectory.joint_names)}
        first = points[0].positions
        for j, name in enumerate(self.joint_names):
            if name in index and self.start_tolerance > 0:     # 0: not checked, as MoveIt
                start, now = float(first[index[name]]), float(q[j])
                if not abs(start - now) <= self.start_tolerance:
                    return ExecutionOutcome(codes.CONTROL_FAILED,
                                            f"the robot is not at the trajectory's start: {name} is at {now:.4f} rad, "
                                            f"the start at {start:.4f} rad (allowed_start_tolerance "
                                            f"{self.start_tolerance:g} rad)")
        return None

    # -- execution -----------------------------------------------------------------------------------------------

    def execute(self, trajectory, should_stop: Callable[[], bool] = lambda: False,
                feedback: Callable[[str], None] | None = None) -> ExecutionOutcome:
        """Execute a trajectory_msgs/JointTrajectory and return how it ended; block until then.

        Call from an executor thread of a MultiThreadedExecutor (or any thread while the node spins elsewhere).
        should_stop() is polled every POLL_S; feedback(state) hears "MONITOR" once the controller took the goal.
        """
        refused = self._check(trajectory)
        if refused is not None:
            return refused
        goal = FollowJointTrajectory.Goal(trajectory=copy.deepcopy(trajectory))
        goal.trajectory.header.stamp.sec = 0         # start now
        goal.trajectory.header.stamp.nanosec = 0
        points = trajectory.points
        duration = points[-1].time_from_start.sec + points[-1].time_from_start.nanosec * 1e-9
        allowed = duration * self.duration_scaling + self.goal_duration_margin
        self._stop.clear()
        sent = time.monotonic()
        accepted = self._client.send_goal_async(goal)
        if not _wait(accepted, max(1.0, self.server_timeout)):
            return ExecutionOutcome(codes.CONTROL_FAILED, f"the controller {self.controller_action} did not answer "
                                                          "the goal")
        handle = accepted.result()
        if handle is None or not handle.accepted:
            return ExecutionOutcome(codes.CONTROL_FAILED, f"the controller {self.controller_action} rejected the "
                                                          "trajectory")
        with self._lock:
            self._active = handle
        try:
            if feedback is not None:
                feedback("MONITOR")
            result = handle.get_result_async()
            finished = threading.Event()
            result.add_done_callback(lambda _f: finished.set())
            while not finished.wait(POLL_S):
                if should_stop() or self._stop.is_set():
                    self._cancel(handle, result)
                    return ExecutionOutcome(codes.PREEMPTED, f"execution stopped after {time.monotonic() - sent:.2f} "
                                                             f"s: the controller's goal was canceled")
                if time.monotonic() - sent > allowed:
                    self._cancel(handle, result)
                    return ExecutionOutcome(codes.TIMED_OUT, f"the controller took longer than {allowed:.2f} s "
                                                             f"({duration:.2f} s x {self.duration_scaling:g} + "
                                                             f"{self.goal_duration_margin:g} s); its goal was "
                                                             "canceled")
            return self._answer(result.result(), time.monotonic() - sent)
        finally:
            with self._lock:
                self._active = None

    def _cancel(self, handle, result) -> None:
        """Cancel the controller's goal and give its result a moment to arrive."""
        canceled = handle.cancel_goal_async()
        _wait(canceled, 1.0)
        _wait(result, 1.0)

    def _answer(self, response, elapsed: float) -> ExecutionOutcome:
        status, result = response.status, response.result
        said = f"{_CONTROLLER_CODES.get(result.error_code, result.error_code)}" + \
            (f": {result.error_string}" if result.error_string else "")
        if status == GoalStatus.STATUS_SUCCEEDED:
            return ExecutionOutcome(codes.SUCCESS, f"the controller reached the goal in {elapsed:.2f} s")
        if status == GoalStatus.STATUS_CANCELED:
            return ExecutionOutcome(codes.PREEMPTED, f"the controller canceled the goal ({said})")
        if status == GoalStatus.STATUS_ABORTED:
            return ExecutionOutcome(codes.CONTROL_FAILED, f"the controller aborted the goal ({said})")
        return ExecutionOutcome(codes.CONTROL_FAILED, f"the controller ended the goal with status {status} ({said})")
