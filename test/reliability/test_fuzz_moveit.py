"""Fuzz the real node, run as move_group (a child process), over DDS through its MoveIt interfaces.

Hostile plan_kinematic_path requests (malformed goal constraints, unknown joints, links, frames, groups, planners
and pipelines, scaling factors outside [0, 1], path constraints, broken start states), compute_ik requests with
NaN poses and unknown links, execute_trajectory goals that are malformed (no controller runs), and collision
objects (NaN poses, CONE primitives, meshes with bad indices, a mesh of 300,000 triangles) through
apply_planning_scene and the collision_object topic.

Every answer must come within a bound, carry the MoveItErrorCodes value the request's defects call for (any one of
them when it has several; SUCCESS only for a valid request, then re-checked here: the trajectory starts at the
start, keeps the limits and the scene, and reaches a goal set: joints within their tolerances, a link's pose by
forward kinematics within the region and the orientation tolerance), a message and the source "aastar_planner";
the node must stay alive, and a valid request after each storm must still succeed.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros import paths
from aastar_ros.bench.soak import Clients, NodeChild, colliding_configuration
from aastar_ros.node.client import action_client, call, connect
from aastar_ros.pipeline import codes as C
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.trajectory import Trajectory, TrajectoryOptions, verify_trajectory
import ros_domains
from rel_helpers import JOINTS, Oracle

pytest.importorskip("moveit_msgs")

SOURCE = "aastar_planner"
PLANNER_ID = "AAStar"
DEFAULT_TIMEOUT_S = 2.0       # the node's default budget (allowed_planning_time 0)
MAX_TIMEOUT_S = 60.0          # the node's max_timeout default
MARGIN_S = 15.0               # answer deadline beyond the budget: IK, timing, a loaded machine
PLAN_BUDGET_S = 25.0          # wall-clock bound of each storm; examples after it are not sent
IK_BUDGET_S = 12.0
EXECUTE_BUDGET_S = 12.0
SCENE_BUDGET_S = 12.0
MAX_EXAMPLES = 1500
LINKS = ("base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6", "flange", "load_point")
TIP = "load_point"
GROUPS = ("", "manipulator")          # the bundled SRDF's groups that move the six joints
DOC_GROUPS = ("arm",)                 # named by docs/moveit.md; not in the bundled SRDF (either answer is right)
PLANNING_FRAMES = ("", "base_link", "/base_link")
FAILURE = C.FAILURE                   # the node's INVALID_REQUEST, as MoveIt's nearest code
VALID = {C.SUCCESS, C.TIMED_OUT, C.PLANNING_FAILED}
CODE_NAMES = C.NAMES


def _offset() -> int:
    return 52     # past the reliability modules of conftest.py (45..51)


@pytest.fixture(scope="module")
def domain_id():
    """This module's ROS_DOMAIN_ID (10..99), derived from the run's domain like conftest.py's."""
    return ros_domains.claim("test_fuzz_moveit", _offset())


# -- the node and its clients ----------------------------------------------------------------------------------------


class MoveItClients:
    """The MoveIt clients of one client node (spun by Clients' executor)."""

    def __init__(self, clients: Clients):
        from moveit_msgs.action import ExecuteTrajectory
        from moveit_msgs.msg import CollisionObject
        from moveit_msgs.srv import ApplyPlanningScene, GetMotionPlan, GetPlanningScene, GetPositionIK

        node = clients.nodes[0]
        self.node = node
        self.plan = node.create_client(GetMotionPlan, "/plan_kinematic_path")
        self.ik = node.create_client(GetPositionIK, "/compute_ik")
        self.apply = node.create_client(ApplyPlanningScene, "/apply_planning_scene")
        self.get_scene = node.create_client(GetPlanningScene, "/get_planning_scene")
        self.execute = action_client(node, ExecuteTrajectory, "/execute_trajectory")
        self.objects = node.create_publisher(CollisionObject, "/collision_object", 10)


def _plan_probe():
    from moveit_msgs.srv import GetMotionPlan

    request = GetMotionPlan.Request()
    request.motion_plan_request.allowed_planning_time = math.nan    # refused at once, changes nothing
    return request


def _empty_diff():
    """An ApplyPlanningScene request that changes nothing (a full scene, is_diff false, would clear the world)."""
    from moveit_msgs.msg import PlanningScene
    from moveit_msgs.srv import ApplyPlanningScene

    return ApplyPlanningScene.Request(scene=PlanningScene(is_diff=True))


@pytest.fixture(scope="module")
def node(domain_id, work):
    """The node as move_group (a child process, table cell) and a client node with the MoveIt clients."""
    from moveit_msgs.srv import ApplyPlanningScene, GetPlanningScene, GetPositionIK

    # The params file is keyed aastar_planner: under the remap its values do not apply; the node's declared
    # defaults equal them, and what this test needs is passed here.
    child = NodeChild(domain_id, work / "fuzz_moveit_node.log", work / "fuzz_moveit_matrix.json", "table.yaml",
                      DEFAULT_TIMEOUT_S,
                      extra=("-r", "__node:=move_group", "-p", "max_expansions:=4000", "-p", "moveit.enabled:=true",
                             "-p", f"moveit.planner_id:={PLANNER_ID}", "-p", "max_timeout:=60.0"))
    clients = Clients(domain_id, 1, service="/move_group/plan")
    try:
        clients.connect(child)
        m = MoveItClients(clients)
        alive = lambda: None if child.alive() else child.output()[-3000:]  # noqa: E731
        connect(m.plan, 30.0, alive, probe=_plan_probe())
        connect(m.ik, 30.0, alive, probe=GetPositionIK.Request(ik_request=_ik_request(group="no_such_group")))
        connect(m.apply, 30.0, alive, probe=_empty_diff())
        connect(m.get_scene, 30.0, alive, probe=GetPlanningScene.Request())
        assert m.execute.wait_for_server(timeout_sec=30.0)
        yield child, clients, m
    finally:
        clients.close()
        code = child.stop()
        assert code == 0, f"node exit code {code}:\n{child.output()[-3000:]}"


@pytest.fixture(scope="module")
def cell():
    """The oracle of the table cell, its tasks, a colliding configuration and reachable tool poses."""
    oracle = Oracle("table.yaml")
    collision = tuple(colliding_configuration(oracle.robot, oracle.checker, seed=1))
    tasks = load_tasks(paths.config_dir() / "tasks" / "table.yaml").tasks
    rng = np.random.default_rng(5)
    reachable = []
    robot = oracle.robot
    while len(reachable) < 10:
        q = rng.uniform(robot.lower, robot.upper)
        if oracle.margin_checker.is_state_valid(q):
            reachable.append(q)
    return oracle, tasks, collision, reachable


# -- messages --------------------------------------------------------------------------------------------------------


def _pose(position, quaternion):
    from geometry_msgs.msg import Pose

    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in quaternion)
    return pose


def _robot_state(names, values, is_diff=False):
    from moveit_msgs.msg import RobotState

    state = RobotState(is_diff=bool(is_diff))
    state.joint_state.name = list(names)
    state.joint_state.position = [float(v) for v in values]
    return state


def _quaternion_of(rotation):
    import pinocchio as pin

    q = pin.Quaternion(rotation)
    return (q.x, q.y, q.z, q.w)


