"""`aastar mock-controller`: a stand-in for ros2_control's joint_trajectory_controller on a simulated arm.

The node `joint_trajectory_controller` serves `~/follow_joint_trajectory` (control_msgs/FollowJointTrajectory)
and publishes `/joint_states` at `publish_rate`. It follows a goal's trajectory in time as the controller
interpolates it (robot/controller_trajectory.py), the commanded state being the state (a perfect arm): a later
first point starts from where the arm is, a new goal replaces the running one (which is aborted), a cancel
holds the arm where it is. A goal the controller would refuse is aborted with INVALID_JOINTS or INVALID_GOAL and
an error_string naming the fault (the Jazzy controller rejects it and only logs why). See
docs/command_line.md#aastar-mock-controller.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import rclpy
from control_msgs.action import FollowJointTrajectory
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from ..robot.controller_trajectory import ControllerTrajectory, GoalError, check_goal
from ..robot.errors import RobotError
from ..robot.model import MANUTEC_SRDF, RobotModel
from ..robot.srdf import parse_srdf

NODE_NAME = "joint_trajectory_controller"
ACTION_NAME = "~/follow_joint_trajectory"
JOINT_STATES_TOPIC = "/joint_states"

#: The controller's default state publishing rate [Hz].
DEFAULT_PUBLISH_RATE = 100.0

#: How long [s] the goal's thread waits for the action server to mark an accepted cancel before answering it.
CANCEL_SETTLE_S = 1.0

Result = FollowJointTrajectory.Result


@dataclass
class _Run:
    """One goal being followed: its trajectory from time `t0_ns` [node clock] and how it ended."""

    goal_handle: object
    trajectory: ControllerTrajectory
    t0_ns: int
    done: threading.Event = field(default_factory=threading.Event)
    outcome: str = ""          # "succeeded", "canceled", "preempted", "shutdown"


def _point(q, v, a, t_s: float = 0.0) -> JointTrajectoryPoint:
    point = JointTrajectoryPoint(positions=[float(x) for x in q], velocities=[float(x) for x in v],
                                 accelerations=[float(x) for x in a])
    point.time_from_start.sec = int(t_s)
    point.time_from_start.nanosec = int(round((t_s - int(t_s)) * 1e9)) % 1_000_000_000
    return point


class MockController(Node):
    """A simulated arm under a joint_trajectory_controller: its action, its state topic, its interpolation.

    Parameters: joints (default the robot's planned joints), initial_positions [rad] (default the SRDF's home),
    publish_rate [Hz], robot_description / robot_description_semantic (default the bundled manutec r2).
    Raise RobotError or ValueError naming the parameter at fault.
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._configure()
        except Exception:
            Node.destroy_node(self)
            raise

    def _configure(self) -> None:
        text = self._declare("robot_description", "", "URDF text; empty: the bundled manutec r2")
        semantic = self._declare("robot_description_semantic", "",
                                 "SRDF text for the default initial_positions (its 'home'); empty: the bundled one "
                                 "when robot_description is empty")
        robot = RobotModel.from_urdf_string(text) if text else RobotModel.manutec_r2(srdf=False)
        home = {}
        srdf = semantic or ("" if text else MANUTEC_SRDF.read_text())
        if srdf:
            states = parse_srdf(srdf, "robot_description_semantic" if semantic else str(MANUTEC_SRDF)).states
            home = next((s.as_dict() for s in states if s.name == "home"), {})
        joints = self._declare("joints", list(robot.joint_names), "joints the controller commands, in its order")
        if not joints or len(set(joints)) != len(joints):
            raise ValueError(f"parameter joints must name distinct joints, got {list(joints)}")
        self.joints = tuple(joints)
        initial = self._declare("initial_positions", [float(home.get(j, 0.0)) for j in self.joints],
                                "positions [rad] the arm starts at, in joints order (default the SRDF's home)")
        q = np.asarray(initial, dtype=float)
        if q.shape != (len(self.joints),) or not np.all(np.isfinite(q)):
            raise ValueError(f"parameter initial_positions must hold {len(self.joints)} finite values "
                             f"({', '.join(self.joints)}), got {list(initial)}")
        rate = float(self._declare("publish_rate", DEFAULT_PUBLISH_RATE, "rate [Hz] of /joint_states and feedback"))
        if not (math.isfinite(rate) and 0.0 < rate <= 1000.0):
            raise ValueError(f"parameter publish_rate must be in (0, 1000] Hz, got {rate}")
        self.publish_rate = rate
        self._lock = threading.Lock()
        self._q, self._v, self._a = q, np.zeros_like(q), np.zeros_like(q)
        self._run: _Run | None = None
        self._closing = False
        self.goals_received = 0
        self.states_published = 0
        self._state_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, 10)
        self._server = ActionServer(self, FollowJointTrajectory, ACTION_NAME, execute_callback=self._execute,
                                    goal_callback=lambda _goal: GoalResponse.ACCEPT,
                                    cancel_callback=self._on_cancel, callback_group=ReentrantCallbackGroup())
        # A thread of its own rather than an executor timer: the rate holds while the executor is busy.
        self._stop = threading.Event()
        self._loop_thread = threading.Thread(target=self._loop, name="mock_controller_state", daemon=True)
        self._loop_thread.start()
        self.get_logger().info(f"{len(self.joints)} joints ({', '.join(self.joints)}) at "
                               f"{', '.join(f'{x:g}' for x in q)} rad; /joint_states at {rate:g} Hz")

    def _declare(self, name: str, default, description: str):
        return self.declare_parameter(name, default, ParameterDescriptor(description=description)).value

    # -- the arm ---------------------------------------------------------------------------------------------

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def positions(self) -> np.ndarray:
        """Return the arm's current positions [rad] in joints order."""
        with self._lock:
            return self._q.copy()

    def _advance(self, now_ns: int) -> tuple[_Run | None, float]:
        """Move the commanded state to `now_ns` along the running trajectory; end the run at its goal.

        Return the run still going (None if none) and its time [s]. Called with the lock held.
        """
        run = self._run
        if run is None:
            return None, 0.0
        t = (now_ns - run.t0_ns) * 1e-9
        s = run.trajectory.sample(t)
        self._q, self._v, self._a = s.positions, s.velocities, s.accelerations
        if t >= run.trajectory.duration:
            # The last point's time has passed and the arm (a perfect one) is at it.
            self._run = None
            run.outcome = "succeeded"
            run.done.set()
            return None, t
        return run, t

    def _loop(self) -> None:
        """Advance the arm and publish its state every period until close()."""
        period = 1.0 / self.publish_rate
        due = time.monotonic()
        while not self._stop.wait(max(0.0, due - time.monotonic())):
            try:
                self._tick()
            except Exception as exc:  # noqa: BLE001 - the context is shutting down under the loop
                if not self.context.ok():
                    return
                self.get_logger().error(f"state loop: {type(exc).__name__}: {exc}")
            due += period
            if due < time.monotonic() - period:      # fell behind by more than a period: skip, do not burst
                due = time.monotonic()

    def _tick(self) -> None:
        now = self.get_clock().now()
        with self._lock:
            run, t = self._advance(now.nanoseconds)
            q, v, a = self._q, self._v, self._a
        stamp = now.to_msg()
        msg = JointState(name=list(self.joints), position=q.tolist(), velocity=v.tolist())
        msg.header.stamp = stamp
        self._state_pub.publish(msg)
        self.states_published += 1
        if run is not None:
            feedback = FollowJointTrajectory.Feedback(joint_names=list(self.joints), desired=_point(q, v, a, t),
                                                      actual=_point(q, v, a, t),
                                                      error=_point(np.zeros_like(q), np.zeros_like(q),
                                                                   np.zeros_like(q), t))
            feedback.header.stamp = stamp
            try:
                run.goal_handle.publish_feedback(feedback)
            except Exception:  # noqa: BLE001 - the goal ended between the lock and here
                pass

    # -- the action ------------------------------------------------------------------------------------------

    def _execute(self, goal_handle) -> Result:
        """Follow one goal to its end; answer its result (runs on an executor thread for the whole motion)."""
        self.goals_received += 1
        trajectory_msg = goal_handle.request.trajectory
        points = trajectory_msg.points
        try:
            if goal_handle.request.multi_dof_trajectory.points:
                raise GoalError("goal", "multi_dof_trajectory is not supported (the controller has 1-dof joints)")
            trajectory = check_goal(self.joints, trajectory_msg.joint_names,
                                    [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in points],
                                    [p.positions for p in points], [p.velocities for p in points],
                                    [p.accelerations for p in points], [p.effort for p in points])
        except GoalError as exc:
            code = Result.INVALID_JOINTS if exc.kind == "joints" else Result.INVALID_GOAL
            return self._refuse(goal_handle, code, str(exc))
        stamp = trajectory_msg.header.stamp
        now = self._now_ns()
        offset = 0.0
        if stamp.sec or stamp.nanosec:           # a stamp of 0 starts now
            offset = (stamp.sec * 1_000_000_000 + stamp.nanosec - now) * 1e-9
            if offset + trajectory.duration < 0.0:
                return self._refuse(goal_handle, Result.OLD_HEADER_TIMESTAMP,
                                    f"the trajectory starting at header.stamp {stamp.sec}.{stamp.nanosec:09d} "
                                    f"ended {-(offset + trajectory.duration):.3f} s ago")
        with self._lock:
            if self._closing:
                return self._refuse(goal_handle, Result.INVALID_GOAL, "the controller is shutting down")
            self._advance(now)
            old = self._run
            if old is not None:
                old.outcome = "preempted"
                old.done.set()
            run = _Run(goal_handle, trajectory.starting_from(self._q, self._v, self._a, offset), now)
            self._run = run
        self.get_logger().info(f"goal of {len(points)} points, {trajectory.duration:.3f} s"
                               + (" (replaces the running goal)" if old is not None else ""))
        run.done.wait()
        return self._answer(run)

    def _refuse(self, goal_handle, code: int, message: str) -> Result:
        self.get_logger().error(f"goal refused: {message}")
        goal_handle.abort()
        return Result(error_code=code, error_string=message)

    def _answer(self, run: _Run) -> Result:
        handle = run.goal_handle
        if run.outcome == "succeeded":
            handle.succeed()
            return Result(error_code=Result.SUCCESSFUL, error_string="the goal was reached")
        if run.outcome == "canceled":
            # The server marks the goal canceling once the cancel callback has returned; wait for that.
            end = time.monotonic() + CANCEL_SETTLE_S
            while not handle.is_cancel_requested and time.monotonic() < end:
                time.sleep(0.001)
            if handle.is_cancel_requested:
                handle.canceled()
                return Result(error_code=Result.SUCCESSFUL, error_string="canceled: holding position")
        message = {"preempted": "preempted by a new goal",
                   "shutdown": "the controller is shutting down"}.get(run.outcome, "canceled: holding position")
        handle.abort()
        return Result(error_code=Result.INVALID_GOAL, error_string=message)

    def _on_cancel(self, goal_handle) -> CancelResponse:
        """Stop the goal's motion where the arm is now and hold there; the goal's thread answers canceled."""
        with self._lock:
            run = self._run
            if run is not None and run.goal_handle.goal_id.uuid.tobytes() == goal_handle.goal_id.uuid.tobytes():
                self._advance(self._now_ns())
                if self._run is run:
                    self._run = None
                    self._v, self._a = np.zeros_like(self._q), np.zeros_like(self._q)
                    run.outcome = "canceled"
                    run.done.set()
                    self.get_logger().info(f"goal canceled; holding at {', '.join(f'{x:.4f}' for x in self._q)}")
        return CancelResponse.ACCEPT

    def close(self) -> None:
        """End the running goal (aborted) and refuse new ones; call before destroying the node."""
        self._stop.set()
        if self._loop_thread.is_alive() and threading.current_thread() is not self._loop_thread:
            self._loop_thread.join(timeout=1.0)
        with self._lock:
            self._closing = True
            run, self._run = self._run, None
        if run is not None:
            run.outcome = "shutdown"
            run.done.set()

    def destroy_node(self):
        self.close()
        self._server.destroy()
        return super().destroy_node()


