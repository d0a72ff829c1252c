"""compute_ik and compute_fk (GetPositionIK, GetPositionFK) with MoveIt's meaning, on the node's robot and world."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import PoseStamped
from moveit_msgs.srv import GetPositionFK, GetPositionIK

from ...pipeline import codes
from ...pipeline.codes import Refused
from ...pipeline.requests import PoseTarget
from .. import conversions
from .requests import error_code, robot_state


def pose_msg(placement: pin.SE3):
    """Return a geometry_msgs Pose of an SE3."""
    from geometry_msgs.msg import Pose

    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in placement.translation)
    x, y, z, w = pin.Quaternion(placement.rotation).coeffs()
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = \
        float(x), float(y), float(z), float(w)
    return pose


class Kinematics:
    """Serve compute_ik and compute_fk for `node`; `planning` converts robot states and checks groups and links."""

    def __init__(self, node, planning):
        self.node = node
        self.planning = planning
        node.create_service(GetPositionIK, "compute_ik", self._on_ik, callback_group=node.plan_group)
        node.create_service(GetPositionFK, "compute_fk", self._on_fk, callback_group=node.plan_group)

    def _state(self, state, what: str) -> np.ndarray:
        """Return the full joint vector of a RobotState (missing joints: the current state)."""
        full, patch = self.planning.joint_positions(state, what)
        if full is not None:
            return full
        q = self.node.pipeline.current_state(self.node.pipeline.options.joint_state_max_age).q.copy() \
            if len(patch) < len(self.node.names) else np.zeros(len(self.node.names))
        for index, value in patch:
            q[index] = value
        return q

    def _on_ik(self, request, response):
        ik = request.ik_request
        try:
            group = self.planning.check_group(ik.group_name)
            if len(ik.pose_stamped_vector) > 1 or len(ik.ik_link_names) > 1:
                raise Refused(codes.INVALID_LINK_NAME, "ik for several links at once is not supported")
            if ik.constraints.joint_constraints or ik.constraints.position_constraints \
                    or ik.constraints.orientation_constraints or ik.constraints.visibility_constraints:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, "ik_request.constraints are not supported")
            pose = ik.pose_stamped_vector[0] if ik.pose_stamped_vector else ik.pose_stamped
            link = (ik.ik_link_names[0] if ik.ik_link_names else ik.ik_link_name) or self.planning.group_tip(group)
            self.planning.check_link(link, "ik_request.ik_link_name")
            try:
                placement = conversions.pose_to_se3(pose.pose)
            except conversions.ConversionError as exc:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"ik_request.pose_stamped: {exc}") from None
            frame = self.node.link_frame(pose.header.frame_id)
            seed = self._state(ik.robot_state, "ik_request.robot_state") if len(ik.robot_state.joint_state.name) \
                else None
            timeout = ik.timeout.sec + ik.timeout.nanosec * 1e-9
            q = self.node.pipeline.solve_ik(PoseTarget(placement, link, frame), seed, ik.avoid_collisions, timeout)
            response.solution = robot_state(self.node.names, q)
            response.error_code = error_code(codes.SUCCESS, f"solution for link {link!r}")
        except Refused as refused:
            response.error_code = error_code(refused.code, str(refused))
        except Exception as exc:  # noqa: BLE001 - the service edge
            self.node.get_logger().error(f"compute_ik failed unexpectedly: {type(exc).__name__}: {exc}")
            response.error_code = error_code(codes.FAILURE, f"internal error: {type(exc).__name__}: {exc}")
        return response

    def _on_fk(self, request, response):
        try:
            q = self._state(request.robot_state, "robot_state")
            why = self.node.robot.limit_violation(q)
            if why:
                raise Refused(codes.INVALID_ROBOT_STATE, f"robot_state is outside the joint limits: {why}")
            frame = self.node.link_frame(request.header.frame_id)
            reference = pin.SE3.Identity() if frame is None else self.node.robot.frame_placement(q, frame).inverse()
            poses = []
            for link in request.fk_link_names:
                self.planning.check_link(link, "fk_link_names")
                stamped = PoseStamped()
                stamped.header.frame_id = request.header.frame_id or self.node.params["frame_id"]
                stamped.header.stamp = self.node.get_clock().now().to_msg()
                stamped.pose = pose_msg(reference * self.node.robot.frame_placement(q, link))
                poses.append(stamped)
            response.pose_stamped = poses
            response.fk_link_names = list(request.fk_link_names)
            response.error_code = error_code(codes.SUCCESS, f"{len(poses)} poses")
        except Refused as refused:
            response.error_code = error_code(refused.code, str(refused))
        except Exception as exc:  # noqa: BLE001 - the service edge
            self.node.get_logger().error(f"compute_fk failed unexpectedly: {type(exc).__name__}: {exc}")
            response.error_code = error_code(codes.FAILURE, f"internal error: {type(exc).__name__}: {exc}")
        return response
