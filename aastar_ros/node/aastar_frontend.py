"""The node's own interfaces (aastar_interfaces, std_srvs): messages in, the pipeline, messages out.

~/plan, ~/plan_to_pose (services and actions), ~/set_obstacles, ~/attach_object and ~/detach_object (attach.py),
~/cartesian_path (cartesian_service.py), ~/reset_matrix, ~/reset_roadmap. Each handler
converts its request into a PlanRequest, lets the node's pipeline plan it and puts the PlanOutcome into its
response; no planning happens here. The path constraints of ~/plan and ~/plan_to_pose (moveit_msgs/Constraints)
are converted by the MoveIt front end's path_requirements (moveit/cartesian.py), the same for both front ends.
"""

from __future__ import annotations

import dataclasses
import time
import traceback

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from std_srvs.srv import Trigger

from aastar_interfaces.action import PlanPath as PlanPathAction
from aastar_interfaces.action import PlanToPose as PlanToPoseAction
from aastar_interfaces.srv import PlanPath, PlanToPose, SetObstacles

from ..pipeline import codes
from ..pipeline.codes import Refused
from ..pipeline.requests import PlanOutcome, PlanRequest, PoseTarget, finite_tolerance
from ..robot.errors import SceneError
from . import conversions
from .jobs import Job
from .moveit.cartesian import path_requirements