def _ik_request(group="", link="", frame="base_link", position=(0.5, 0.0, 0.5), quaternion=(0.0, 0.0, 0.0, 1.0),
                state=None, vector=0, links=0, constraint=False, avoid=True):
    from geometry_msgs.msg import PoseStamped
    from moveit_msgs.msg import JointConstraint, PositionIKRequest

    ik = PositionIKRequest(group_name=group, ik_link_name=link, avoid_collisions=bool(avoid))
    ik.pose_stamped = PoseStamped(pose=_pose(position, quaternion))
    ik.pose_stamped.header.frame_id = frame
    ik.pose_stamped_vector = [ik.pose_stamped] * vector
    ik.ik_link_names = [link] * links
    if state is not None:
        ik.robot_state = _robot_state(*state)
    if constraint:
        ik.constraints.joint_constraints = [JointConstraint(joint_name="joint_1", position=0.0)]
    ik.timeout.nanosec = 200_000_000
    return ik


def _finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


def _quaternion_ok(q) -> bool:
    return _finite(q) and math.hypot(*q) > 1e-9


# -- strategies ------------------------------------------------------------------------------------------------------

SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, -0.0, 1e6, -3.5, 3.5]
VALUE = st.one_of(st.floats(-3.0, 3.0), st.sampled_from(SPECIAL))
NAME = st.one_of(st.sampled_from(JOINTS), st.sampled_from(["", "gripper", "joint_0", "joint_7", "Joint_1",
                                                            "joint_1 ", "\u2603", "j" * 200]),
                 st.text(max_size=8))
LINK = st.one_of(st.just(""), st.sampled_from(LINKS), st.sampled_from(["tool0", "world", "load_point/", "LOAD_POINT",
                                                                        "joint_6", "ee_link"]))
FRAME = st.one_of(st.sampled_from(PLANNING_FRAMES), st.sampled_from(LINKS[1:]),
                  st.sampled_from(["map", "world", "odom", "BASE_LINK", "base_link ", "tool0"]))
TOL = st.one_of(st.sampled_from([0.0, 0.01, 0.1, 1e9, -1e-3, -1.0, math.nan, math.inf]), st.floats(0.0, 0.2))
AXIS_TOL = st.one_of(st.sampled_from([0.05, 0.1, math.pi, 0.0, -0.1, math.nan, math.inf, 10.0]), st.floats(0.02, 0.5))
SCALING = st.sampled_from([0.0, 0.1, 0.5, 1.0, 0.25, -0.1, 1.5, -0.0, math.nan, math.inf, 1e-9])
PLAN_TIME = st.sampled_from([0.0, 0.0, 0.5, 1.0, 2.0, 1e-9, -1.0, math.nan, math.inf, 61.0, 1e300])
QUAT_BAD = [(0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (0.0, math.inf, 0.0, 0.0), (1e300, 0, 0, 1e300),
            (5e-324, 0.0, 0.0, 0.0), (3.0, -4.0, 0.0, 12.0)]


@st.composite
def start_states(draw, tasks, collision, robot):
    """(names, values, is_diff, attached, multi_dof) of a start state: valid, or one of MoveIt's ways to break it."""
    kind = draw(st.sampled_from(["task"] * 6 + ["empty", "diff", "mutated", "mutated", "collision", "limit",
                                                 "attached", "multi_dof"]))
    base = draw(st.sampled_from(tasks)).start
    names, values = list(JOINTS), list(base)
    if kind == "collision":
        values = list(collision)
    elif kind == "limit":
        values = list(np.asarray(robot.upper) + 0.3)
    order = draw(st.permutations(range(6)))
    names, values = [names[i] for i in order], [values[i] for i in order]
    is_diff = kind == "diff"
    if kind == "empty":
        names, values = [], []
    if draw(st.booleans()):      # joints of a bigger robot state (a gripper): ignored, even when NaN
        names.append(draw(st.sampled_from(["gripper_joint", "finger", "joint_7"])))
        values.append(draw(VALUE))
    if kind == "mutated":
        for _ in range(draw(st.integers(1, 3))):
            op = draw(st.sampled_from(["value", "drop", "duplicate", "rename", "extra_position", "drop_position"]))
            i = draw(st.integers(0, max(0, len(names) - 1)))
            if op == "value" and values:
                values[min(i, len(values) - 1)] = draw(VALUE)
            elif op == "drop" and names:
                del names[i]
                if i < len(values):
                    del values[i]
            elif op == "duplicate" and names:
                names.append(names[i])
                values.append(draw(VALUE))
            elif op == "rename" and names:
                names[i] = draw(NAME)
            elif op == "extra_position":
                values.append(draw(VALUE))
            elif op == "drop_position" and values:
                values.pop()
    return names, values, is_diff, kind == "attached", kind == "multi_dof"


def start_codes(oracle, start):
    """Return (codes, q) of a start state: its defects (MoveIt's reading, docs/moveit.md), or its joint vector."""
    names, values, is_diff, attached, multi_dof = start
    if attached or multi_dof or len(names) != len(values):
        return {C.INVALID_ROBOT_STATE}, None
    given = {}
    for n, v in zip(names, values):
        if n not in JOINTS:
            continue
        if not math.isfinite(v) or n in given:
            return {C.INVALID_ROBOT_STATE}, None
        given[n] = v
    if is_diff or not given:
        return {C.ROBOT_STATE_STALE}, None          # the current state: nobody publishes joint_states here
    if len(given) < 6:
        return {C.INVALID_ROBOT_STATE}, None
    q = np.array([given[j] for j in JOINTS])
    return set(), q


@st.composite
def joint_set(draw, tasks, collision, robot):
    """One Constraints of joint constraints: a task's goal (or a colliding one, or past a limit), perhaps mutated."""
    kind = draw(st.sampled_from(["task"] * 5 + ["collision", "limit", "mutated", "mutated"]))
    q = list(draw(st.sampled_from(tasks)).goal)
    if kind == "collision":
        q = list(collision)
    elif kind == "limit":
        q = list(np.asarray(robot.lower) - 0.2)
    entries = [[n, v, 1e-3, 1e-3, 1.0] for n, v in zip(JOINTS, q)]
    if draw(st.booleans()):
        tol = draw(st.floats(0.0, 0.05))
        for e in entries:
            e[2] = e[3] = tol
    if kind == "mutated":
        for _ in range(draw(st.integers(1, 3))):
            op = draw(st.sampled_from(["position", "above", "below", "weight", "drop", "duplicate", "rename",
                                       "extra"]))
            i = draw(st.integers(0, max(0, len(entries) - 1)))
            if not entries:
                break
            if op in ("position", "above", "below", "weight"):
                entries[i][{"position": 1, "above": 2, "below": 3, "weight": 4}[op]] = draw(
                    VALUE if op == "position" else TOL)
            elif op == "drop":
                del entries[i]
            elif op == "duplicate":
                entries.append(list(entries[i]))
            elif op == "rename":
                entries[i][0] = draw(NAME)
            elif op == "extra":
                entries.append([draw(NAME), draw(VALUE), 0.0, 0.0, 1.0])
    return ("joint", entries)


@st.composite
def pose_set(draw, reachable, robot):
    """One Constraints of a link's position (+ orientation) constraint, from a reachable pose, perhaps broken."""
    q = draw(st.sampled_from(reachable))
    link = draw(st.one_of(st.just(""), st.just(TIP), LINK))
    target = robot.frame_placement(q, link if link in LINKS else TIP)
    position = tuple(target.translation)
    quaternion = _quaternion_of(target.rotation)
    spec = {
        "link": link,
        "frame": draw(st.one_of(st.sampled_from(PLANNING_FRAMES), FRAME)),
        "region": draw(st.sampled_from(["sphere"] * 4 + ["box", "cylinder", "cone", "mesh", "none", "two",
                                                          "short"])),
        "size": draw(st.one_of(st.sampled_from([0.005, 0.01, 0.02, 0.05]), TOL)),
        "center": position if draw(st.integers(0, 5)) else tuple(draw(st.sampled_from(SPECIAL)) for _ in range(3)),
        "offset": draw(st.sampled_from([(0.0, 0.0, 0.0)] * 4 + [(0.05, 0.0, 0.0), (math.nan, 0.0, 0.0)])),
        "orientation": draw(st.sampled_from(["given"] * 3 + ["none", "bad", "other_link", "other_frame", "alone",
                                             "param"])),
        "quaternion": quaternion,
        "bad_quaternion": draw(st.sampled_from(QUAT_BAD)),
        "axes": tuple(draw(AXIS_TOL) for _ in range(3)) if draw(st.booleans()) else (0.05, 0.05, 0.05),
        "other_frame": draw(st.sampled_from(["link_1", "flange", "map"])),
        "two_positions": draw(st.integers(0, 12)) == 0,
    }
    if spec["frame"].lstrip("/") not in ("", "base_link") and spec["frame"] in LINKS:
        spec["center"] = tuple(np.zeros(3))     # a pose in a link's frame: near that link (reachable or not)
    return ("pose", spec)


def constraints_msg(entry):
    """Return the Constraints message of one generated goal set."""
    from moveit_msgs.msg import (BoundingVolume, Constraints, JointConstraint, OrientationConstraint,
                                 PositionConstraint, VisibilityConstraint)
    from shape_msgs.msg import Mesh, SolidPrimitive

    kind, data = entry
    c = Constraints()
    if kind == "joint":
        c.joint_constraints = [JointConstraint(joint_name=n, position=float(p), tolerance_above=float(a),
                                               tolerance_below=float(b), weight=float(w)) for n, p, a, b, w in data]
        return c
    if kind == "empty":
        return c
    if kind == "mixed":
        c.joint_constraints = [JointConstraint(joint_name="joint_1", position=0.0)]
        kind, data = data
    if kind == "visibility":
        c.visibility_constraints = [VisibilityConstraint()]
        return c
    spec = data
    if spec["orientation"] != "alone":
        pc = PositionConstraint(link_name=spec["link"], weight=1.0)
        pc.header.frame_id = spec["frame"]
        pc.target_point_offset.x, pc.target_point_offset.y, pc.target_point_offset.z = spec["offset"]
        region = BoundingVolume()
        size = spec["size"]
        shape = spec["region"]
        if shape == "sphere":
            region.primitives = [SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[size])]
        elif shape == "box":
            region.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[2 * size, 3 * size, 4 * size])]
        elif shape == "cylinder":
            region.primitives = [SolidPrimitive(type=SolidPrimitive.CYLINDER, dimensions=[2 * size, size])]
        elif shape == "cone":
            region.primitives = [SolidPrimitive(type=SolidPrimitive.CONE, dimensions=[size, size])]
        elif shape == "short":
            region.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[size])]
        elif shape == "two":
            region.primitives = [SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[size])] * 2
        elif shape == "mesh":
            region.meshes = [Mesh()]
        if shape != "none":
            region.primitive_poses = [_pose(spec["center"], (0.0, 0.0, 0.0, 1.0))] * (2 if shape == "two" else 1)
        pc.constraint_region = region
        c.position_constraints = [pc] * (2 if spec["two_positions"] else 1)
    if spec["orientation"] != "none":
        oc = OrientationConstraint(link_name=spec["link"], weight=1.0)
        oc.header.frame_id = spec["frame"]
        q = spec["bad_quaternion"] if spec["orientation"] == "bad" else spec["quaternion"]
        oc.orientation.x, oc.orientation.y, oc.orientation.z, oc.orientation.w = (float(v) for v in q)
        oc.absolute_x_axis_tolerance, oc.absolute_y_axis_tolerance, oc.absolute_z_axis_tolerance = spec["axes"]
        if spec["orientation"] == "other_link":
            oc.link_name = "link_3" if spec["link"] != "link_3" else "flange"
        if spec["orientation"] == "other_frame":
            oc.header.frame_id = spec["other_frame"]
        if spec["orientation"] == "param":
            oc.parameterization = 7
        c.orientation_constraints = [oc]
    return c


