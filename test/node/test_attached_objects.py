"""Carried parts over DDS: MoveIt's AttachedCollisionObject (pymoveit2 5.0.0), planning scene diffs, a
plan request's start state, and the node's own ~/attach_object and ~/detach_object.

The cell: the free cell with a beam where a 0.5 m bar in the gripper would pass on the empty gripper's path from
EASY_START to EASY_GOAL (the arm itself passes clear of it). Every answer is checked again, densely, with and
without the bar.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from node_harness import EASY_GOAL, EASY_START, JOINTS, plan_request, wait_for

pymoveit2 = pytest.importorskip("pymoveit2")
# pymoveit2 with race-free action clients (rclpy 7.1.6 can drop an action response: ros2/rclpy#1123).
from aastar_ros.node.pick_place import moveit2_class  # noqa: E402 - after the skip: it needs pymoveit2

TOOL = "load_point"
BAR_SIZE = (0.04, 0.04, 0.5)
BAR_IN_TOOL = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.25]))    # along the tool's z axis, from the flange out


def _quat(rotation):
    q = pin.Quaternion(rotation)
    return (float(q.x), float(q.y), float(q.z), float(q.w))


@pytest.fixture(scope="module")
def cell(ros, tmp_path_factory):
    """The planner as move_group (roadmap on), the mock controller at EASY_START, pymoveit2 on its own node."""
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.parameter import Parameter

    from aastar_ros.node.mock_controller import MockController
    from aastar_ros.node.planner_node import PlannerNode
    from aastar_ros.robot.experience import ExperienceOptions

    folder = tmp_path_factory.mktemp("attached")
    controller = MockController(context=ros.context, parameter_overrides=[
        Parameter("initial_positions", value=list(EASY_START))])
    ros.executor.add_node(controller)
    planner = PlannerNode(context=ros.context, cli_args=["--ros-args", "-r", "__node:=move_group"],
                          parameter_overrides=[Parameter("scene_file", value="free.yaml"),
                                               Parameter("matrix_file", value=str(folder / "m.json")),
                                               Parameter("learning.enabled", value=False)])
    # The roadmap's turn first, with a head start it never uses up: who answers does not depend on the machine.
    planner.experience.options = ExperienceOptions(plain_first=0, head_start=5.0)
    ros.executor.add_node(planner)
    ros.nodes.append(planner)
    user = rclpy.create_node("pymoveit2_user", context=ros.context)
    ros.executor.add_node(user)
    moveit2 = moveit2_class()(node=user, joint_names=list(JOINTS), base_link_name="base_link",
                                end_effector_name=TOOL, group_name="manipulator",
                                callback_group=ReentrantCallbackGroup())
    assert wait_for(lambda: moveit2.joint_state is not None, timeout=10.0), "no /joint_states reached pymoveit2"
    robot = planner.robot
    beam_at = robot.frame_placement((np.array(EASY_START) + np.array(EASY_GOAL)) / 2, TOOL).act(
        np.array([0.0, 0.0, 0.45]))
    moveit2.add_collision_box(id="beam", size=(0.1, 0.1, 0.1), position=tuple(float(v) for v in beam_at),
                              quat_xyzw=(0.0, 0.0, 0.0, 1.0), frame_id="base_link")
    assert wait_for(lambda: "beam" in planner.world_model.current.scene.names, timeout=5.0)
    yield planner, controller, moveit2
    ros.executor.remove_node(controller)
    controller.destroy_node()
    ros.executor.remove_node(user)
    user.destroy_node()


def checkers(planner):
    """(empty gripper, bar in the gripper) contact checkers (margin 0) of the world's obstacles."""
    from aastar_ros.robot.checker import CollisionChecker
    from aastar_ros.robot.scene import AttachedBody, Obstacle, Scene

    obstacles = tuple(o for o in planner.world_model.current.scene.obstacles if o.name != "bar")
    xyz = tuple(float(v) for v in BAR_IN_TOOL.translation)
    bar = AttachedBody("bar", TOOL, (Obstacle("bar", "box", BAR_SIZE, xyz, (0.0, 0.0, 0.0)),), ("link_6",))
    return (CollisionChecker(planner.robot, Scene(obstacles), margin=0.0),
            CollisionChecker(planner.robot, Scene(obstacles, attached=(bar,)), margin=0.0))


