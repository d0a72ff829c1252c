"""move_group's interfaces, with MoveIt's names relative to the node's namespace, over the node's pipeline.

Run the node as `aastar_planner --ros-args -r __node:=move_group` and MoveIt clients (pymoveit2, MoveItPy, RViz)
find what they look for: plan_kinematic_path, move_action, execute_trajectory, compute_ik, compute_fk,
compute_cartesian_path (cartesian.py),
query_planner_interface, display_planned_path and trajectory_execution_event here; the planning scene's
interfaces in scene.py; trajectories executed through a FollowJointTrajectory controller (node/execution.py).
docs/moveit.md says what the node does with every field and what it refuses.
"""

from __future__ import annotations

import functools
import threading
import time
from dataclasses import replace

from moveit_msgs.action import ExecuteTrajectory, MoveGroup
from moveit_msgs.msg import DisplayTrajectory, PlannerInterfaceDescription
from moveit_msgs.srv import GetMotionPlan, GetPositionFK, GetPositionIK, QueryPlannerInterfaces
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from std_msgs.msg import String

from ...pipeline import codes
from ...pipeline.codes import Refused
from ...robot.srdf import parse_srdf
from ..jobs import Job
from .cartesian import CartesianService
from .kinematics import Kinematics
from .requests import Planning, error_code, robot_state, robot_trajectory


class _MoveJob(Job):
    """A MoveGroup or ExecuteTrajectory goal: its feedback is move_group's state string, sent on change."""

    def __init__(self, stopping, goal_handle, feedback_type):
        super().__init__(stopping, goal_handle)     # no feedback_type: Job's search feedback stays off
        self.state_type = feedback_type
        self.state = None

    def send(self, state: str) -> None:
        if state != self.state:
            self.state = state
            self.goal_handle.publish_feedback(self.state_type(state=state))


