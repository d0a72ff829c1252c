"""moveit_msgs requests into the pipeline's PlanRequest, and the pipeline's answers into moveit_msgs.

What the node cannot meet yet (position constraints on the path, trajectory constraints, visibility constraints,
multi-DOF joints, Cartesian speed limits) is refused with a message naming it, never ignored. Path constraints
(orientation, joint) go into the PlanRequest (moveit/cartesian.py converts them). Attached objects in a start state
hold for that request (scene.py: SceneInterfaces.scene_with_start_state).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from moveit_msgs.msg import MoveItErrorCodes, RobotState, RobotTrajectory

from ...pipeline import codes
from ...pipeline.codes import Refused
from ...pipeline.requests import PlanRequest, PoseTarget
from .. import conversions

#: error_code.source of every answer.
SOURCE = "aastar_planner"

#: The node's own codes (below -99) as the nearest MoveIt code; the message keeps the node's name for it.
_MOVEIT_CODE = {
    codes.INVALID_REQUEST: codes.FAILURE,
    codes.NO_PATH_FOR_MATRIX: codes.PLANNING_FAILED,
    codes.MATRIX_FILE_ERROR: codes.SUCCESS,    # the plan is good; the learned matrix could not be saved
    codes.ROADMAP_FILE_ERROR: codes.SUCCESS,   # the plan is good; the roadmap could not be written
}


def orientation_of(oc, where: str, pose) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Return (rotation, axis tolerances [rad]) of a moveit_msgs/OrientationConstraint whose orientation is in
    `pose` (a geometry_msgs/Pose); Refused (INVALID_GOAL_CONSTRAINTS) naming the field at fault, `where` first."""
    try:
        rotation = conversions.pose_to_se3(pose).rotation
    except conversions.ConversionError as exc:
        raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{where}.orientation: {exc}") from None
    tolerances = (oc.absolute_x_axis_tolerance, oc.absolute_y_axis_tolerance, oc.absolute_z_axis_tolerance)
    if not all(math.isfinite(t) and t > 0 for t in tolerances):
        raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{where}: absolute_x/y/z_axis_tolerance must be finite "
                                                      f"and > 0 rad, got {tolerances}")
    if oc.parameterization not in (oc.XYZ_EULER_ANGLES, oc.ROTATION_VECTOR):
        raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{where}: unknown parameterization {oc.parameterization} "
                                                      "(0 XYZ_EULER_ANGLES, 1 ROTATION_VECTOR)")
    return rotation, tuple(float(t) for t in tolerances)


def error_code(code: int, message: str) -> MoveItErrorCodes:
    """Return MoveItErrorCodes for a pipeline code; the node's own codes are named in the message."""
    moveit = _MOVEIT_CODE.get(code, code)
    if moveit != code:
        message = f"{codes.code_name(code)}: {message}"
    return MoveItErrorCodes(val=int(moveit), message=message, source=SOURCE)


def robot_state(names, q, stamp=None) -> RobotState:
    state = RobotState()
    state.joint_state = conversions.joint_state(names, q)
    if stamp is not None:
        state.joint_state.header.stamp = stamp
    return state


def robot_trajectory(joint_trajectory) -> RobotTrajectory:
    return RobotTrajectory(joint_trajectory=joint_trajectory)