def dense(trajectory) -> np.ndarray:
    from aastar_ros.node.conversions import trajectory_arrays

    _, positions, _ = trajectory_arrays(trajectory)
    return np.vstack([np.linspace(a, b, 40) for a, b in zip(positions[:-1], positions[1:])])


def contact_free(checker, trajectory) -> bool:
    return bool(checker.states_valid(dense(trajectory)).all())


def _plan(ros, start=EASY_START, goal=EASY_GOAL):
    from aastar_interfaces.srv import PlanPath

    client = ros.client(PlanPath, "/move_group/plan")
    answer = ros.call(client, plan_request(start, goal, timeout=10.0))
    assert answer.error_code == PlanPath.Response.SUCCESS, answer.message
    return answer


def test_a_carried_bar_makes_the_plan_go_around_the_beam_and_detach_gives_the_way_back(cell, ros):
    from moveit_msgs.msg import PlanningSceneComponents
    from moveit_msgs.srv import GetPlanningScene

    planner, controller, moveit2 = cell
    empty, carrying = checkers(planner)
    # The empty gripper's plan: free for the arm, but the bar would hit the beam on it.
    first = _plan(ros)
    assert contact_free(empty, first.trajectory)
    assert not contact_free(carrying, first.trajectory), "the empty gripper's path must take the bar into the beam"

    # The bar is put into the world where the tool holds it, then attached (pymoveit2: ADD without shapes).
    bar_pose = planner.robot.frame_placement(np.array(EASY_START), TOOL) * BAR_IN_TOOL
    moveit2.add_collision_box(id="bar", size=BAR_SIZE, position=tuple(float(v) for v in bar_pose.translation),
                              quat_xyzw=_quat(bar_pose.rotation), frame_id="base_link")
    assert wait_for(lambda: "bar" in planner.world_model.current.scene.names, timeout=5.0)
    version = planner.world_model.current.version
    moveit2.attach_collision_object(id="bar", link_name=TOOL, touch_links=["link_6"])
    assert wait_for(lambda: planner.world_model.current.scene.attached_names == ("bar",), timeout=5.0)
    scene = planner.world_model.current.scene
    assert "bar" not in scene.names and planner.world_model.current.version > version
    (body,) = scene.attached
    assert body.link == TOOL and body.touch_links == ("link_6",)
    np.testing.assert_allclose(body.shapes[0].placement().homogeneous, BAR_IN_TOOL.homogeneous, atol=1e-9)

    # get_planning_scene carries it in robot_state, in the link's frame.
    client = ros.client_node.create_client(GetPlanningScene, "/get_planning_scene")
    assert client.wait_for_service(timeout_sec=10.0)
    request = GetPlanningScene.Request()
    request.components.components = PlanningSceneComponents.ROBOT_STATE_ATTACHED_OBJECTS
    (aco,) = ros.call(client, request).scene.robot_state.attached_collision_objects
    assert (aco.link_name, aco.object.id, list(aco.touch_links)) == (TOOL, "bar", ["link_6"])
    assert aco.object.header.frame_id == TOOL and list(aco.object.primitives[0].dimensions) == list(BAR_SIZE)
    assert abs(aco.object.pose.position.z + aco.object.primitive_poses[0].position.z - 0.25) < 1e-9

    # With the bar: the node's own service and pymoveit2 both answer around the beam (dense re-check, the bar).
    carried = _plan(ros)
    assert contact_free(carrying, carried.trajectory), carried.message
    trajectory = moveit2.plan(joint_positions=list(EASY_GOAL))
    assert trajectory is not None and contact_free(carrying, trajectory)

    # Detach: the bar stays in the world where the tool put it (the robot has not moved).
    moveit2.detach_collision_object("bar")
    assert wait_for(lambda: planner.world_model.current.scene.attached == (), timeout=5.0)
    (left,) = [o for o in planner.world_model.current.scene.obstacles if o.name == "bar"]
    np.testing.assert_allclose(left.placement().homogeneous, bar_pose.homogeneous, atol=1e-9)
    # Put down and taken away: the way through the space the bar took while carried is open again (the
    # roadmap's edges refused with the bar are judged again in this world, not taken from the bar's).
    moveit2.remove_collision_object("bar")
    assert wait_for(lambda: "bar" not in planner.world_model.current.scene.names, timeout=5.0)
    back = _plan(ros)
    assert contact_free(empty, back.trajectory)
    assert not contact_free(carrying, back.trajectory), "the empty world's answer goes where the bar would hit"
    assert back.path_points < carried.path_points, (back.message, carried.message)