def _region_radius(spec) -> float | None:
    """Return the position tolerance a region stands for (docs/moveit.md), None when the region is refused."""
    size, shape = spec["size"], spec["region"]
    radius = {"sphere": size, "box": min(2 * size, 3 * size, 4 * size) / 2.0,
              "cylinder": min(2 * size / 2.0, size)}.get(shape)
    if radius is None or not (math.isfinite(radius) and radius > 0) or not _finite(spec["center"]):
        return None
    return radius


def goal_set_codes(entry, tip=TIP) -> set:
    """Return the codes one goal set's defects call for (empty: a valid set)."""
    kind, data = entry
    if kind in ("empty", "mixed", "visibility"):
        return {C.INVALID_GOAL_CONSTRAINTS}
    if kind == "joint":
        found, seen = set(), set()
        for n, p, a, b, w in data:
            if n not in JOINTS or not _finite((p, a, b, w)) or a < 0 or b < 0 or n in seen:
                found.add(C.INVALID_GOAL_CONSTRAINTS)
            seen.add(n)
        if set(JOINTS) - seen:
            found.add(C.INVALID_GOAL_CONSTRAINTS)
        return found
    spec = data
    found = set()
    o = spec["orientation"]
    link = spec["link"] or tip
    if o == "alone" or spec["two_positions"]:
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if o != "alone" and link not in LINKS:
        found.add(C.INVALID_LINK_NAME)
    frame = spec["frame"].lstrip("/")
    if frame not in ("",) + LINKS:
        found.add(C.FRAME_TRANSFORM_FAILURE)
    if o != "alone" and _region_radius(spec) is None:
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if not _finite(spec["offset"]) or (o == "none" and any(spec["offset"])):
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if o == "other_link":
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if o == "other_frame":
        other = spec["other_frame"]
        found.add(C.FRAME_TRANSFORM_FAILURE if other not in LINKS else C.INVALID_GOAL_CONSTRAINTS)
    if o == "bad" and not _quaternion_ok(spec["bad_quaternion"]):
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if o not in ("none", "alone") and not all(math.isfinite(a) and a > 0 for a in spec["axes"]):
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if o == "param":
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    return found


