"""move_group's compute_cartesian_path (GetCartesianPath) and the path constraints of moveit_msgs requests.

Both convert messages only: a GetCartesianPath request becomes the pipeline's CartesianRequest
(pipeline/cartesian.py does the work), moveit_msgs/Constraints the pipeline's path-constraint requirements
(pipeline/constraints.py). Position and visibility constraints on the path are refused by name.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import Pose
from moveit_msgs.srv import GetCartesianPath

from ...pipeline import codes
from ...pipeline.cartesian import CartesianRequest, serve_cartesian
from ...pipeline.codes import Refused
from ...pipeline.constraints import JointRequirement, OrientationRequirement
from .. import conversions
from ..jobs import Job
from .requests import error_code, orientation_of, robot_state, robot_trajectory


def path_requirements(node, constraints, tip: str, label: str = "path_constraints") -> tuple:
    """Return the pipeline's requirements of a moveit_msgs/Constraints on the path; Refused naming the fault."""
    if constraints.position_constraints:
        raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}.position_constraints: position constraints on the "
                                                      "path are not supported (orientation and joint constraints "
                                                      "are)")
    if constraints.visibility_constraints:
        raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}.visibility_constraints are not supported")
    out = []
    for k, c in enumerate(constraints.orientation_constraints):
        where = f"{label}.orientation_constraints[{k}]"
        link = c.link_name or tip
        if link not in node.robot.link_names():
            raise Refused(codes.INVALID_LINK_NAME, f"{where}.link_name: {link!r} is not a link of robot "
                                                   f"{node.robot.name!r} ({', '.join(node.robot.link_names())})")
        frame = node.link_frame(c.header.frame_id)
        rotation, tolerances = orientation_of(c, where, Pose(orientation=c.orientation))
        out.append(OrientationRequirement(link, rotation, tolerances, int(c.parameterization), frame, where))
    for k, c in enumerate(constraints.joint_constraints):
        where = f"{label}.joint_constraints[{k}] ({c.joint_name!r})"
        if c.joint_name not in node.names:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{where}: not a planned joint of robot "
                                                          f"{node.robot.name!r} ({', '.join(node.names)})")
        values = (c.position, c.tolerance_above, c.tolerance_below)
        if not all(math.isfinite(v) for v in values) or not (c.tolerance_above > 0 and c.tolerance_below > 0):
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{where}: position and tolerances must be finite, the "
                                                          f"tolerances > 0, got {tuple(values)}")
        out.append(JointRequirement(c.joint_name, float(c.position), float(c.tolerance_above),
                                    float(c.tolerance_below), where))
    return tuple(out)


class CartesianService:
    """compute_cartesian_path for a MoveItFrontEnd (its node and its Planning)."""

    def __init__(self, node, planning):
        self.node = node
        self.planning = planning
        node.create_service(GetCartesianPath, "compute_cartesian_path", self._on_request,
                            callback_group=node.plan_group)

    def request(self, req) -> CartesianRequest:
        """Convert a GetCartesianPath request; Refused naming the first field the node cannot meet."""
        node, planning = self.node, self.planning
        group = planning.check_group(req.group_name)
        tip = planning.group_tip(group)
        link = req.link_name or tip
        planning.check_link(link, "link_name")
        if req.max_cartesian_speed > 0:
            raise Refused(codes.INVALID_REQUEST, "max_cartesian_speed (a Cartesian speed limit of "
                                                 f"{req.cartesian_speed_limited_link!r}) is not supported")
        for name in ("max_velocity_scaling_factor", "max_acceleration_scaling_factor"):
            value = getattr(req, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise Refused(codes.INVALID_REQUEST, f"{name} must be in [0, 1] (0 = the node's default), got {value}")
        if not req.waypoints:
            raise Refused(codes.INVALID_REQUEST, "waypoints is empty: give at least one pose of the link")
        if not (math.isfinite(req.max_step) and req.max_step > 0):
            raise Refused(codes.INVALID_REQUEST, f"max_step must be a finite step > 0 m, got {req.max_step}")
        for name in ("jump_threshold", "prismatic_jump_threshold", "revolute_jump_threshold"):
            value = getattr(req, name)
            if not (math.isfinite(value) and value >= 0):
                raise Refused(codes.INVALID_REQUEST, f"{name} must be finite and >= 0 (0 = not tested), got {value}")
        frame = node.link_frame(req.header.frame_id)
        waypoints = []
        for k, pose in enumerate(req.waypoints):
            try:
                waypoints.append(conversions.pose_to_se3(pose))
            except conversions.ConversionError as exc:
                raise Refused(codes.INVALID_REQUEST, f"waypoints[{k}]: {exc}") from None
        start, patch = planning.start(req.start_state)
        attached = getattr(planning, "start_attached", None)     # a start state's attached objects, if served
        change = attached(req.start_state, start, patch) if attached is not None else None
        return CartesianRequest(scene_change=change,
            waypoints=tuple(waypoints), link=link, frame=frame, max_step=req.max_step,
            jump_threshold=req.jump_threshold, revolute_jump_threshold=req.revolute_jump_threshold,
            prismatic_jump_threshold=req.prismatic_jump_threshold, avoid_collisions=bool(req.avoid_collisions),
            path_constraints=path_requirements(node, req.path_constraints, tip), start=start, start_patch=patch,
            velocity_scaling=req.max_velocity_scaling_factor, acceleration_scaling=req.max_acceleration_scaling_factor)

    def _on_request(self, req, response):
        outcome = serve_cartesian(self.node.pipeline, lambda: self.request(req), Job(self.node.stopping))
        response.error_code = error_code(outcome.code, outcome.message)
        response.fraction = float(outcome.fraction) if outcome.ok else 0.0
        if outcome.start is not None:
            response.start_state = robot_state(self.node.names, outcome.start, outcome.start_stamp)
        trajectory = None
        if outcome.ok:
            trajectory = self.node.trajectory_msg(outcome.trajectory)
            response.solution = robot_trajectory(trajectory)
        self.node.answered(outcome, trajectory)
        return response