def test_attached_objects_in_a_planning_scene_diff_and_bad_ones_refused(cell, ros):
    from moveit_msgs.msg import AttachedCollisionObject, CollisionObject, PlanningScene
    from moveit_msgs.srv import ApplyPlanningScene
    from shape_msgs.msg import SolidPrimitive

    planner, controller, moveit2 = cell
    client = ros.client_node.create_client(ApplyPlanningScene, "/apply_planning_scene")
    assert client.wait_for_service(timeout_sec=10.0)

    def diff(link=TOOL, touch=("link_6",), op=CollisionObject.ADD, oid="bar"):
        aco = AttachedCollisionObject(link_name=link, touch_links=list(touch))
        aco.object.id, aco.object.operation = oid, op
        aco.object.header.frame_id = TOOL
        if op == CollisionObject.ADD:
            aco.object.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(BAR_SIZE))]
            aco.object.pose.position.z = 0.25
            aco.object.pose.orientation.w = 1.0
        msg = PlanningScene(is_diff=True)
        msg.robot_state.is_diff = True
        msg.robot_state.attached_collision_objects = [aco]
        return ApplyPlanningScene.Request(scene=msg)

    before = planner.world_model.current
    for bad in (diff(link="gripper"), diff(touch=("finger",)), diff(op=CollisionObject.REMOVE, oid="nothing"),
                diff(op=CollisionObject.MOVE)):
        assert not ros.call(client, bad).success
        assert planner.world_model.current is before
    assert ros.call(client, diff()).success
    (body,) = planner.world_model.current.scene.attached
    np.testing.assert_allclose(body.shapes[0].xyz, (0.0, 0.0, 0.25), atol=1e-12)
    _, carrying = checkers(planner)
    assert contact_free(carrying, _plan(ros).trajectory)
    # REMOVE in a diff detaches it into the world; the world REMOVE takes it away.
    assert ros.call(client, diff(op=CollisionObject.REMOVE)).success
    assert planner.world_model.current.scene.attached == () and "bar" in planner.world_model.current.scene.names
    moveit2.remove_collision_object("bar")
    assert wait_for(lambda: "bar" not in planner.world_model.current.scene.names, timeout=5.0)