def plan_codes(oracle, r) -> set:
    """Return the codes a generated request calls for: its defects', else those of a plan."""
    found = set()
    t = r["time"]
    if not math.isfinite(t) or t < 0 or t > MAX_TIMEOUT_S:
        found.add(FAILURE)
    if r["pipeline_id"] not in ("", "aastar") or r["planner_id"] not in ("", PLANNER_ID):
        found.add(FAILURE)
    if r["group"] not in GROUPS + DOC_GROUPS:
        found.add(C.INVALID_GROUP_NAME)
    if r["attempts"] < 0 or r["cartesian_speed"] > 0:
        found.add(FAILURE)
    if not all(math.isfinite(s) and 0.0 <= s <= 1.0 for s in r["scaling"]):
        found.add(FAILURE)
    if r["trajectory_constraint"]:
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if not r["goals"]:
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    for entry in r["goals"]:
        found |= goal_set_codes(entry)
    state, q = start_codes(oracle, r["start"])
    found |= state
    group_doubt = {C.INVALID_GROUP_NAME} if r["group"] in DOC_GROUPS else set()
    if found:
        return found | group_doubt
    robot = oracle.robot
    if robot.limit_violation(q):
        found.add(C.START_STATE_INVALID)
    joint_goals = [np.array([dict((e[0], e[1]) for e in data)[j] for j in JOINTS])
                   for kind, data in r["goals"] if kind == "joint"]
    if any(robot.limit_violation(g) for g in joint_goals):
        found.add(C.GOAL_STATE_INVALID)
    if found:
        return found | group_doubt
    if r["path_constraint"]:     # joint_1 within [-1, 1] rad on the whole path
        if abs(q[0]) > 1.0:
            return {C.START_STATE_VIOLATES_PATH_CONSTRAINTS} | group_doubt
        if any(abs(g[0]) > 1.0 for g in joint_goals):
            return {C.GOAL_VIOLATES_PATH_CONSTRAINTS} | group_doubt
    poses = any(kind == "pose" for kind, _ in r["goals"])
    if not oracle.margin_checker.is_state_valid(q):
        return {C.START_STATE_IN_COLLISION} | group_doubt
    if not poses and not any(oracle.margin_checker.is_state_valid(g) for g in joint_goals):
        return {C.GOAL_IN_COLLISION} | group_doubt
    return VALID | ({C.NO_IK_SOLUTION} if poses else set()) | group_doubt


@st.composite
def plan_requests(draw, tasks, collision, reachable, robot):
    """A generated MotionPlanRequest as a dict of its parts (plan_msg builds the message)."""
    valid_field = st.integers(0, 9).map(lambda k: k < 8)     # most fields valid, so that deeper checks are reached
    n_sets = draw(st.sampled_from([1] * 8 + [0, 2, 3, 40]))
    goal_entry = st.one_of(joint_set(tasks, collision, robot), joint_set(tasks, collision, robot),
                           pose_set(reachable, robot),
                           st.sampled_from([("empty", None), ("visibility", None)]),
                           pose_set(reachable, robot).map(lambda e: ("mixed", e)))
    goals = [draw(goal_entry) for _ in range(min(n_sets, 3))]
    if n_sets == 40:                 # too many sets: copies of one (joint sets only: a pose set is an IK each)
        joint = draw(joint_set(tasks, collision, robot))
        goals = [joint] * 40
    return {
        "start": draw(start_states(tasks, collision, robot)),
        "goals": goals,
        "time": 0.0 if draw(valid_field) else draw(PLAN_TIME),
        "pipeline_id": draw(st.sampled_from(["", "aastar"])) if draw(valid_field) else draw(
            st.sampled_from(["ompl", "pilz_industrial_motion_planner", "AASTAR", " aastar", "chomp"])),
        "planner_id": draw(st.sampled_from(["", PLANNER_ID])) if draw(valid_field) else draw(
            st.sampled_from(["RRTConnect", "RRTConnectkConfigDefault", "aastar", "AAStar ", "PTP"])),
        "group": draw(st.sampled_from(GROUPS)) if draw(valid_field) else draw(
            st.one_of(st.sampled_from(["arm", "tool", "Manipulator", "manipulator ", "panda_arm", "gripper"]),
                      NAME)),
        "attempts": draw(st.sampled_from([0, 1, 5])) if draw(valid_field) else draw(
            st.sampled_from([-1, 1000, -2**31])),
        "scaling": (0.0, 0.0) if draw(valid_field) else (draw(SCALING), draw(SCALING)),
        "path_constraint": draw(st.integers(0, 15)) == 0,
        "trajectory_constraint": draw(st.integers(0, 25)) == 0,
        "cartesian_speed": 0.0 if draw(st.integers(0, 20)) else draw(st.sampled_from([0.5, -1.0, math.nan])),
    }


def plan_msg(r):
    from moveit_msgs.msg import Constraints, JointConstraint, MotionPlanRequest
    from moveit_msgs.srv import GetMotionPlan

    m = MotionPlanRequest(pipeline_id=r["pipeline_id"], planner_id=r["planner_id"], group_name=r["group"],
                          num_planning_attempts=int(r["attempts"]), allowed_planning_time=float(r["time"]),
                          max_velocity_scaling_factor=float(r["scaling"][0]),
                          max_acceleration_scaling_factor=float(r["scaling"][1]),
                          max_cartesian_speed=float(r["cartesian_speed"]))
    names, values, is_diff, attached, multi_dof = r["start"]
    m.start_state = _robot_state(names, values, is_diff)
    if attached:
        from moveit_msgs.msg import AttachedCollisionObject

        m.start_state.attached_collision_objects = [AttachedCollisionObject(link_name=TIP)]
    if multi_dof:
        m.start_state.multi_dof_joint_state.joint_names = ["virtual_joint"]
    m.goal_constraints = [constraints_msg(e) for e in r["goals"]]
    if r["path_constraint"]:
        m.path_constraints.joint_constraints = [JointConstraint(joint_name="joint_1", position=0.0,
                                                                tolerance_above=1.0, tolerance_below=1.0)]
    if r["trajectory_constraint"]:
        m.trajectory_constraints.constraints = [Constraints()]
    return GetMotionPlan.Request(motion_plan_request=m)


def _scaled_limits(oracle, scaling):
    from aastar_ros.robot.trajectory import load_joint_limits

    v = scaling[0] or 0.5
    a = scaling[1] or 0.5
    robot = oracle.robot
    return load_joint_limits(paths.config_dir() / "joint_limits.yaml", robot.joint_names, robot.lower, robot.upper,
                             robot.velocity).scaled(v, a)


def _goal_reached(oracle, r, q_final, q_start) -> str | None:
    """Return None when the last point meets one of the goal sets, else what it misses."""
    from aastar_ros.robot.ik import pose_error
    import pinocchio as pin

    robot = oracle.robot
    misses = []
    for kind, data in r["goals"]:
        if kind == "joint":
            ok = all(p - b - 1e-9 <= q_final[JOINTS.index(n)] <= p + a + 1e-9 for n, p, a, b, _ in data)
            if ok:
                return None
            misses.append(f"joint set {[(n, p) for n, p, *_ in data]}")
        elif kind == "pose":
            spec = data
            link = spec["link"] or TIP
            radius = _region_radius(spec)
            frame = spec["frame"].lstrip("/")
            reference = pin.SE3.Identity() if frame in ("", "base_link") else robot.frame_placement(q_start, frame)
            center = reference.act(np.array(spec["center"], float))
            placement = robot.frame_placement(q_final, link)
            point = placement.act(np.array(spec["offset"], float))
            angle_tol = math.pi if spec["orientation"] == "none" else min(min(spec["axes"]), math.pi)
            distance = float(np.linalg.norm(point - center))
            slack = float(np.linalg.norm(spec["offset"])) * angle_tol
            angle = 0.0
            if spec["orientation"] != "none":
                # The quaternion the request was built with (plan_msg): a "bad" one that is finite and not zero,
                # such as (1e300, 0, 0, 1e300), is a valid orientation and the node plans to it. Normalised with
                # hypot, which does not overflow.
                q = np.array(spec["bad_quaternion"] if spec["orientation"] == "bad" else spec["quaternion"], float)
                q = q / math.hypot(*q)
                rotation = reference.rotation @ pin.Quaternion(q[3], *q[:3]).toRotationMatrix()
                angle = pose_error(placement, pin.SE3(rotation, placement.translation))[1]
            if distance <= radius + slack + 1e-6 and angle <= angle_tol + 1e-6:
                return None
            misses.append(f"pose of {link}: {distance:.4f} m (tolerance {radius}), {angle:.4f} rad ({angle_tol})")
    return "; ".join(misses) or "no goal set"


