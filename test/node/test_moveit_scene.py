"""move_group's scene interfaces over real DDS: collision_object, planning_scene, get/apply_planning_scene,
monitored_planning_scene and check_state_validity, all changing or reading the node's one world."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Point, Pose
from moveit_msgs.msg import (CollisionObject, ContactInformation, JointConstraint, ObjectColor, PlanningScene,
                             PlanningSceneComponents, PositionConstraint)
from moveit_msgs.srv import ApplyPlanningScene, GetPlanningScene, GetStateValidity
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from shape_msgs.msg import Mesh, MeshTriangle, SolidPrimitive

from aastar_interfaces.srv import PlanPath
from aastar_ros.node.conversions import joint_state, trajectory_arrays
from aastar_ros.node.moveit import scene_conversions
from aastar_ros.node.moveit.scene import SceneInterfaces
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.verify import verify_path
from node_harness import EASY_GOAL, EASY_START, JOINTS, LogWatch, plan_request, wait_for

ALL = (PlanningSceneComponents.ROBOT_STATE | PlanningSceneComponents.WORLD_OBJECT_NAMES
       | PlanningSceneComponents.WORLD_OBJECT_GEOMETRY)
#: Where link_5 is halfway along the straight line EASY_START -> EASY_GOAL: a 0.1 m box there blocks that line.
MIDWAY = (0.8817, 0.2727, 0.9122)


@pytest.fixture(scope="module")
def cell(ros, tmp_path_factory):
    """A planner in the free cell with the scene interfaces, and joint states at EASY_START on /joint_states."""
    folder = tmp_path_factory.mktemp("scene")
    node = ros.start_planner(scene_file="free.yaml", matrix_file=str(folder / "matrix.json"), timeout=5.0,
                             **{"moveit.enabled": False, "roadmap.enabled": False})
    scene = SceneInterfaces(node)
    publisher = ros.client_node.create_publisher(JointState, "/joint_states", qos_profile_sensor_data)

    def publish():
        msg = joint_state(JOINTS, EASY_START)
        msg.header.stamp = ros.client_node.get_clock().now().to_msg()
        publisher.publish(msg)

    ros.keep(ros.client_node.create_timer(0.05, publish))
    assert wait_for(lambda: _current(node) is not None, 10.0), "no joint state reached the node"
    yield node, scene
    scene.destroy()


def _current(node):
    try:
        return node.joint_states.current(1.0)
    except Exception:  # noqa: BLE001
        return None


def _pose(xyz=(0.0, 0.0, 0.0), quat=(0.0, 0.0, 0.0, 1.0)) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in xyz)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in quat)
    return pose


def _object(oid, xyz=(0.0, 0.0, 0.0), primitives=(), poses=(), operation=CollisionObject.ADD, frame="base_link",
            quat=(0.0, 0.0, 0.0, 1.0)) -> CollisionObject:
    msg = CollisionObject(id=oid, operation=operation, pose=_pose(xyz, quat))
    msg.header.frame_id = frame
    msg.primitives = [SolidPrimitive(type=t, dimensions=list(d)) for t, d in primitives]
    msg.primitive_poses = [_pose(p) for p in poses]
    return msg


def _box(oid, xyz, size=0.1, **kw) -> CollisionObject:
    return _object(oid, xyz, [(SolidPrimitive.BOX, (size, size, size))], [(0.0, 0.0, 0.0)], **kw)


def _tetrahedron(triangles=((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))) -> Mesh:
    points = [(0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.1)]
    return Mesh(vertices=[Point(x=x, y=y, z=z) for x, y, z in points],
                triangles=[MeshTriangle(vertex_indices=list(t)) for t in triangles])


def _world(node):
    return {o.name: o for o in node.world_model.current.scene.obstacles}


def _scene(ros, bits=ALL):
    client = ros.client(GetPlanningScene, "/get_planning_scene")
    request = GetPlanningScene.Request()
    request.components.components = bits
    return ros.call(client, request).scene


def _objects(ros, bits=ALL):
    return {o.id: o for o in _scene(ros, bits).world.collision_objects}


def _apply(ros, scene: PlanningScene) -> bool:
    return ros.call(ros.client(ApplyPlanningScene, "/apply_planning_scene"),
                    ApplyPlanningScene.Request(scene=scene)).success


def _send(ros, msg: CollisionObject) -> None:
    publisher = getattr(ros, "_collision_publisher", None)
    if publisher is None:
        publisher = ros._collision_publisher = ros.client_node.create_publisher(CollisionObject,
                                                                                "/collision_object", 10)
        assert wait_for(lambda: publisher.get_subscription_count() > 0, 10.0)
    publisher.publish(msg)


def _diff(*objects, is_diff=True) -> PlanningScene:
    scene = PlanningScene(is_diff=is_diff)
    scene.world.collision_objects = list(objects)
    return scene


def _remove(ros, node, oid):
    _send(ros, CollisionObject(id=oid, operation=CollisionObject.REMOVE))
    assert wait_for(lambda: not any(n == oid or n.startswith(oid + "/") for n in _world(node)), 5.0)


def test_a_box_added_on_the_topic_is_in_the_planning_scene_with_its_shape_and_pose(ros, cell):
    node, _ = cell
    _send(ros, _box("crate", (0.9, 0.3, 0.5), size=0.2, quat=(0.0, 0.0, math.sin(0.25), math.cos(0.25))))
    assert wait_for(lambda: "crate" in _world(node), 5.0)
    obstacle = _world(node)["crate"]
    assert obstacle.shape == "box" and obstacle.params == (0.2, 0.2, 0.2)
    assert np.allclose(obstacle.xyz, (0.9, 0.3, 0.5)) and np.allclose(obstacle.rpy, (0.0, 0.0, 0.5))
    scene = _scene(ros)
    assert scene.is_diff is False and scene.robot_model_name == node.robot.name
    assert list(scene.robot_state.joint_state.name) == list(JOINTS)
    assert np.allclose(scene.robot_state.joint_state.position, EASY_START)
    crate = {o.id: o for o in scene.world.collision_objects}["crate"]
    assert crate.header.frame_id == "base_link" and crate.operation == CollisionObject.ADD
    assert [p.type for p in crate.primitives] == [SolidPrimitive.BOX]
    assert np.allclose(crate.primitives[0].dimensions, (0.2, 0.2, 0.2))
    p, o = crate.pose.position, crate.pose.orientation
    assert np.allclose((p.x, p.y, p.z), (0.9, 0.3, 0.5))
    assert np.allclose(abs(o.z), math.sin(0.25)) and np.allclose(abs(o.w), math.cos(0.25))
    # The scene file's floor is an object of one shape; names only carry no shapes.
    named = _objects(ros, PlanningSceneComponents.WORLD_OBJECT_NAMES)
    assert set(named) == {"floor", "crate"} and not named["crate"].primitives
    _remove(ros, node, "crate")


def test_a_plan_avoids_a_box_added_across_its_straight_line(ros, cell):
    node, _ = cell
    plan = ros.client(PlanPath, "/aastar_planner/plan")
    _send(ros, _box("blocker", MIDWAY))
    assert wait_for(lambda: "blocker" in _world(node), 5.0)
    contact = CollisionChecker(node.robot, node.world_model.current.scene, margin=0.0)
    assert not verify_path(contact, np.array([EASY_START, EASY_GOAL])).ok, "the box must block the straight line"
    response = ros.call(plan, plan_request(timeout=10.0))
    assert response.error_code == PlanPath.Response.SUCCESS, response.message
    _, positions, _ = trajectory_arrays(response.trajectory)
    report = verify_path(contact, positions)
    assert report.ok, report.reason
    _remove(ros, node, "blocker")


def test_move_append_and_remove_keep_an_objects_shapes_together(ros, cell):
    node, scene = cell
    duo = _object("duo", (0.5, -0.8, 0.6), [(SolidPrimitive.BOX, (0.1, 0.2, 0.3)), (SolidPrimitive.SPHERE, (0.05,))],
                  [(0.0, 0.0, 0.0), (0.0, 0.0, 0.3)])
    _send(ros, duo)
    assert wait_for(lambda: {"duo/0", "duo/1"} <= set(_world(node)), 5.0)
    assert np.allclose(_world(node)["duo/1"].xyz, (0.5, -0.8, 0.9))
    # MOVE: the object goes to the new pose, its sphere stays 0.3 m above its box (rotated with it).
    turn = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))    # 90 degrees about x
    _send(ros, _object("duo", (0.4, -0.9, 0.7), operation=CollisionObject.MOVE, quat=turn))
    assert wait_for(lambda: "duo/0" in _world(node) and np.allclose(_world(node)["duo/0"].xyz, (0.4, -0.9, 0.7)), 5)
    assert np.allclose(_world(node)["duo/1"].xyz, (0.4, -1.2, 0.7))
    # APPEND: a cylinder posed in the message's frame joins; the object keeps its pose.
    _send(ros, _object("duo", (0.4, -0.9, 1.0), [(SolidPrimitive.CYLINDER, (0.2, 0.03))], [(0.0, 0.0, 0.0)],
                       operation=CollisionObject.APPEND))
    assert wait_for(lambda: "duo/2" in _world(node), 5.0)
    assert _world(node)["duo/2"].params == (0.03, 0.2) and np.allclose(_world(node)["duo/2"].xyz, (0.4, -0.9, 1.0))
    got = _objects(ros)["duo"]
    assert [p.type for p in got.primitives] == [SolidPrimitive.BOX, SolidPrimitive.SPHERE, SolidPrimitive.CYLINDER]
    assert np.allclose((got.pose.position.x, got.pose.position.y, got.pose.position.z), (0.4, -0.9, 0.7))
    sphere = got.primitive_poses[1].position
    assert np.allclose((sphere.x, sphere.y, sphere.z), (0.0, 0.0, 0.3))
    assert np.allclose(got.primitives[2].dimensions, (0.2, 0.03))     # MoveIt's order: height, radius
    # A mesh ADD, then REMOVE of both.
    mesh = CollisionObject(id="tetra", operation=CollisionObject.ADD, pose=_pose((1.0, 1.0, 0.2)))
    mesh.header.frame_id = "base_link"
    mesh.meshes, mesh.mesh_poses = [_tetrahedron()], [_pose()]
    _send(ros, mesh)
    assert wait_for(lambda: "tetra" in _world(node), 5.0)
    tetra = _objects(ros)["tetra"]
    assert len(tetra.meshes) == 1 and len(tetra.meshes[0].triangles) == 4
    _remove(ros, node, "duo")
    _remove(ros, node, "tetra")
    assert set(_world(node)) == {"floor"}


def test_apply_planning_scene_diff_and_full_scene(ros, cell):
    node, _ = cell
    assert _apply(ros, _diff(_box("a", (0.9, -0.6, 0.3)), _box("b", (0.9, 0.6, 0.3))))
    assert {"a", "b", "floor"} == set(_world(node))
    # A diff that fails in its second object changes nothing, not even its first.
    version = node.world_model.current.version
    assert not _apply(ros, _diff(_box("c", (0.9, 0.0, 1.4)), CollisionObject(id="nope",
                                                                             operation=CollisionObject.REMOVE)))
    assert node.world_model.current.version == version and "c" not in _world(node)
    # A full scene replaces the world objects: here with the floor as get_planning_scene gave it, and "c".
    floor = _objects(ros)["floor"]
    assert _apply(ros, _diff(floor, _box("c", (0.9, 0.0, 1.4)), is_diff=False))
    assert set(_world(node)) == {"floor", "c"}
    assert np.allclose(_world(node)["floor"].xyz, (0.0, 0.0, -0.05))
    assert _apply(ros, _diff(CollisionObject(id="c", operation=CollisionObject.REMOVE)))
    assert set(_world(node)) == {"floor"}


def test_monitored_planning_scene_is_latched_and_follows_every_change(ros, cell):
    node, _ = cell
    scenes = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros.keep(ros.client_node.create_subscription(PlanningScene, "/monitored_planning_scene", scenes.append, qos))
    assert wait_for(lambda: scenes, 5.0), "no latched scene for a late subscriber"
    assert {o.id for o in scenes[-1].world.collision_objects} == {"floor"} and not scenes[-1].is_diff
    _send(ros, _box("watched", (0.9, 0.0, 1.2)))
    assert wait_for(lambda: "watched" in {o.id for o in scenes[-1].world.collision_objects}, 5.0)
    box = {o.id: o for o in scenes[-1].world.collision_objects}["watched"]
    assert np.allclose(box.primitives[0].dimensions, (0.1, 0.1, 0.1))
    _remove(ros, node, "watched")
    assert wait_for(lambda: "watched" not in {o.id for o in scenes[-1].world.collision_objects}, 5.0)


def _validity(ros, q=None, names=JOINTS, group="manipulator", is_diff=False, constraints=()):
    request = GetStateValidity.Request(group_name=group)
    if q is not None:
        request.robot_state.joint_state = joint_state(names, q)
    request.robot_state.is_diff = is_diff
    request.constraints.joint_constraints = list(constraints)
    return ros.call(ros.client(GetStateValidity, "/check_state_validity"), request)


def test_check_state_validity_names_the_colliding_link_and_object(ros, cell):
    node, _ = cell
    free = _validity(ros, EASY_GOAL)
    assert free.valid and not free.contacts
    tool = node.robot.frame_position(EASY_GOAL, "link_6")
    two = _object("pair", tool, [(SolidPrimitive.SPHERE, (0.06,)), (SolidPrimitive.BOX, (0.05, 0.05, 0.05))],
                  [(0.0, 0.0, 0.0), (1.5, 1.5, 0.3)])
    assert _apply(ros, _diff(two))
    hit = _validity(ros, EASY_GOAL)
    assert not hit.valid and hit.contacts
    assert {(c.body_type_1, c.contact_body_2, c.body_type_2) for c in hit.contacts} == {
        (ContactInformation.ROBOT_LINK, "pair", ContactInformation.WORLD_OBJECT)}
    expected = {c.body_1 for c in node.world_model.current.checker.contacts(EASY_GOAL)}
    assert {c.contact_body_1 for c in hit.contacts} == expected and "link_5" in expected
    # Joints left out are the current state (EASY_START, where the sphere is not); is_diff with none is that state.
    joint_5 = JointConstraint(joint_name="joint_5", position=EASY_START[4], tolerance_above=1e-6,
                              tolerance_below=1e-6, weight=1.0)
    partial = _validity(ros, EASY_START[:3], names=JOINTS[:3], constraints=[joint_5])
    assert partial.valid and partial.constraint_result[0].result
    assert _validity(ros, None, is_diff=True).valid
    assert not _validity(ros, None, is_diff=False).valid     # MoveIt refuses an empty state that is no diff
    _remove(ros, node, "pair")


def test_check_state_validity_limits_constraints_and_groups(ros, cell):
    node, _ = cell
    above = list(EASY_START)
    above[1] = float(node.robot.upper[1]) + 0.1
    assert not _validity(ros, above).valid
    met = JointConstraint(joint_name="joint_1", position=0.05, tolerance_above=0.1, tolerance_below=0.1, weight=1.0)
    missed = JointConstraint(joint_name="joint_2", position=1.0, tolerance_above=0.1, tolerance_below=0.1, weight=1.0)
    answer = _validity(ros, EASY_START, constraints=[met, missed])
    assert not answer.valid and [r.result for r in answer.constraint_result] == [True, False]
    assert np.allclose([r.distance for r in answer.constraint_result], [0.05, 0.7])
    assert _validity(ros, EASY_START, constraints=[met]).valid
    assert _validity(ros, EASY_START, group="").valid
    log = LogWatch(ros, "aastar_planner")
    assert not _validity(ros, EASY_START, group="arm").valid
    request = GetStateValidity.Request(group_name="manipulator")
    request.robot_state.joint_state = joint_state(JOINTS, EASY_START)
    request.constraints.position_constraints = [PositionConstraint(link_name="load_point")]
    assert not ros.call(ros.client(GetStateValidity, "/check_state_validity"), request).valid
    assert not _validity(ros, EASY_START, names=JOINTS[:5] + ("gripper",)).valid
    assert wait_for(lambda: log.matching("group_name 'arm'") and log.matching("position_constraints not supported")
                    and log.matching("'gripper' is not a joint"), 5.0)


def test_a_pose_on_a_robot_link_is_taken_at_the_current_state(ros, cell):
    node, scene = cell
    ok, message = scene.apply_collision_object(_box("held", (0.0, 0.0, 0.2), frame="load_point"))
    assert ok, message
    expected = node.robot.frame_placement(EASY_START, "load_point").act(np.array([0.0, 0.0, 0.2]))
    assert np.allclose(_world(node)["held"].xyz, expected)
    _remove(ros, node, "held")


def test_malformed_objects_leave_the_world_unchanged(ros, cell, monkeypatch):
    node, scene = cell
    version = node.world_model.current.version
    bad_mesh = CollisionObject(id="broken", operation=CollisionObject.ADD, pose=_pose((1.0, 0.0, 0.5)))
    bad_mesh.meshes = [_tetrahedron(((0, 1, 2), (0, 1, 7)))]
    cases = {
        "frame 'camera_link'": _box("far", (1.0, 0.0, 0.5), frame="camera_link"),
        "pose: position": _box("nan", (1.0, math.nan, 0.5)),
        "meshes[0]: obstacle 'broken': triangle 1 indexes vertex [0, 1, 7]": bad_mesh,
        "primitives[0]: obstacle 'cone': primitive CONE is not supported":
            _object("cone", (1.0, 0.0, 0.5), [(SolidPrimitive.CONE, (0.2, 0.1))]),
        "primitives[0]: obstacle 'flat': a BOX needs 3 dimensions":
            _object("flat", (1.0, 0.0, 0.5), [(SolidPrimitive.BOX, (0.2, 0.1))]),
        "no primitives and no meshes": _object("empty", (1.0, 0.0, 0.5)),
        "MOVE: no world object": _object("ghost", operation=CollisionObject.MOVE),
        "REMOVE: no world object": CollisionObject(id="ghost", operation=CollisionObject.REMOVE),
        "operation: unknown value 9": _box("odd", (1.0, 0.0, 0.5), operation=9),
        "intersects the fixed robot link 'base_link'": _box("inside", (0.0, 0.0, 0.1)),
    }
    for expected, msg in cases.items():
        ok, message = scene.apply_collision_object(msg)
        assert not ok and expected in message and "the world is unchanged" in message, (expected, message)
    # A mesh above the limit is refused before any of it is converted.
    monkeypatch.setattr(scene_conversions, "MAX_MESH_TRIANGLES", 3)
    big = CollisionObject(id="big", operation=CollisionObject.ADD, meshes=[_tetrahedron()])
    ok, message = scene.apply_collision_object(big)
    assert not ok and "meshes[0]: 4 triangles, more than the 3" in message
    # Two objects whose shape names would be the same obstacle name.
    assert scene.apply_collision_object(_box("w/1", (1.0, 0.0, 0.5)))[0]
    version = node.world_model.current.version
    ok, message = scene.apply_collision_object(_object("w", (1.0, 1.0, 0.5), [(SolidPrimitive.SPHERE, (0.1,))] * 2))
    assert not ok and "shape name 'w/1' is already used by world object 'w/1'" in message
    assert node.world_model.current.version == version
    # On the topic (no reply): a warning naming the object, the field and the fault; the node goes on.
    log = LogWatch(ros, "aastar_planner")
    _send(ros, _box("far", (1.0, 0.0, 0.5), frame="camera_link"))
    assert wait_for(lambda: log.matching("collision object 'far': header.frame_id: pose frame 'camera_link'"), 5.0)
    assert node.world_model.current.version == version
    assert scene.apply_collision_object(CollisionObject(id="w/1", operation=CollisionObject.REMOVE))[0]
    assert set(_world(node)) == {"floor"}


def test_ignored_parts_of_a_planning_scene_are_named_once(ros, cell):
    node, scene = cell
    log = LogWatch(ros, "aastar_planner")
    diff = _diff()
    diff.object_colors = [ObjectColor(id="x")]
    diff.allowed_collision_matrix.entry_names = ["link_6"]
    for _ in range(2):
        ok, message = scene.apply_diff(diff)
        assert ok, message
    assert wait_for(lambda: log.matching("object_colors ignored") and log.matching("allowed_collision_matrix"), 5.0)
    assert len(log.matching("object_colors ignored")) == 1


def test_the_world_remains_one_for_the_nodes_own_service(ros, cell):
    """~/set_obstacles and collision_object edit one world: each sees the other's objects."""
    from aastar_interfaces.srv import SetObstacles

    node, scene = cell
    assert scene.apply_collision_object(_object("pair", (1.0, 0.5, 0.5), [(SolidPrimitive.SPHERE, (0.05,))] * 2,
                                                [(0, 0, 0), (0, 0, 0.2)]))[0]
    set_obstacles = ros.client(SetObstacles, "/aastar_planner/set_obstacles")
    answer = ros.call(set_obstacles, SetObstacles.Request(
        names=["post"], primitives=[SolidPrimitive(type=SolidPrimitive.CYLINDER, dimensions=[0.5, 0.05])],
        poses=[_pose((1.0, -0.5, 0.5))], append=True))
    assert answer.success, answer.message
    objects = _objects(ros)
    assert set(objects) == {"floor", "pair", "post"} and len(objects["pair"].primitives) == 2
    assert scene.apply_collision_object(CollisionObject(operation=CollisionObject.REMOVE))[0]   # empty id: all
    assert _world(node) == {}
    floor = _box("floor", (0.0, 0.0, -0.05))
    floor.primitives[0].dimensions = [4.0, 4.0, 0.1]
    assert scene.apply_collision_object(floor)[0]