def test_a_start_state_s_attached_object_holds_for_that_request_only(cell, ros):
    from moveit_msgs.msg import AttachedCollisionObject, CollisionObject, Constraints, JointConstraint
    from moveit_msgs.srv import GetMotionPlan
    from shape_msgs.msg import SolidPrimitive

    planner, controller, moveit2 = cell
    client = ros.client_node.create_client(GetMotionPlan, "/plan_kinematic_path")
    assert client.wait_for_service(timeout_sec=10.0)
    request = GetMotionPlan.Request()
    mpr = request.motion_plan_request
    mpr.group_name, mpr.allowed_planning_time = "manipulator", 10.0
    mpr.goal_constraints = [Constraints(joint_constraints=[
        JointConstraint(joint_name=n, position=float(v), tolerance_above=1e-3, tolerance_below=1e-3, weight=1.0)
        for n, v in zip(JOINTS, EASY_GOAL)])]
    aco = AttachedCollisionObject(link_name=TOOL, touch_links=["link_6"])
    aco.object.id, aco.object.operation = "bar", CollisionObject.ADD
    aco.object.header.frame_id = TOOL
    aco.object.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(BAR_SIZE))]
    aco.object.pose.position.z, aco.object.pose.orientation.w = 0.25, 1.0
    mpr.start_state.is_diff = True
    mpr.start_state.attached_collision_objects = [aco]
    before = planner.world_model.current
    answer = ros.call(client, request).motion_plan_response
    assert answer.error_code.val == 1, answer.error_code.message
    _, carrying = checkers(planner)
    assert contact_free(carrying, answer.trajectory.joint_trajectory)
    assert planner.world_model.current is before and before.scene.attached == ()
    aco.link_name = "gripper"
    answer = ros.call(client, request).motion_plan_response
    assert answer.error_code.val != 1 and "'gripper' is not a link" in answer.error_code.message


def test_the_node_s_own_attach_and_detach_services(cell, ros):
    from aastar_interfaces.srv import AttachObject, DetachObject
    from geometry_msgs.msg import Point, Pose
    from shape_msgs.msg import Mesh, MeshTriangle, SolidPrimitive

    planner, controller, moveit2 = cell
    attach = ros.client(AttachObject, "/move_group/attach_object")
    detach = ros.client(DetachObject, "/move_group/detach_object")
    pose = Pose()
    pose.position.z, pose.orientation.w = 0.25, 1.0
    good = AttachObject.Request(name="bar", link=TOOL, touch_links=["link_6"],
                                primitives=[SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(BAR_SIZE))],
                                poses=[pose])
    before = planner.world_model.current
    bad_link = ros.call(attach, AttachObject.Request(name="bar", link="gripper", primitives=good.primitives,
                                                     poses=good.poses))
    assert not bad_link.success and "link 'gripper' is not a link of robot" in bad_link.message
    mesh = Mesh(vertices=[Point(x=0.0, y=0.0, z=0.0), Point(x=0.1, y=0.0, z=0.0), Point(x=0.0, y=0.1, z=0.0)],
                triangles=[MeshTriangle(vertex_indices=[0, 1, 7])])
    bad_mesh = ros.call(attach, AttachObject.Request(name="part", link=TOOL, meshes=[mesh], mesh_poses=[pose]))
    assert not bad_mesh.success and "triangle 0 indexes vertex [0, 1, 7], but the mesh has 3 vertices" in \
        bad_mesh.message
    missing = ros.call(attach, AttachObject.Request(name="nothing", link=TOOL))
    assert not missing.success and "the world has no object 'nothing'" in missing.message
    unknown = ros.call(detach, DetachObject.Request(name="nothing"))
    assert not unknown.success and "no attached body 'nothing' (attached: none)" in unknown.message
    assert planner.world_model.current is before

    done = ros.call(attach, good)
    assert done.success and done.scene_version == planner.world_model.current.version > before.version
    assert "'bar' on 'load_point' (1 shape, touch links link_6)" in done.message
    # RViz sees it on the tool: the latched scene markers hold it in the link's frame.
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    latched = []
    sub = ros.client_node.create_subscription(
        MarkerArray, "/move_group/scene_markers", latched.append,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    ros.keep(sub)
    assert wait_for(lambda: latched and any(m.ns == "attached" for m in latched[-1].markers), timeout=5.0)
    (marker,) = [m for m in latched[-1].markers if m.ns == "attached"]
    assert marker.header.frame_id == TOOL and abs(marker.pose.position.z - 0.25) < 1e-9
    assert [marker.scale.x, marker.scale.y, marker.scale.z] == list(BAR_SIZE)
    _, carrying = checkers(planner)
    assert contact_free(carrying, _plan(ros).trajectory)
    # Obstacles set anew through ~/set_obstacles: the carried part stays on the tool.
    from aastar_interfaces.srv import SetObstacles

    obstacles = ros.client(SetObstacles, "/move_group/set_obstacles")
    beam = next(o for o in planner.world_model.current.scene.obstacles if o.name == "beam")
    beam_pose = Pose()
    beam_pose.position.x, beam_pose.position.y, beam_pose.position.z = beam.xyz
    beam_pose.orientation.w = 1.0
    floor_pose = Pose()
    floor_pose.position.z, floor_pose.orientation.w = -0.05, 1.0
    answer = ros.call(obstacles, SetObstacles.Request(
        names=["floor", "beam"], poses=[floor_pose, beam_pose],
        primitives=[SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[4.0, 4.0, 0.1]),
                    SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(beam.params))]))
    assert answer.success, answer.message
    assert planner.world_model.current.scene.attached_names == ("bar",)
    gone = ros.call(detach, DetachObject.Request(name="bar", remove=True))
    assert gone.success and planner.world_model.current.scene.attached == ()
    assert "bar" not in planner.world_model.current.scene.names