def _check_answer(error_code, allowed, label):
    assert error_code.val in allowed, (f"{CODE_NAMES.get(error_code.val, error_code.val)} ({error_code.message!r}) "
                                       f"for {label}; expected one of {[CODE_NAMES.get(c, c) for c in allowed]}")
    assert error_code.message, f"an answer without a message for {label}"
    assert error_code.source == SOURCE, (error_code.source, label)


def _valid_plan(tasks, k=0):
    r = {"start": (list(JOINTS), list(tasks[k].start), False, False, False),
         "goals": [("joint", [[n, v, 0.0, 0.0, 1.0] for n, v in zip(JOINTS, tasks[k].goal)])],
         "time": 10.0, "pipeline_id": "", "planner_id": "", "group": "manipulator", "attempts": 1,
         "scaling": (0.0, 0.0), "path_constraint": False, "trajectory_constraint": False, "cartesian_speed": 0.0}
    return r


def _recheck_plan(oracle, r, response) -> str | None:
    """The outside re-check of a successful MotionPlanResponse; None when it passes."""
    from aastar_ros.node.conversions import trajectory_arrays

    msg = response.trajectory.joint_trajectory
    q0 = start_codes(oracle, r["start"])[1]
    if tuple(msg.joint_names) != JOINTS:
        return f"joint names {list(msg.joint_names)}"
    start = response.trajectory_start.joint_state
    if list(start.name) != list(JOINTS) or not np.array_equal(np.array(start.position), q0):
        return f"trajectory_start {list(start.name)} {list(start.position)} is not the start {q0.tolist()}"
    times, positions, velocities = trajectory_arrays(msg)
    if not np.array_equal(positions[0], q0):
        return f"first point {positions[0].tolist()} is not the start {q0.tolist()}"
    report = verify_trajectory(Trajectory(times, positions, velocities), _scaled_limits(oracle, r["scaling"]),
                               oracle.checker, TrajectoryOptions())
    if not report.ok:
        return report.reason
    return _goal_reached(oracle, r, positions[-1], q0)


def _still_plans(child, m, oracle, tasks):
    """After a storm: the node is alive, a valid request still succeeds and passes the re-check; no traceback."""
    assert child.alive(), child.output()[-3000:]
    r = _valid_plan(tasks)
    response = call(m.plan, plan_msg(r), 10.0 + MARGIN_S)
    assert response is not None, "no answer to a valid request after the storm"
    answer = response.motion_plan_response
    _check_answer(answer.error_code, {C.SUCCESS}, "the valid request after the storm")
    assert _recheck_plan(oracle, r, answer) is None
    assert "Traceback" not in child.output(), child.output()[-3000:]


def _summary(counts: Counter) -> str:
    return ", ".join(f"{CODE_NAMES.get(c, c)}: {n}" for c, n in counts.most_common())


# -- plan_kinematic_path ---------------------------------------------------------------------------------------------


def test_hostile_motion_plan_requests_get_moveit_codes_and_successes_pass_the_recheck(node, cell):
    child, _clients, m = node
    oracle, tasks, collision, reachable = cell
    t_end = time.monotonic() + PLAN_BUDGET_S
    tried, codes, rechecked = [0], Counter(), [0]

    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(r=plan_requests(tasks, collision, reachable, oracle.robot))
    def fuzz(r):
        if time.monotonic() > t_end:
            return
        budget = DEFAULT_TIMEOUT_S if r["time"] == 0 else r["time"]
        deadline = (min(budget, 30.0) if math.isfinite(budget) and budget > 0 else 0.0) + MARGIN_S
        sent = time.monotonic()
        response = call(m.plan, plan_msg(r), deadline)
        tried[0] += 1
        assert response is not None, f"no answer within {deadline:.1f} s to {r}; node alive: {child.alive()}"
        assert child.alive(), f"the node died:\n{child.output()[-3000:]}"
        assert time.monotonic() - sent <= deadline
        answer = response.motion_plan_response
        codes[answer.error_code.val] += 1
        _check_answer(answer.error_code, plan_codes(oracle, r), r)
        if answer.error_code.val == C.SUCCESS:
            problem = _recheck_plan(oracle, r, answer)
            assert problem is None, f"the node's trajectory fails the re-check: {problem}; request {r}"
            rechecked[0] += 1
        else:
            assert not answer.trajectory.joint_trajectory.points, f"a trajectory with a failure: {r}"

    fuzz()
    print(f"\nfuzz plan_kinematic_path: {tried[0]} requests, {rechecked[0]} trajectories re-checked; "
          f"{_summary(codes)}")
    assert tried[0] >= 40, f"only {tried[0]} requests in {PLAN_BUDGET_S} s"
    provoked = {C.SUCCESS, FAILURE, C.INVALID_GOAL_CONSTRAINTS, C.INVALID_ROBOT_STATE, C.INVALID_GROUP_NAME,
                C.ROBOT_STATE_STALE}
    assert provoked <= set(codes), f"the storm missed {[CODE_NAMES[c] for c in provoked - set(codes)]}"
    _still_plans(child, m, oracle, tasks)


# -- compute_ik ------------------------------------------------------------------------------------------------------


def ik_codes(oracle, s) -> set:
    found = set()
    if s["group"] not in GROUPS + DOC_GROUPS:
        found.add(C.INVALID_GROUP_NAME)
    if s["vector"] > 1 or s["links"] > 1:
        found.add(C.INVALID_LINK_NAME)
    if s["constraint"]:
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if (s["link"] or TIP) not in LINKS:
        found.add(C.INVALID_LINK_NAME)
    if not _finite(s["position"]) or not _quaternion_ok(s["quaternion"]):
        found.add(C.INVALID_GOAL_CONSTRAINTS)
    if s["frame"].lstrip("/") not in ("",) + LINKS:
        found.add(C.FRAME_TRANSFORM_FAILURE)
    if s["state"] is not None and s["state"][0]:
        names, values, is_diff = s["state"]
        state, _ = start_codes(oracle, (names, values, is_diff, False, False))
        complete = is_diff and len({n for n in names if n in JOINTS}) == 6
        if state and not (complete and state == {C.ROBOT_STATE_STALE}):
            found |= state
    doubt = {C.INVALID_GROUP_NAME} if s["group"] in DOC_GROUPS else set()
    return (found | doubt) if found else ({C.SUCCESS, C.NO_IK_SOLUTION} | doubt)