class MoveItFrontEnd:
    """Serve move_group's planning, execution and kinematics interfaces for `node` (a PlannerNode)."""

    PIPELINE_ID = "aastar"

    def __init__(self, node, texts):
        from ..execution import TrajectoryExecution
        from .scene import SceneInterfaces

        self.node = node
        self.pipeline = node.pipeline
        urdf_text, srdf_text = texts
        self.semantic = parse_srdf(srdf_text, "robot_description_semantic") if srdf_text else None
        self.planning = Planning(node, self.semantic)
        group = node.plan_group
        self.scene = SceneInterfaces(node)
        self.planning.start_scene = self.scene.scene_with_start_state   # start_state.attached_collision_objects
        self.execution = TrajectoryExecution(node, node.params["controller_action"], group,
                                             start_tolerance=node.params[
                                                 "trajectory_execution.allowed_start_tolerance"],
                                             duration_scaling=node.params[
                                                 "trajectory_execution.allowed_execution_duration_scaling"],
                                             goal_duration_margin=node.params[
                                                 "trajectory_execution.allowed_goal_duration_margin"])
        self.kinematics = Kinematics(node, self.planning)
        self.cartesian = CartesianService(node, self.planning)
        node.create_service(GetMotionPlan, "plan_kinematic_path", self._on_plan, callback_group=group)
        node.create_service(QueryPlannerInterfaces, "query_planner_interface", self._on_query,
                            callback_group=node.admin_group)
        self.display_pub = node.create_publisher(DisplayTrajectory, "display_planned_path", 10)
        node.add_answer_listener(self._display)
        node.create_subscription(String, "trajectory_execution_event", self._on_event, 10,
                                 callback_group=node.admin_group)
        self._executions = 0
        self._lock = threading.Lock()
        self.action_servers = [
            ActionServer(node, MoveGroup, "move_action", self._execute_move, goal_callback=self._accept_move,
                         cancel_callback=lambda handle: CancelResponse.ACCEPT, callback_group=group),
            ActionServer(node, ExecuteTrajectory, "execute_trajectory", self._execute_trajectory,
                         goal_callback=lambda goal: GoalResponse.ACCEPT,
                         cancel_callback=lambda handle: CancelResponse.ACCEPT, callback_group=group),
        ]
        node.get_logger().info(
            f"move_group interfaces: groups {', '.join(self.planning.plannable_groups()) or '(none)'}, planner "
            f"{self.planning.planner_id!r}, controller {node.params['controller_action']}")

    def destroy(self) -> None:
        for server in self.action_servers:
            server.destroy()
        self.execution.destroy()
        self.scene.destroy()

    # -- plan_kinematic_path -----------------------------------------------------------------------------------------

    def plan(self, request, job, scene_change=None, began: float | None = None) -> tuple[object, object]:
        """Plan a MotionPlanRequest (in the world changed by `scene_change` for it alone); return (outcome,
        MotionPlanResponse). began: perf_counter() when the service callback began (the log line's "callback")."""
        from moveit_msgs.msg import MotionPlanResponse

        group = {"name": request.group_name}

        def build():
            plan_request = self.planning.plan_request(request)
            group["name"] = self.planning.check_group(request.group_name)
            own = plan_request.scene_change     # the start state's attached objects, on the goal's diff
            if own is None or scene_change is None:
                return replace(plan_request, scene_change=own or scene_change)
            return replace(plan_request, scene_change=lambda scene: own(scene_change(scene)))

        outcome = self.pipeline.serve(build, job)
        response = MotionPlanResponse()
        response.group_name = group["name"]
        response.planning_time = outcome.planning_time
        response.error_code = error_code(outcome.code, outcome.message)
        if outcome.start is not None:
            response.trajectory_start = robot_state(self.node.names, outcome.start, outcome.start_stamp)
        trajectory = None
        if outcome.ok:
            trajectory = self.node.trajectory_msg(outcome.trajectory)
            response.trajectory = robot_trajectory(trajectory)
        self.node.answered(outcome, trajectory, began)
        return outcome, response

    def _on_plan(self, request, response):
        began = time.perf_counter()
        _, response.motion_plan_response = self.plan(request.motion_plan_request, Job(self.node.stopping),
                                                     began=began)
        return response

    def _on_query(self, request, response):
        response.planner_interfaces = [PlannerInterfaceDescription(
            name="aastar", pipeline_id=self.PIPELINE_ID, planner_ids=[self.planning.planner_id])]
        return response

    def _display(self, outcome, trajectory) -> None:
        """DisplayTrajectory after each plan, for RViz's Trajectory display."""
        if self.display_pub.get_subscription_count() == 0:
            return
        msg = DisplayTrajectory(model_id=self.node.robot.name, trajectory=[robot_trajectory(trajectory)])
        if outcome.start is not None:
            msg.trajectory_start = robot_state(self.node.names, outcome.start)
        self.display_pub.publish(msg)

    # -- move_action -------------------------------------------------------------------------------------------------

    def _accept_move(self, goal) -> GoalResponse:
        return self.node.accept_goal("move_action")

    def _execute_move(self, goal_handle):
        result = MoveGroup.Result()
        try:
            job = _MoveJob(self.node.stopping, goal_handle, MoveGroup.Feedback)
            self._move(goal_handle.request, job, result)
        finally:
            self.node.goal_done()
        self._finish(goal_handle, result.error_code.val)
        return result

    def _move(self, goal, job: _MoveJob, result) -> None:
        options = goal.planning_options
        refused = self._planning_options(options)
        if refused:
            result.error_code = error_code(*refused)
            return
        diff = options.planning_scene_diff
        change = None
        if _has_content(diff):
            # As move_group: the diff holds for this goal's planning only, the world stays as it is.
            change = functools.partial(self.scene.scene_with_diff, diff)
        job.send("PLANNING")
        outcome, response = self.plan(goal.request, job, change)
        result.planning_time = response.planning_time
        result.trajectory_start = response.trajectory_start
        result.planned_trajectory = response.trajectory
        result.error_code = response.error_code
        if not outcome.ok or options.plan_only:
            job.send("IDLE")
            return
        job.send("MONITOR")
        code, message = self.execute(response.trajectory.joint_trajectory, job)
        if code == codes.SUCCESS:
            result.executed_trajectory = response.trajectory
        result.error_code = error_code(code, message)
        job.send("IDLE")

    @staticmethod
    def _planning_options(options) -> tuple[int, str] | None:
        if options.look_around:
            return codes.INVALID_REQUEST, "planning_options.look_around is not supported (the node moves no sensor)"
        if options.replan:
            return codes.INVALID_REQUEST, "planning_options.replan is not supported: plan again from the result"
        return None

    @staticmethod
    def _finish(goal_handle, code: int) -> None:
        if code == codes.PREEMPTED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif code == codes.SUCCESS:
            goal_handle.succeed()
        else:
            goal_handle.abort()

    # -- execution ---------------------------------------------------------------------------------------------------

    def execute(self, trajectory, job) -> tuple[int, str]:
        """Send a JointTrajectory to the controller and wait for it; return (code, message)."""
        with self._lock:
            if self._executions:
                return codes.CONTROL_FAILED, "another trajectory is being executed"
            self._executions += 1
        try:
            started = time.perf_counter()
            outcome = self.execution.execute(trajectory, job.should_stop)
            self.node.get_logger().info(f"execution: {codes.code_name(outcome.code)} after "
                                        f"{time.perf_counter() - started:.2f} s: {outcome.message}")
            return outcome.code, outcome.message
        finally:
            with self._lock:
                self._executions -= 1

    def _execute_trajectory(self, goal_handle):
        result = ExecuteTrajectory.Result()
        job = _MoveJob(self.node.stopping, goal_handle, ExecuteTrajectory.Feedback)
        goal = goal_handle.request
        controller = self.node.params["controller_action"].strip("/").split("/")[0]
        names = [n for n in goal.controller_names if n]
        if names and names != [controller]:
            code, message = codes.CONTROL_FAILED, (f"controller_names {names}: this node executes through "
                                                   f"{controller!r} ({self.node.params['controller_action']})")
        elif len(goal.trajectory.multi_dof_joint_trajectory.joint_names):
            code, message = codes.INVALID_MOTION_PLAN, "multi_dof_joint_trajectory: the robot has no multi-DOF joints"
        else:
            job.send("MONITOR")
            code, message = self.execute(goal.trajectory.joint_trajectory, job)
            job.send("IDLE")
        result.error_code = error_code(code, message)
        self._finish(goal_handle, code)
        return result

    def _on_event(self, msg: String) -> None:
        if msg.data == "stop":
            self.execution.stop()
            self.node.get_logger().info("trajectory_execution_event 'stop': execution stopped")
        else:
            self.node.get_logger().warning(f"trajectory_execution_event {msg.data!r} ignored: only 'stop' is known")


def _has_content(scene) -> bool:
    """True when a PlanningScene diff carries anything to apply."""
    return bool(scene.world.collision_objects or scene.robot_state.attached_collision_objects
                or scene.name or scene.robot_state.joint_state.name or not scene.is_diff and scene.robot_model_name)