def _bar_aco(link=TOOL):
    from moveit_msgs.msg import AttachedCollisionObject, CollisionObject
    from shape_msgs.msg import SolidPrimitive

    aco = AttachedCollisionObject(link_name=link, touch_links=["link_6"])
    aco.object.id, aco.object.operation = "bar", CollisionObject.ADD
    aco.object.header.frame_id = TOOL
    aco.object.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(BAR_SIZE))]
    aco.object.pose.position.z, aco.object.pose.orientation.w = 0.25, 1.0
    return aco


def test_a_move_action_goal_s_diff_with_an_attached_bar_holds_for_that_goal(cell, ros):
    from moveit_msgs.action import MoveGroup
    from moveit_msgs.msg import Constraints, JointConstraint, MoveItErrorCodes
    from aastar_ros.node.client import action_client

    from node_harness import ActionCall

    planner, controller, moveit2 = cell
    goal = MoveGroup.Goal()
    goal.request.group_name, goal.request.allowed_planning_time = "manipulator", 10.0
    goal.request.start_state.joint_state.name = list(JOINTS)
    goal.request.start_state.joint_state.position = list(EASY_START)
    goal.request.goal_constraints.append(Constraints(joint_constraints=[
        JointConstraint(joint_name=j, position=float(v), tolerance_above=1e-3, tolerance_below=1e-3, weight=1.0)
        for j, v in zip(JOINTS, EASY_GOAL)]))
    goal.planning_options.plan_only = True
    diff = goal.planning_options.planning_scene_diff
    diff.is_diff = diff.robot_state.is_diff = True
    diff.robot_state.attached_collision_objects = [_bar_aco()]
    client = action_client(ros.client_node, MoveGroup, "/move_action")
    ros.keep(client)
    assert client.wait_for_server(timeout_sec=10.0)
    before = planner.world_model.current
    _, result = ActionCall(client, goal).result(timeout=30.0)
    assert result.error_code.val == MoveItErrorCodes.SUCCESS, result.error_code.message
    _, carrying = checkers(planner)
    assert contact_free(carrying, result.planned_trajectory.joint_trajectory)
    assert planner.world_model.current is before, "a goal's diff must not change the world"


def test_check_state_validity_names_the_attached_part(cell, ros):
    from moveit_msgs.msg import ContactInformation
    from moveit_msgs.srv import GetStateValidity

    planner, controller, moveit2 = cell
    client = ros.client_node.create_client(GetStateValidity, "/check_state_validity")
    assert client.wait_for_service(timeout_sec=10.0)
    middle = (np.array(EASY_START) + np.array(EASY_GOAL)) / 2     # the bar reaches into the beam here
    request = GetStateValidity.Request(group_name="manipulator")
    request.robot_state.joint_state.name = list(JOINTS)
    request.robot_state.joint_state.position = [float(v) for v in middle]
    assert ros.call(client, request).valid, "the arm alone is clear of the beam"
    request.robot_state.attached_collision_objects = [_bar_aco()]
    answer = ros.call(client, request)
    assert not answer.valid
    assert [(c.contact_body_1, c.body_type_1, c.contact_body_2) for c in answer.contacts] == \
        [("bar", ContactInformation.ROBOT_ATTACHED, "beam")]
    assert planner.world_model.current.scene.attached == ()