def test_hostile_ik_requests_get_moveit_codes_and_solutions_reach_the_pose(node, cell):
    import pinocchio as pin

    from aastar_ros.robot.ik import pose_error
    from moveit_msgs.srv import GetPositionIK

    child, _clients, m = node
    oracle, tasks, collision, reachable = cell
    robot = oracle.robot
    t_end = time.monotonic() + IK_BUDGET_S
    tried, codes, reached = [0], Counter(), [0]

    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(base=st.sampled_from(reachable), link=st.one_of(st.just(""), LINK),
           frame=st.one_of(st.sampled_from(PLANNING_FRAMES), FRAME),
           position=st.one_of(st.none(), st.none(), st.tuples(*[st.sampled_from(SPECIAL)] * 3)),
           quaternion=st.one_of(st.none(), st.none(), st.sampled_from(QUAT_BAD)),
           group=st.one_of(st.sampled_from(GROUPS), st.sampled_from(GROUPS),
                           st.sampled_from(["arm", "tool", "panda_arm", "Manipulator"])),
           vector=st.sampled_from([0, 0, 0, 1, 2]), links=st.sampled_from([0, 0, 0, 1, 3]),
           constraint=st.integers(0, 9).map(lambda k: k == 0),
           state=st.one_of(st.none(), st.none(), start_states(tasks, collision, robot).map(lambda s: s[:3])),
           avoid=st.booleans())
    def fuzz(base, link, frame, position, quaternion, group, vector, links, constraint, state, avoid):
        if time.monotonic() > t_end:
            return
        target = robot.frame_placement(base, link if link in LINKS else TIP)
        s = {"link": link, "frame": frame, "group": group, "vector": vector, "links": links,
             "constraint": constraint, "state": state,
             "position": tuple(target.translation) if position is None else position,
             "quaternion": _quaternion_of(target.rotation) if quaternion is None else quaternion}
        request = GetPositionIK.Request(ik_request=_ik_request(
            group, link, frame, s["position"], s["quaternion"], state, vector, links, constraint, avoid))
        response = call(m.ik, request, MARGIN_S)
        tried[0] += 1
        assert response is not None, f"no answer within {MARGIN_S} s to {s}; alive: {child.alive()}"
        assert child.alive(), child.output()[-3000:]
        codes[response.error_code.val] += 1
        _check_answer(response.error_code, ik_codes(oracle, s), s)
        if response.error_code.val != C.SUCCESS:
            return
        solution = response.solution.joint_state
        assert list(solution.name) == list(JOINTS)
        q = np.array(solution.position)
        assert robot.limit_violation(q) is None, (q, s)
        if avoid:
            assert oracle.checker.is_state_valid(q), f"a solution in collision with avoid_collisions: {s}"
        tool = (link or TIP)
        goal = pin.SE3(pin.Quaternion(*(np.array([s["quaternion"][3], *s["quaternion"][:3]]) /
                                        math.hypot(*s["quaternion"]))).toRotationMatrix(), np.array(s["position"]))
        link_frame = frame.lstrip("/")
        if link_frame not in ("", "base_link"):
            if state is None or start_codes(oracle, (*state, False, False))[1] is None:
                return            # the frame is taken at the node's seed: not known here
            goal = robot.frame_placement(start_codes(oracle, (*state, False, False))[1], link_frame) * goal
        distance, angle = pose_error(robot.frame_placement(q, tool), goal)
        assert distance <= 1e-3 + 1e-9 and angle <= 1e-2 + 1e-9, (distance, angle, s)
        reached[0] += 1

    fuzz()
    print(f"\nfuzz compute_ik: {tried[0]} requests, {reached[0]} solutions re-checked; {_summary(codes)}")
    assert tried[0] >= 30
    provoked = {C.SUCCESS, C.INVALID_GOAL_CONSTRAINTS, C.INVALID_LINK_NAME, C.FRAME_TRANSFORM_FAILURE,
                C.INVALID_GROUP_NAME}
    assert provoked <= set(codes), f"the storm missed {[CODE_NAMES[c] for c in provoked - set(codes)]}"
    _still_plans(child, m, oracle, tasks)


# -- execute_trajectory ----------------------------------------------------------------------------------------------


class _Goal:
    """One action goal: sent, waited for; acceptance, status and result kept."""

    def __init__(self, action, goal):
        self.done = threading.Event()
        self.accepted = self.status = self.result = None
        self._response = threading.Event()
        action.send_goal_async(goal).add_done_callback(self._on_response)

    def _on_response(self, future):
        handle = future.result()
        self.accepted = handle.accepted
        self._response.set()
        if handle.accepted:
            handle.get_result_async().add_done_callback(self._on_result)
        else:
            self.done.set()

    def _on_result(self, future):
        self.status, self.result = future.result().status, future.result().result
        self.done.set()

    def wait(self, timeout: float) -> bool:
        return self._response.wait(timeout) and self.done.wait(timeout)


@st.composite
def execute_goals(draw, tasks):
    """An ExecuteTrajectory goal as (parts, the defects it has)."""
    from builtin_interfaces.msg import Duration
    from moveit_msgs.action import ExecuteTrajectory
    from trajectory_msgs.msg import JointTrajectoryPoint

    task = draw(st.sampled_from(tasks))
    n = draw(st.sampled_from([0, 1, 2, 5, 20]))
    qs = [list(np.asarray(task.start) + (np.asarray(task.goal) - task.start) * k / max(1, n - 1)) for k in range(n)]
    names = list(JOINTS)
    times = [0.1 * k for k in range(n)]
    defects = [] if n >= 2 else ["too few points"]
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["short_point", "long_point", "unknown_joint", "drop_name", "duplicate_name",
                                   "times", "nan", "velocities", "controller", "multi_dof"]))
        if op == "short_point" and qs:
            qs[draw(st.integers(0, len(qs) - 1))].pop()
        elif op == "long_point" and qs:
            qs[draw(st.integers(0, len(qs) - 1))].append(0.0)
        elif op == "unknown_joint":
            names[draw(st.integers(0, 5))] = draw(st.sampled_from(["joint_7", "gripper", "", "Joint_1"]))
        elif op == "drop_name":
            names.pop()
        elif op == "duplicate_name":
            names[draw(st.integers(1, 5))] = names[0]
        elif op == "times" and len(times) >= 2:
            k = draw(st.integers(1, len(times) - 1))
            times[k] = times[k - 1] - draw(st.sampled_from([0.0, 0.05, 1.0]))
        elif op == "nan" and qs:
            qs[draw(st.integers(0, len(qs) - 1))][0] = draw(st.sampled_from([math.nan, math.inf]))
        elif op == "velocities" and qs:
            defects.append("velocities of another length")
        elif op == "controller":
            defects.append("controller")
        elif op == "multi_dof":
            defects.append("multi_dof")
        defects.append(op)
    goal = ExecuteTrajectory.Goal()
    jt = goal.trajectory.joint_trajectory
    jt.joint_names = names
    for k, q in enumerate(qs):
        point = JointTrajectoryPoint(positions=[float(v) for v in q])
        if "velocities" in defects and k == 0:
            point.velocities = [0.0] * (len(q) + 2)
        t = times[k]
        sec = math.floor(t)
        point.time_from_start = Duration(sec=int(sec), nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)
        jt.points.append(point)
    if "controller" in defects:
        goal.controller_names = [draw(st.sampled_from(["arm_controller", "panda_arm_controller", "gripper"]))]
    if "multi_dof" in defects:
        goal.trajectory.multi_dof_joint_trajectory.joint_names = ["virtual_joint"]
    return goal, defects