class AastarFrontEnd:
    """Serve the aastar_interfaces services and actions of `node` (a PlannerNode) over its pipeline."""

    def __init__(self, node):
        self.node = node
        self.pipeline = node.pipeline
        plan_group, admin_group = node.plan_group, node.admin_group
        # The two plan services on the node's request lane (request_lane.py): a request does not wake the
        # planner node's executor, whose wait set holds every other entity. They answer once the node is whole.
        node.lane.create_service(PlanPath, "~/plan", self._on_plan)
        node.lane.create_service(PlanToPose, "~/plan_to_pose", self._on_plan_to_pose)
        node.create_service(SetObstacles, "~/set_obstacles", self._on_set_obstacles, callback_group=admin_group)
        from .attach import AttachServices

        self.attach = AttachServices(node)    # ~/attach_object, ~/detach_object (carried parts)
        from .cartesian_service import CartesianPathService

        self.cartesian = CartesianPathService(node)    # ~/cartesian_path (straight tool moves)
        node.create_service(Trigger, "~/reset_matrix", self._on_reset_matrix, callback_group=admin_group)
        if self.pipeline.experience is not None:
            node.create_service(Trigger, "~/reset_roadmap", self._on_reset_roadmap, callback_group=admin_group)
        self.action_servers = [
            ActionServer(node, PlanPathAction, "~/plan_path", self._execute_plan_path,
                         goal_callback=lambda goal: node.accept_goal("plan_path"),
                         cancel_callback=lambda handle: CancelResponse.ACCEPT, callback_group=plan_group),
            ActionServer(node, PlanToPoseAction, "~/plan_to_pose", self._execute_plan_to_pose,
                         goal_callback=lambda goal: node.accept_goal("plan_to_pose"),
                         cancel_callback=lambda handle: CancelResponse.ACCEPT, callback_group=plan_group),
        ]

    def destroy(self) -> None:
        for server in self.action_servers:
            server.destroy()

    # -- plans -------------------------------------------------------------------------------------------------------

    def _on_plan(self, request, response):
        return self._serve(Job(self.node.stopping), request, response, pose=False)

    def _on_plan_to_pose(self, request, response):
        return self._serve(Job(self.node.stopping), request, response, pose=True)

    def _execute_plan_path(self, goal_handle):
        return self._execute(goal_handle, PlanPathAction, pose=False)

    def _execute_plan_to_pose(self, goal_handle):
        return self._execute(goal_handle, PlanToPoseAction, pose=True)

    def _execute(self, goal_handle, action_type, pose: bool):
        result = action_type.Result()
        try:
            job = Job(self.node.stopping, goal_handle, action_type.Feedback, self.node.params["feedback_rate"])
            self._serve(job, goal_handle.request, result, pose)
        finally:
            self.node.goal_done()
        if result.error_code == codes.PREEMPTED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.error_code == codes.SUCCESS:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _serve(self, job: Job, request, response, pose: bool):
        began = time.perf_counter()
        outcome = self.pipeline.serve(lambda: self._request(request, pose), job)
        mark = time.perf_counter()
        self._fill(response, outcome, pose)
        outcome.timings["response"] = time.perf_counter() - mark
        self.node.answered(outcome, response.trajectory if outcome.ok else None, began)
        return response

    def _request(self, request, pose: bool) -> PlanRequest:
        """Convert a PlanPath or PlanToPose request; Refused with the fault named."""
        pipeline = self.pipeline
        timeout = pipeline.budget(request.timeout)    # a bad timeout is refused before anything else
        joint_goals, pose_goals = (), ()
        if not pose:
            try:
                joint_goals = (conversions.joint_vector(request.goal, pipeline.names, "goal"),)
            except conversions.ConversionError as exc:
                raise Refused(codes.INVALID_ROBOT_STATE, str(exc)) from None
        else:
            pose_goals = (self._pose_target(request),)
        # moveit_msgs/Constraints, converted as for a MotionPlanRequest (an orientation constraint without a link
        # constrains the tool frame); the pipeline refuses a start outside them.
        tip = (request.tool_frame or pipeline.tool_frame) if pose else pipeline.tool_frame
        path = path_requirements(self.node, request.path_constraints, tip)
        start = self.node.start_from_message(request.start)
        return PlanRequest(start=start, joint_goals=joint_goals, pose_goals=pose_goals, path_constraints=path,
                           timeout=timeout, learn=bool(request.learn))

    def _pose_target(self, request) -> PoseTarget:
        pipeline = self.pipeline
        tool = request.tool_frame or pipeline.tool_frame
        if tool not in pipeline.links:
            raise Refused(codes.INVALID_LINK_NAME, f"tool_frame {tool!r} is not a link of robot "
                                                   f"{pipeline.robot.name!r} (links: {', '.join(pipeline.links)})")
        try:
            target = conversions.pose_to_se3(request.pose.pose)
        except conversions.ConversionError as exc:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"pose: {exc}") from None
        tolerances = {}
        for name in ("position_tolerance", "orientation_tolerance"):
            try:
                tolerances[name] = finite_tolerance(getattr(request, name), name)
            except ValueError as exc:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{exc} (the node's ik.{name})") from None
        frame = self.node.link_frame(request.pose.header.frame_id)
        return PoseTarget(target, tool, frame, **tolerances)

    def _fill(self, response, outcome: PlanOutcome, pose: bool) -> None:
        node = self.node
        response.error_code = outcome.code
        response.message = outcome.message
        if outcome.start is not None:
            response.trajectory_start = conversions.joint_state(self.pipeline.names, outcome.start)
            if outcome.start_stamp is not None:
                response.trajectory_start.header.stamp = outcome.start_stamp
        response.start_source = outcome.start_source
        response.expansions = outcome.expansions
        response.reference_points = outcome.reference_points
        response.validity_checks = outcome.validity_checks
        response.path_points = outcome.path_points
        response.path_cost = outcome.path_cost
        response.epsilon = outcome.epsilon
        response.matrix_used = outcome.matrix_used
        response.answered_by = outcome.answered_by
        response.learning_step = outcome.learning_step
        response.roadmap_nodes, response.roadmap_edges = outcome.roadmap_nodes, outcome.roadmap_edges
        response.planning_time = outcome.planning_time
        if outcome.ok:
            response.trajectory = node.trajectory_msg(outcome.trajectory)
        if pose and outcome.goal is not None:
            response.goal = conversions.joint_state(self.pipeline.names, outcome.goal)
            response.ik_solutions = outcome.ik_solutions
            response.position_error, response.orientation_error = outcome.position_error, outcome.orientation_error

    # -- the scene and the stores ------------------------------------------------------------------------------------

    def _on_set_obstacles(self, request: SetObstacles.Request, response: SetObstacles.Response):
        node = self.node
        try:
            def change(scene):
                new = conversions.scene_from_request(request.names, request.primitives, request.poses,
                                                     scene if request.append else None, request.mesh_names,
                                                     request.meshes, request.mesh_poses, node.mesh_dir)
                return dataclasses.replace(new, attached=scene.attached)   # carried parts stay on their links
            world = self.pipeline.world.update(change)
            added = len(request.names) + len(request.mesh_names)
            response.success = True
            response.message = (f"{len(world.scene.obstacles)} obstacles now "
                                f"({'added' if request.append else 'replaced with'} {added})")
            node.get_logger().info(response.message)
        except (conversions.ConversionError, SceneError, ValueError) as exc:
            response.success = False
            response.message = str(exc)
        except Exception as exc:  # noqa: BLE001 - the service edge
            node.get_logger().error(f"set_obstacles failed unexpectedly: {traceback.format_exc()}")
            response.success = False
            response.message = f"internal error: {type(exc).__name__}: {exc}"
        return response

    def _on_reset_roadmap(self, request: Trigger.Request, response: Trigger.Response):
        node, experience = self.node, self.pipeline.experience
        try:
            if self.pipeline.roadmap_writer is not None:
                self.pipeline.roadmap_writer.drain(5.0)   # the paths answered before the reset go in first
            backup = experience.reset()
            response.success = True
            response.message = (f"roadmap {experience.store.path} emptied"
                                + (f"; the old content is kept as {backup}" if backup else ""))
            node.get_logger().info(response.message)
            node.publish_roadmap()
        except Exception as exc:  # noqa: BLE001 - the service edge
            node.get_logger().error(f"reset_roadmap failed: {traceback.format_exc()}")
            response.success = False
            response.message = f"cannot reset the roadmap {experience.store.path}: {type(exc).__name__}: {exc}"
        return response

    def _on_reset_matrix(self, request: Trigger.Request, response: Trigger.Response):
        node, store = self.node, self.pipeline.store
        try:
            backup = store.reset()
            response.success = True
            response.message = (f"matrix reset to the initial matrix and saved to {store.path}"
                                + (f"; the old file is kept as {backup}" if backup else ""))
            node.get_logger().info(response.message)
        except OSError as exc:
            response.success = False
            response.message = f"cannot reset the matrix file {store.path}: {exc}"
        except Exception as exc:  # noqa: BLE001 - the service edge: an escaping exception would stop the executor
            node.get_logger().error(f"reset_matrix failed unexpectedly: {traceback.format_exc()}")
            response.success = False
            response.message = f"internal error: {type(exc).__name__}: {exc}"
        return response