# -- the command --------------------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--initial-positions", type=float, nargs="+", default=None, metavar="Q",
                        help="positions [rad] the arm starts at, in joint order (default the SRDF's home)")
    parser.add_argument("--publish-rate", type=float, default=None, metavar="HZ",
                        help=f"rate of /joint_states and feedback [Hz] (default {DEFAULT_PUBLISH_RATE:g})")
    parser.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=None,
                        help="the rest of the line goes to ROS (remaps, parameters: --ros-args -r __ns:=/arm)")


def run(args: argparse.Namespace) -> int:
    overrides = []
    if args.initial_positions is not None:
        overrides.append(Parameter("initial_positions", value=[float(x) for x in args.initial_positions]))
    if args.publish_rate is not None:
        overrides.append(Parameter("publish_rate", value=float(args.publish_rate)))
    ros_args = ["--ros-args", *args.ros_args] if args.ros_args is not None else []
    return main(["aastar mock-controller", *ros_args], overrides)


def main(args=None, parameter_overrides=None) -> int:
    """Run the node until SIGINT or SIGTERM; the running goal is aborted and answered before ROS shuts down."""
    from .ros_env import spin_until_signal

    node, executor, code = spin_until_signal(
        args, lambda: MockController(parameter_overrides=parameter_overrides or []), lambda node: 4,
        (RobotError, ValueError), NODE_NAME)
    if node is not None:
        node.close()
        # Let the aborted goal's result go out (it is sent from a task of the executor).
        end = time.monotonic() + 0.2
        while executor is not None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    if executor is not None:
        executor.shutdown(timeout_sec=0.2)
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