def test_hostile_execute_goals_are_refused_without_a_controller(node, cell):
    """No controller runs: every goal, malformed or not, ends without SUCCESS, soon, with a MoveIt code."""
    from action_msgs.msg import GoalStatus

    child, _clients, m = node
    oracle, tasks, collision, reachable = cell
    t_end = time.monotonic() + EXECUTE_BUDGET_S
    tried, codes, durations = [0], Counter(), []
    # node/execution.py: a malformed trajectory is INVALID_MOTION_PLAN before any controller is asked; a
    # well-formed one is CONTROL_FAILED (no controller serves the action), as are wrong controller_names.
    allowed = {C.INVALID_MOTION_PLAN, C.CONTROL_FAILED}

    @settings(max_examples=200, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(case=execute_goals(tasks))
    def fuzz(case):
        if time.monotonic() > t_end:
            return
        goal, defects = case
        sent = time.monotonic()
        g = _Goal(m.execute, goal)
        assert g.wait(MARGIN_S), f"no result within {MARGIN_S} s for defects {defects}; alive: {child.alive()}"
        durations.append(time.monotonic() - sent)
        tried[0] += 1
        assert child.alive(), child.output()[-3000:]
        if not g.accepted:
            codes["rejected"] += 1
            return
        codes[g.result.error_code.val] += 1
        _check_answer(g.result.error_code, allowed, f"execute goal with defects {defects}")
        assert g.status == GoalStatus.STATUS_ABORTED, (g.status, defects)

    fuzz()
    print(f"\nfuzz execute_trajectory: {tried[0]} goals, median answer {np.median(durations) * 1e3:.0f} ms, "
          f"max {max(durations) * 1e3:.0f} ms; {_summary(codes)}")
    assert tried[0] >= 10
    _still_plans(child, m, oracle, tasks)


# -- the planning scene ----------------------------------------------------------------------------------------------

OBJECT_IDS = [f"fz_{k}" for k in range(5)]


@st.composite
def collision_objects(draw):
    """A CollisionObject (far from the robot when valid) and whether the node must accept it, given the world."""
    if draw(st.integers(0, 2)) == 0:
        # A valid ADD, APPEND or MOVE, so that the storm also changes the world (hostile fields rarely leave one
        # valid) and later operations meet existing objects.
        kind = draw(st.sampled_from(["BOX", "SPHERE", "CYLINDER"]))
        return {"op": draw(st.sampled_from(["ADD", "ADD", "APPEND", "MOVE"])), "id": draw(st.sampled_from(OBJECT_IDS)),
                "frame": "base_link",
                "position": (draw(st.floats(3.0, 6.0)), draw(st.floats(-2.0, 2.0)), draw(st.floats(0.0, 1.0))),
                "quaternion": (0.0, 0.0, 0.0, 1.0),
                "primitives": [(kind, [draw(st.floats(0.01, 0.3)) for _ in range(_DIMS[kind])])],
                "meshes": draw(st.lists(st.just("ok"), max_size=1)), "extra_poses": False, "planes": False}
    op = draw(st.sampled_from(["ADD"] * 5 + ["REMOVE", "APPEND", "MOVE", "BAD_OP"]))
    oid = draw(st.one_of(st.sampled_from(OBJECT_IDS), st.just("")))
    if op == "REMOVE" and not oid:
        oid = OBJECT_IDS[0]   # an empty id would remove the cell's own objects too (test_moveit_scene covers it)
    spec = {"op": op, "id": oid,
            "frame": draw(st.one_of(st.sampled_from(["", "base_link"] * 3), FRAME)),
            "position": (draw(st.floats(3.0, 6.0)), draw(st.floats(-2.0, 2.0)), draw(st.floats(0.0, 1.0)))
            if draw(st.integers(0, 5)) else tuple(draw(st.sampled_from(SPECIAL)) for _ in range(3)),
            "quaternion": draw(st.one_of(st.just((0.0, 0.0, 0.0, 1.0)), st.just((0.0, 0.0, 0.0, 0.0)),
                                         st.sampled_from(QUAT_BAD))),
            "primitives": draw(st.lists(st.tuples(st.sampled_from(["BOX", "SPHERE", "CYLINDER", "CONE", "PRISM", 99]),
                                                  st.lists(st.one_of(st.floats(0.01, 0.3), st.sampled_from(
                                                      [0.0, -0.1, math.nan, math.inf])), min_size=0, max_size=3)),
                                        max_size=3)),
            "meshes": draw(st.lists(st.sampled_from(["ok", "bad_index", "nan_vertex", "flat", "empty"]), max_size=2)),
            "extra_poses": draw(st.integers(0, 8)) == 0,
            "planes": draw(st.integers(0, 12)) == 0}
    return spec


_DIMS = {"BOX": 3, "SPHERE": 1, "CYLINDER": 2}


def object_ok(spec, world: dict) -> bool:
    """Whether the node must apply one object operation to `world` (id -> number of shapes), MoveIt's meaning."""
    op, oid = spec["op"], spec["id"]
    frame_ok = spec["frame"].lstrip("/") in ("", "base_link")   # a link's frame needs joint_states: none here
    pose_ok = _finite(spec["position"]) and (spec["quaternion"] == (0.0, 0.0, 0.0, 0.0)
                                             or _quaternion_ok(spec["quaternion"]))
    if op == "BAD_OP":
        return False
    if op == "REMOVE":      # an empty id removes every object; shapes and pose of a REMOVE are not read
        return oid in world or oid == ""
    if op == "MOVE":
        return oid in world and frame_ok and pose_ok
    if not oid or spec["planes"] or not (spec["primitives"] or spec["meshes"]) or not frame_ok or not pose_ok:
        return False
    if spec["extra_poses"]:
        return False
    for kind, dims in spec["primitives"]:
        if kind not in _DIMS or len(dims) != _DIMS[kind] or not all(math.isfinite(d) and d > 0 for d in dims):
            return False
    return all(mesh == "ok" for mesh in spec["meshes"])


def apply_object(spec, world: dict) -> None:
    op, oid = spec["op"], spec["id"]
    shapes = len(spec["primitives"]) + len(spec["meshes"])
    if op == "REMOVE":
        if oid:
            del world[oid]
        else:
            world.clear()
    elif op == "ADD" or (op == "APPEND" and oid not in world):
        world[oid] = shapes
    elif op == "APPEND":
        world[oid] += shapes


def _mesh(kind: str, triangles: int = 1):
    from geometry_msgs.msg import Point
    from shape_msgs.msg import Mesh, MeshTriangle

    mesh = Mesh()
    if kind == "empty":
        return mesh
    vertices = [(0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.1)]
    if kind == "flat":
        vertices = [(0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.2, 0.0, 0.0), (0.3, 0.0, 0.0)]
    if kind == "nan_vertex":
        vertices[2] = (math.nan, 0.0, 0.0)
    mesh.vertices = [Point(x=x, y=y, z=z) for x, y, z in vertices]
    faces = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
    if kind == "bad_index":
        faces[1] = (0, 1, 4 + 2**31)
    mesh.triangles = [MeshTriangle(vertex_indices=list(f)) for f in faces]
    return mesh


def object_msg(spec):
    from moveit_msgs.msg import CollisionObject
    from shape_msgs.msg import Plane, SolidPrimitive

    ops = {"ADD": CollisionObject.ADD, "REMOVE": CollisionObject.REMOVE, "APPEND": CollisionObject.APPEND,
           "MOVE": CollisionObject.MOVE, "BAD_OP": 17}
    co = CollisionObject(id=spec["id"], operation=ops[spec["op"]], pose=_pose(spec["position"], spec["quaternion"]))
    co.header.frame_id = spec["frame"]
    if spec["op"] in ("ADD", "APPEND", "BAD_OP"):
        kinds = {"BOX": SolidPrimitive.BOX, "SPHERE": SolidPrimitive.SPHERE, "CYLINDER": SolidPrimitive.CYLINDER,
                 "CONE": SolidPrimitive.CONE, "PRISM": SolidPrimitive.PRISM, 99: 99}
        co.primitives = [SolidPrimitive(type=kinds[k], dimensions=[float(d) for d in dims])
                         for k, dims in spec["primitives"]]
        co.meshes = [_mesh(kind) for kind in spec["meshes"]]
        if spec["extra_poses"]:
            co.primitive_poses = [_pose((0, 0, 0), (0, 0, 0, 1))] * (len(spec["primitives"]) + 1)
        if spec["planes"]:
            co.planes = [Plane(coef=[0.0, 0.0, 1.0, 0.0])]
    return co


def _world_ids(m) -> set:
    from moveit_msgs.msg import PlanningSceneComponents
    from moveit_msgs.srv import GetPlanningScene

    request = GetPlanningScene.Request()
    request.components.components = PlanningSceneComponents.WORLD_OBJECT_NAMES
    response = call(m.get_scene, request, MARGIN_S)
    assert response is not None, "no answer from get_planning_scene"
    return {co.id for co in response.scene.world.collision_objects}


SCENE_SERVICES = ("/apply_planning_scene", "/get_planning_scene")


def _servers(m) -> str:
    counts = {name: m.node.count_services(name) for name in SCENE_SERVICES}
    return "servers on this domain: " + ", ".join(f"{name} {count}" for name, count in counts.items())


def _alone(m) -> None:
    """The node under test must be the only server of the scene services on this domain: a second one (another
    process on the same ROS_DOMAIN_ID) would answer some requests from its own world."""
    assert all(m.node.count_services(name) == 1 for name in SCENE_SERVICES), _servers(m)


def test_hostile_collision_objects_are_refused_or_applied_as_moveit_does(node, cell):
    from moveit_msgs.msg import PlanningScene
    from moveit_msgs.srv import ApplyPlanningScene

    child, _clients, m = node
    oracle, tasks, collision, reachable = cell
    table = _world_ids(m)
    world: dict[str, int] = {}
    t_end = time.monotonic() + SCENE_BUDGET_S
    tried, outcomes = [0], Counter()
    failures: list[str] = []
    _alone(m)

    # The node's world carries over from one example to the next (and so does `world`, the test's model of it):
    # a replay of a failing example by hypothesis would meet another world. The first failure is kept and the
    # storm stops there, so the report is that example, in the world where it failed.
    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(specs=st.lists(collision_objects(), min_size=1, max_size=2), look=st.integers(0, 3))
    def fuzz(specs, look):
        if time.monotonic() > t_end or failures:
            return
        try:
            example(specs, look)
        except AssertionError as exc:
            failures.append(f"{exc}\n{_servers(m)}\nnode log:\n{child.output()[-3000:]}")

    def example(specs, look):
        scene = PlanningScene(is_diff=True)
        scene.world.collision_objects = [object_msg(s) for s in specs]
        trial = dict(world)
        ok = True
        for s in specs:
            if not object_ok(s, trial):
                ok = False
                break
            apply_object(s, trial)
        response = call(m.apply, ApplyPlanningScene.Request(scene=scene), MARGIN_S)
        tried[0] += 1
        assert response is not None, f"no answer from apply_planning_scene to {specs}; alive: {child.alive()}"
        assert child.alive(), child.output()[-3000:]
        outcomes["applied" if response.success else "refused"] += 1
        assert response.success == ok, f"success {response.success} for {specs} on world {world}"
        if ok:
            world.clear()
            world.update(trial)
        if look == 0:
            assert _world_ids(m) == table | set(world), (specs, world)

    fuzz()
    assert not failures, failures[0]
    print(f"\nfuzz apply_planning_scene: {tried[0]} scenes, {dict(outcomes)}; world objects now {sorted(world)}")
    assert tried[0] >= 30 and outcomes["applied"] and outcomes["refused"]
    assert _world_ids(m) == table | set(world)

    # The topic: hostile objects, then a mesh of 300,000 triangles; the node refuses it and keeps answering.
    from moveit_msgs.msg import CollisionObject

    end = time.monotonic() + 10.0
    while m.objects.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.05)
    assert m.objects.get_subscription_count() > 0
    hostile = [dict(op="ADD", id="topic_nan", frame="", position=(math.nan, 0, 0), quaternion=(0, 0, 0, 1),
                    primitives=[("BOX", [0.1, 0.1, 0.1])], meshes=[], extra_poses=False, planes=False),
               dict(op="ADD", id="topic_cone", frame="", position=(4, 0, 0), quaternion=(0, 0, 0, 1),
                    primitives=[("CONE", [0.1, 0.1])], meshes=[], extra_poses=False, planes=False),
               dict(op="ADD", id="topic_bad_mesh", frame="", position=(4, 0, 0), quaternion=(0, 0, 0, 1),
                    primitives=[], meshes=["bad_index"], extra_poses=False, planes=False)]
    for spec in hostile:
        m.objects.publish(object_msg(spec))
    huge = _huge_mesh_object(300_000)
    sent = time.monotonic()
    m.objects.publish(huge)
    published = time.monotonic() - sent
    # Meanwhile the node answers: a plan request refused at once, and a valid plan.
    probe = call(m.plan, _plan_probe(), MARGIN_S)
    assert probe is not None and probe.motion_plan_response.error_code.val == FAILURE
    marker = object_msg(dict(op="ADD", id="topic_marker", frame="base_link", position=(5, 0, 0),
                             quaternion=(0, 0, 0, 1), primitives=[("SPHERE", [0.1])], meshes=[], extra_poses=False,
                             planes=False))
    m.objects.publish(marker)
    end = time.monotonic() + 20.0
    while "topic_marker" not in _world_ids(m):
        assert time.monotonic() < end, "the valid object after the huge mesh never reached the world"
        time.sleep(0.1)
    handled = time.monotonic() - sent
    ids = _world_ids(m)
    assert not {"topic_nan", "topic_cone", "topic_bad_mesh", "huge_mesh"} & ids, ids
    log = child.output()
    assert "300000 triangles" in log, log[-3000:]
    assert "CONE" in log and "topic_bad_mesh" in log and "topic_nan" in log, log[-3000:]
    print(f"huge mesh (300,000 triangles): published in {published:.2f} s, refused and the next object applied "
          f"{handled:.2f} s after it was sent")
    # Clean up the objects this test added, so that the other storms see the table cell alone.
    remove = PlanningScene(is_diff=True)
    remove.world.collision_objects = [CollisionObject(id=oid, operation=CollisionObject.REMOVE)
                                      for oid in sorted(set(world) | {"topic_marker"})]
    response = call(m.apply, ApplyPlanningScene.Request(scene=remove), MARGIN_S)
    assert response is not None and response.success
    assert _world_ids(m) == table
    _still_plans(child, m, oracle, tasks)


def _huge_mesh_object(triangles: int):
    from geometry_msgs.msg import Point
    from moveit_msgs.msg import CollisionObject
    from shape_msgs.msg import Mesh, MeshTriangle

    side = int(math.ceil(math.sqrt(triangles / 2))) + 1
    vertices = [Point(x=4.0 + 0.001 * i, y=0.001 * j, z=0.0) for i in range(side) for j in range(side)]
    faces = []
    for i in range(side - 1):
        for j in range(side - 1):
            a, b, c, d = i * side + j, i * side + j + 1, (i + 1) * side + j, (i + 1) * side + j + 1
            faces.append(MeshTriangle(vertex_indices=[a, b, c]))
            faces.append(MeshTriangle(vertex_indices=[b, d, c]))
            if len(faces) >= triangles:
                break
        if len(faces) >= triangles:
            break
    co = CollisionObject(id="huge_mesh", operation=CollisionObject.ADD, meshes=[Mesh(triangles=faces,
                                                                                        vertices=vertices)])
    co.header.frame_id = "base_link"
    co.pose.orientation.w = 1.0
    return co