def test_check_state_validity_names_two_attached_bodies_that_touch_each_other(cell, ros):
    """A cube on link_3 and one on the tool, where both are at (0.35, 0, 1.3) at q = 0: the contact names both, as
    ROBOT_ATTACHED bodies; either alone touches nothing of the robot."""
    from moveit_msgs.msg import AttachedCollisionObject, CollisionObject, ContactInformation
    from moveit_msgs.srv import GetStateValidity
    from shape_msgs.msg import SolidPrimitive

    planner, controller, moveit2 = cell
    client = ros.client_node.create_client(GetStateValidity, "/check_state_validity")
    assert client.wait_for_service(timeout_sec=10.0)

    def cube(oid, link, z):
        aco = AttachedCollisionObject(link_name=link)
        aco.object.id, aco.object.operation, aco.object.header.frame_id = oid, CollisionObject.ADD, link
        aco.object.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.1, 0.1, 0.1])]
        aco.object.pose.position.x, aco.object.pose.position.z, aco.object.pose.orientation.w = 0.35, z, 1.0
        return aco

    def attached_contacts(*acos):
        request = GetStateValidity.Request(group_name="manipulator")
        request.robot_state.joint_state.name = list(JOINTS)
        request.robot_state.joint_state.position = [0.0] * len(JOINTS)
        request.robot_state.attached_collision_objects = list(acos)
        answer = ros.call(client, request)
        return [(c.contact_body_1, c.body_type_1, c.contact_body_2, c.body_type_2) for c in answer.contacts
                if c.body_type_2 == ContactInformation.ROBOT_ATTACHED]

    block, part = cube("block", "link_3", 0.4), cube("part", TOOL, -0.58)
    assert attached_contacts(block) == [] and attached_contacts(part) == []
    assert attached_contacts(block, part) == [("block", ContactInformation.ROBOT_ATTACHED, "part",
                                               ContactInformation.ROBOT_ATTACHED)]
    assert planner.world_model.current.scene.attached == ()


def test_the_inverse_kinematics_of_a_pose_goal_sees_the_part(cell, ros):
    """A tool pose the arm reaches clear of the beam, where the bar in the gripper would be inside it: without the bar
    the pose is planned to, with it every IK solution is refused, naming the part."""
    from aastar_interfaces.srv import AttachObject, DetachObject, PlanToPose
    from geometry_msgs.msg import Pose
    from shape_msgs.msg import SolidPrimitive

    from node_harness import pose_request

    planner, controller, moveit2 = cell
    client = ros.client(PlanToPose, "/move_group/plan_to_pose")
    middle = (np.array(EASY_START) + np.array(EASY_GOAL)) / 2
    free = ros.call(client, pose_request(planner.robot, middle, timeout=10.0))
    assert free.error_code == PlanToPose.Response.SUCCESS, free.message
    pose = Pose()
    pose.position.z, pose.orientation.w = 0.25, 1.0
    attach = ros.client(AttachObject, "/move_group/attach_object")
    assert ros.call(attach, AttachObject.Request(
        name="bar", link=TOOL, touch_links=["link_6"], poses=[pose],
        primitives=[SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(BAR_SIZE))])).success
    try:
        carried = ros.call(client, pose_request(planner.robot, middle, timeout=10.0))
        assert carried.error_code == PlanToPose.Response.NO_IK_SOLUTION, carried.message
        assert "attached part 'bar' on link 'load_point' touches obstacle 'beam'" in carried.message
    finally:
        assert ros.call(ros.client(DetachObject, "/move_group/detach_object"),
                        DetachObject.Request(name="bar", remove=True)).success


