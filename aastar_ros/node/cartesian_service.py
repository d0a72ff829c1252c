"""~/cartesian_path (aastar_interfaces/srv/CartesianPath): a straight tool move over the node's pipeline.

The request becomes the pipeline's CartesianRequest (pipeline/cartesian.py does the work) and the outcome the
response; nothing is planned here. docs/ros_interface.md describes the service.
"""

from __future__ import annotations

import math
import time

from aastar_interfaces.srv import CartesianPath

from ..pipeline import codes
from ..pipeline.cartesian import CartesianRequest, serve_cartesian
from ..pipeline.codes import Refused
from ..pipeline.constraints import JointRequirement, OrientationRequirement
from . import conversions
from .jobs import Job


class CartesianPathService:
    """Serve ~/cartesian_path for `node` (a PlannerNode)."""

    def __init__(self, node):
        self.node = node
        node.create_service(CartesianPath, "~/cartesian_path", self._on_request, callback_group=node.plan_group)

    def request(self, req) -> CartesianRequest:
        """Convert a CartesianPath request; Refused naming the fault."""
        node, pipeline = self.node, self.node.pipeline
        link = req.link or pipeline.tool_frame
        if link not in pipeline.links:
            raise Refused(codes.INVALID_LINK_NAME, f"link {link!r} is not a link of robot {pipeline.robot.name!r} "
                                                   f"(links: {', '.join(pipeline.links)})")
        if not req.waypoints:
            raise Refused(codes.INVALID_REQUEST, "waypoints is empty: give at least one pose of the link")
        if not (math.isfinite(req.max_step) and req.max_step > 0):
            raise Refused(codes.INVALID_REQUEST, f"max_step must be a finite step > 0 m, got {req.max_step}")
        frame = node.link_frame(req.frame_id)
        waypoints = []
        for k, pose in enumerate(req.waypoints):
            try:
                waypoints.append(conversions.pose_to_se3(pose))
            except conversions.ConversionError as exc:
                raise Refused(codes.INVALID_REQUEST, f"waypoints[{k}]: {exc}") from None
        constraints = []
        tolerances = tuple(float(t) for t in req.orientation_tolerance)
        if any(t != 0 for t in tolerances):
            label = "orientation constraint"
            if not all(math.isfinite(t) and t > 0 for t in tolerances):
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: orientation_tolerance must be three finite "
                                                              f"angles > 0 rad (or all 0: none), got {tolerances}")
            try:
                rotation = conversions.pose_to_se3(_pose(req.orientation)).rotation
            except conversions.ConversionError as exc:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: {exc}") from None
            constraints.append(OrientationRequirement(req.orientation_link or link, rotation, tolerances,
                                                      int(req.parameterization), frame, label))
        if not (len(req.constrained_joints) == len(req.joint_positions) == len(req.joint_tolerances)):
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"constrained_joints, joint_positions and joint_tolerances "
                                                          f"differ in length ({len(req.constrained_joints)}, "
                                                          f"{len(req.joint_positions)}, {len(req.joint_tolerances)})")
        for name, position, tolerance in zip(req.constrained_joints, req.joint_positions, req.joint_tolerances):
            constraints.append(JointRequirement(name, float(position), float(tolerance), float(tolerance),
                                                f"joint constraint on {name!r}"))
        start = node.start_from_message(req.start)
        return CartesianRequest(
            waypoints=tuple(waypoints), link=link, frame=frame, max_step=float(req.max_step),
            jump_threshold=float(req.jump_threshold), revolute_jump_threshold=float(req.revolute_jump_threshold),
            prismatic_jump_threshold=float(req.prismatic_jump_threshold), avoid_collisions=not req.ignore_collisions,
            path_constraints=tuple(constraints), start=start, velocity_scaling=float(req.velocity_scaling),
            acceleration_scaling=float(req.acceleration_scaling))

    def _on_request(self, req, response):
        began = time.perf_counter()
        outcome = serve_cartesian(self.node.pipeline, lambda: self.request(req), Job(self.node.stopping))
        response.error_code = outcome.code
        response.message = outcome.message
        response.fraction = float(outcome.fraction) if outcome.ok else 0.0
        response.steps = int(outcome.steps)
        response.tool_deviation = float(outcome.tool_deviation)
        response.deviation_bound = float(outcome.deviation_bound)
        response.planning_time = float(outcome.planning_time)
        if outcome.start is not None:
            response.trajectory_start = conversions.joint_state(self.node.names, outcome.start)
        trajectory = None
        if outcome.ok:
            trajectory = response.trajectory = self.node.trajectory_msg(outcome.trajectory)
        self.node.answered(outcome, trajectory, began)
        return response


def _pose(orientation):
    from geometry_msgs.msg import Pose

    return Pose(orientation=orientation)