class Planning:
    """Turn MotionPlanRequests into PlanRequests for one node (its robot, groups, frames and planner id)."""

    def __init__(self, node, semantic, start_scene=None):
        self.node = node
        # start_scene(state, q_of, scene) -> scene: a start state's attached objects on a scene (or None: refused)
        self.start_scene = start_scene
        self.names = tuple(node.names)
        self.semantic = semantic
        self.planner_id = node.params["moveit.planner_id"]

    # -- groups and states -------------------------------------------------------------------------------------------

    def plannable_groups(self) -> tuple[str, ...]:
        """Return the SRDF groups that move every planned joint (the ones a request may name)."""
        if self.semantic is None:
            return ()
        links = set(self.node.robot.link_names())
        found = []
        for group in self.semantic.groups:
            joints = set(group.joints)
            if joints and joints == set(self.names):
                found.append(group.name)
            elif not joints and group.chains and group.tip_link in links:
                found.append(group.name)
        return tuple(found)

    def group_tip(self, name: str) -> str:
        """Return the link a group's pose goals place: its chain's tip, else the node's tool frame."""
        if self.semantic is not None and name:
            tip = self.semantic.group(name).tip_link
            if tip:
                return tip
        return self.node.tool_frame

    def check_group(self, name: str) -> str:
        """Return the group name to answer with ('' = the first plannable group); Refused for other groups."""
        groups = self.plannable_groups()
        if not name:
            return groups[0] if groups else ""
        if name not in groups:
            raise Refused(codes.INVALID_GROUP_NAME,
                          f"group_name {name!r} is not a planning group of robot {self.node.robot.name!r} "
                          f"(groups that move its joints: {', '.join(groups) or 'none in the SRDF'})")
        return name

    def start(self, state: RobotState) -> tuple[np.ndarray | None, tuple[tuple[int, float], ...]]:
        """Return (start or None for the current state, patch on the current state) of a RobotState."""
        if len(state.multi_dof_joint_state.joint_names):
            raise Refused(codes.INVALID_ROBOT_STATE, "start_state.multi_dof_joint_state: the robot has no "
                                                     "multi-DOF joints")
        return self.joint_positions(state, "start_state")

    def joint_positions(self, state: RobotState, what: str) -> tuple[np.ndarray | None, tuple[tuple[int, float], ...]]:
        """Return (full vector, ()) for a complete state, (None, patch) for a diff or an empty state."""
        js = state.joint_state
        if len(js.name) != len(js.position):
            raise Refused(codes.INVALID_ROBOT_STATE, f"{what}.joint_state: {len(js.name)} names but "
                                                     f"{len(js.position)} positions")
        patch = {}
        for name, value in zip(js.name, js.position):
            if name not in self.names:
                continue     # other joints of a bigger robot state (grippers, other arms) are not planned
            if not math.isfinite(value):
                raise Refused(codes.INVALID_ROBOT_STATE, f"{what}.joint_state: {name} is {value}")
            if self.names.index(name) in patch:
                raise Refused(codes.INVALID_ROBOT_STATE, f"{what}.joint_state: {name} is given twice")
            patch[self.names.index(name)] = float(value)
        if state.is_diff or not patch:
            return None, tuple(sorted(patch.items()))
        missing = [n for k, n in enumerate(self.names) if k not in patch]
        if missing:
            raise Refused(codes.INVALID_ROBOT_STATE, f"{what}.joint_state lacks {', '.join(missing)} (is_diff is "
                                                     "false: a full state is needed, or set is_diff)")
        return np.array([patch[k] for k in range(len(self.names))]), ()

    # -- goals -------------------------------------------------------------------------------------------------------

    def goals(self, constraint_sets, tip: str) -> tuple[tuple[np.ndarray, ...], tuple[PoseTarget, ...]]:
        """Return the joint goals and pose goals of goal_constraints (any one set satisfied is a goal)."""
        if not constraint_sets:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, "goal_constraints is empty")
        joints, poses = [], []
        for k, c in enumerate(constraint_sets):
            label = f"goal_constraints[{k}]"
            if c.visibility_constraints:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: visibility constraints are not supported")
            has_joint = bool(c.joint_constraints)
            has_pose = bool(c.position_constraints or c.orientation_constraints)
            if has_joint and has_pose:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: joint and pose constraints in one set are "
                                                              "not supported (give them as two sets)")
            if has_joint:
                joints.append(self.joint_goal(c.joint_constraints, label))
            elif has_pose:
                poses.append(self.pose_goal(c, label, tip))
            else:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label} holds no constraint")
        return tuple(joints), tuple(poses)

    def joint_goal(self, constraints, label: str) -> np.ndarray:
        goal = {}
        for c in constraints:
            where = f"{label}.joint_constraints[{c.joint_name!r}]"
            if c.joint_name not in self.names:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{where}: not a joint of robot "
                                                              f"{self.node.robot.name!r} ({', '.join(self.names)})")
            values = (c.position, c.tolerance_above, c.tolerance_below, c.weight)
            if not all(math.isfinite(v) for v in values) or c.tolerance_above < 0 or c.tolerance_below < 0:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{where}: position and tolerances must be finite, "
                                                              f"tolerances >= 0 (got {values[:3]})")
            if c.joint_name in goal:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{where}: the joint is constrained twice")
            goal[c.joint_name] = c.position
        missing = [n for n in self.names if n not in goal]
        if missing:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: no joint constraint for {', '.join(missing)} "
                                                          "(a joint goal constrains every joint of the group)")
        return np.array([goal[n] for n in self.names])

    def pose_goal(self, c, label: str, tip: str) -> PoseTarget:
        """Return the pose target of one link's position (+ orientation) constraint."""
        if len(c.position_constraints) > 1 or len(c.orientation_constraints) > 1:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: one position and one orientation constraint "
                                                          "per set are supported")
        if not c.position_constraints:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: an orientation constraint alone is not "
                                                          "supported; add a position constraint of the same link")
        pc = c.position_constraints[0]
        oc = c.orientation_constraints[0] if c.orientation_constraints else None
        link = pc.link_name or tip
        self.check_link(link, f"{label}.position_constraints[0].link_name")
        if oc is not None and (oc.link_name or tip) != link:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: the position constraint is on {link!r}, the "
                                                          f"orientation constraint on {oc.link_name!r}")
        frame = self.node.link_frame(pc.header.frame_id)
        center, tolerance = self.region(pc.constraint_region, f"{label}.position_constraints[0]")
        offset = np.array([pc.target_point_offset.x, pc.target_point_offset.y, pc.target_point_offset.z])
        if not np.all(np.isfinite(offset)):
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}.position_constraints[0].target_point_offset "
                                                          "is not finite")
        if oc is None:
            if np.any(offset != 0):
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: target_point_offset needs an orientation "
                                                              "constraint of the link")
            return PoseTarget(pin.SE3(np.eye(3), center), link, frame, tolerance, math.pi)
        if self.node.link_frame(oc.header.frame_id) != frame:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}: position and orientation constraints in "
                                                          "different frames are not supported")
        rotation, axes = orientation_of(oc, f"{label}.orientation_constraints[0]", _pose(center, oc.orientation))
        # The IK bounds the rotation angle: the smallest axis tolerance keeps every axis within its own.
        angle = min(min(axes), math.pi)
        # The link's origin goes where the offset point must be, moved back by the offset in the link's axes.
        return PoseTarget(pin.SE3(rotation, center - rotation @ offset), link, frame, tolerance, angle)

    def region(self, volume, label: str) -> tuple[np.ndarray, float]:
        """Return (centre [m], radius [m] that keeps the point inside) of a constraint region."""
        from shape_msgs.msg import SolidPrimitive

        if volume.meshes:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}.constraint_region: mesh regions are not "
                                                          "supported (use a sphere or a box)")
        if len(volume.primitives) != 1 or len(volume.primitive_poses) != 1:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}.constraint_region: one primitive with one pose "
                                                          f"is supported, got {len(volume.primitives)} and "
                                                          f"{len(volume.primitive_poses)}")
        primitive, pose = volume.primitives[0], volume.primitive_poses[0]
        dims = list(primitive.dimensions)
        if primitive.type == SolidPrimitive.SPHERE and len(dims) >= 1:
            radius = dims[0]
        elif primitive.type == SolidPrimitive.BOX and len(dims) >= 3:
            radius = min(dims[:3]) / 2.0
        elif primitive.type == SolidPrimitive.CYLINDER and len(dims) >= 2:
            radius = min(dims[0] / 2.0, dims[1])     # dimensions: height, radius
        else:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}.constraint_region: primitive type "
                                                          f"{primitive.type} with {len(dims)} dimensions is not "
                                                          "supported (a sphere, box or cylinder)")
        center = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
        if not (np.all(np.isfinite(center)) and math.isfinite(radius) and radius > 0):
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"{label}.constraint_region: centre {center.tolist()} and "
                                                          f"size {dims} must be finite, the size > 0")
        return center, float(radius)

    def check_link(self, link: str, what: str) -> None:
        links = self.node.robot.link_names()
        if link not in links:
            raise Refused(codes.INVALID_LINK_NAME, f"{what}: {link!r} is not a link of robot "
                                                   f"{self.node.robot.name!r} ({', '.join(links)})")

    # -- the whole request -------------------------------------------------------------------------------------------

    def plan_request(self, request) -> PlanRequest:
        """Convert a MotionPlanRequest; Refused naming the first field the node cannot meet."""
        pipeline = self.node.pipeline
        timeout = pipeline.budget(request.allowed_planning_time)
        if request.pipeline_id not in ("", "aastar"):
            raise Refused(codes.INVALID_REQUEST, f"pipeline_id {request.pipeline_id!r}: this node runs only the "
                                                 "'aastar' pipeline")
        if request.planner_id not in ("", self.planner_id):
            raise Refused(codes.INVALID_REQUEST, f"planner_id {request.planner_id!r}: this node plans only with "
                                                 f"{self.planner_id!r} (or leave it empty)")
        group = self.check_group(request.group_name)
        if request.num_planning_attempts < 0:
            raise Refused(codes.INVALID_REQUEST, f"num_planning_attempts must be >= 0, got "
                                                 f"{request.num_planning_attempts}")
        for name in ("max_velocity_scaling_factor", "max_acceleration_scaling_factor"):
            value = getattr(request, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise Refused(codes.INVALID_REQUEST, f"{name} must be in [0, 1] (0 = the node's default), got "
                                                     f"{value}")
        from .cartesian import path_requirements     # (it imports this module)

        path = path_requirements(self.node, request.path_constraints, self.group_tip(group))
        if request.trajectory_constraints.constraints:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, "trajectory_constraints are not supported")
        if request.reference_trajectories:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, "reference_trajectories are not supported")
        if request.max_cartesian_speed > 0:
            raise Refused(codes.INVALID_REQUEST, "max_cartesian_speed (a Cartesian speed limit of "
                                                 f"{request.cartesian_speed_limited_link!r}) is not supported")
        joint_goals, pose_goals = self.goals(request.goal_constraints, self.group_tip(group))
        start, patch = self.start(request.start_state)
        return PlanRequest(start=start, start_patch=patch, joint_goals=joint_goals, pose_goals=pose_goals,
                           path_constraints=path, timeout=timeout, velocity_scaling=request.max_velocity_scaling_factor,
                           acceleration_scaling=request.max_acceleration_scaling_factor,
                           scene_change=self.start_attached(request.start_state, start, patch))

    def start_attached(self, state: RobotState, start, patch):
        """Return the scene change of a start state's attached objects for this request (None without any)."""
        if not len(state.attached_collision_objects):
            return None
        if self.start_scene is None:
            raise Refused(codes.INVALID_ROBOT_STATE, "start_state.attached_collision_objects: no planning scene "
                                                     "interfaces to read them with")
        node = self.node

        def q_of():
            if start is not None:
                return np.asarray(start, dtype=float)
            q = np.array(node._current_state(node.params["joint_state_max_age"]).q, dtype=float)
            for index, value in patch:
                q[index] = value
            return q

        def change(scene):
            try:
                return self.start_scene(state, q_of, scene)
            except (Refused, ValueError) as exc:     # MoveIt's code for a start state it cannot read
                raise Refused(codes.INVALID_ROBOT_STATE, f"start_state.attached_collision_objects: {exc}") from None

        return change


def _pose(center, orientation):
    from geometry_msgs.msg import Pose

    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in center)
    pose.orientation = orientation
    return pose