def test_a_scene_read_back_and_applied_again_keeps_the_attached_part(cell, ros):
    """get_planning_scene, then the same scene (is_diff false) through apply_planning_scene: the same world and the
    same attached body, posed alike (what RViz's scene publishing does)."""
    from moveit_msgs.msg import PlanningSceneComponents
    from moveit_msgs.srv import ApplyPlanningScene, GetPlanningScene

    planner, controller, moveit2 = cell
    get = ros.client_node.create_client(GetPlanningScene, "/get_planning_scene")
    apply = ros.client_node.create_client(ApplyPlanningScene, "/apply_planning_scene")
    assert get.wait_for_service(timeout_sec=10.0) and apply.wait_for_service(timeout_sec=10.0)
    request = ApplyPlanningScene.Request()
    request.scene.is_diff = request.scene.robot_state.is_diff = True
    request.scene.robot_state.attached_collision_objects = [_bar_aco()]
    assert ros.call(apply, request).success
    before = planner.world_model.current.scene
    everything = GetPlanningScene.Request()
    everything.components.components = (PlanningSceneComponents.WORLD_OBJECT_GEOMETRY
                                         | PlanningSceneComponents.ROBOT_STATE_ATTACHED_OBJECTS)
    scene = ros.call(get, everything).scene
    assert not scene.is_diff and len(scene.robot_state.attached_collision_objects) == 1
    try:
        assert ros.call(apply, ApplyPlanningScene.Request(scene=scene)).success
        after = planner.world_model.current.scene
        assert after.names == before.names and after.attached_names == ("bar",)
        np.testing.assert_allclose(after.attached[0].shapes[0].placement().homogeneous,
                                   before.attached[0].shapes[0].placement().homogeneous, atol=1e-9)
        assert after.attached[0].touch_links == ("link_6",)
    finally:
        from moveit_msgs.msg import CollisionObject

        request.scene.robot_state.attached_collision_objects[0].object.operation = CollisionObject.REMOVE
        assert ros.call(apply, request).success
        moveit2.remove_collision_object("bar")
        assert wait_for(lambda: "bar" not in planner.world_model.current.scene.names, timeout=5.0)



def test_a_scene_file_s_attached_bodies_are_carried_from_the_node_s_start(ros, tmp_path):
    """The scene file of docs/file_formats.md (a gripper on link_6, a part in its jaws on the tool): the node starts
    carrying both, with their pairs in its checker; a body on an unknown link stops the start, naming body and link."""
    from pathlib import Path

    import yaml

    from aastar_ros.robot.checker import CollisionChecker
    from aastar_ros.robot.errors import SceneError
    from aastar_ros.robot.scene import Scene, load_scene

    docs = (Path(__file__).resolve().parents[2] / "docs" / "file_formats.md").read_text()
    example = docs.split("### Attached bodies", 1)[1].split("```yaml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "cell.yaml"
    path.write_text(example)
    node = ros.start_planner(scene_file=str(path), matrix_file=str(tmp_path / "m.json"), timeout=5.0,
                             **{"moveit.enabled": False, "roadmap.enabled": False, "learning.enabled": False})
    try:
        world, checker = node.world_model.checker()
        assert world.scene.attached_names == ("gripper", "part")
        assert checker.pair_count == CollisionChecker(node.robot, load_scene(path, node.robot)).pair_count
        assert checker.pair_count > CollisionChecker(node.robot, Scene(load_scene(path).obstacles)).pair_count
        assert checker.is_state_valid(np.zeros(6)), checker.explain(np.zeros(6))
    finally:
        ros.stop_planner(node)
    data = yaml.safe_load(example)
    data["attached"][1]["link"] = "gripper_tip"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SceneError, match=r"attached body 'part': link 'gripper_tip' is not a link of robot"):
        ros.start_planner(namespace="bad_cell", scene_file=str(path), matrix_file=str(tmp_path / "m2.json"))
