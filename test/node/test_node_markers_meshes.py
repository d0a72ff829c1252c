"""~/planned_path markers of each plan (latched, replaced by the next), and mesh obstacles in ~/set_obstacles."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from geometry_msgs.msg import Point, Pose
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from shape_msgs.msg import Mesh, MeshTriangle
from visualization_msgs.msg import Marker, MarkerArray

from aastar_interfaces.srv import PlanPath, SetObstacles
from aastar_ros.node.conversions import trajectory_arrays
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.scene import load_scene
from aastar_ros import paths
from node_harness import EASY_GOAL, EASY_START, plan_request, wait_for

R = PlanPath.Response
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(scope="module")
def planner(ros, tmp_path_factory):
    node = ros.start_planner(namespace="viz", scene_file="free.yaml", timeout=5.0,
                             matrix_file=str(tmp_path_factory.mktemp("viz") / "matrix.json"))
    return node, ros.client(PlanPath, "/viz/aastar_planner/plan"), ros.client(SetObstacles,
                                                                            "/viz/aastar_planner/set_obstacles")


def _late_markers(ros, topic: str, stamp=None) -> MarkerArray:
    """Subscribe now (after the publication) and return the latched MarkerArray (the one stamped `stamp`, if given:
    a plan's markers are published just after its answer, stamped as its trajectory)."""
    got, event = [], threading.Event()

    def on_message(msg):
        if stamp is None or (msg.markers and msg.markers[-1].header.stamp == stamp):
            got.append(msg)
            event.set()

    sub = ros.client_node.create_subscription(MarkerArray, topic, on_message, LATCHED)
    ros.keep(sub)
    assert event.wait(5.0), f"no latched message on {topic}" + (f" stamped {stamp}" if stamp is not None else "")
    return got[-1]


def test_planned_path_is_latched_and_replaced_by_each_plan(ros, planner):
    node, plan, _ = planner
    robot = node.robot
    for start, goal in ((EASY_START, EASY_GOAL), (EASY_GOAL, (-0.5, 0.4, 1.3, 0.0, 0.6, 0.3))):
        response = ros.call(plan, plan_request(start=start, goal=goal))
        assert response.error_code == R.SUCCESS, response.message
        markers = _late_markers(ros, "/viz/aastar_planner/planned_path", response.trajectory.header.stamp).markers
        assert markers[0].action == Marker.DELETEALL, "each plan must replace the previous plan's markers"
        line = [m for m in markers if m.ns == "tool_path"]
        assert len(line) == 1 and line[0].type == Marker.LINE_STRIP
        _times, positions, _vel = trajectory_arrays(response.trajectory)
        assert len(line[0].points) == len(positions)
        # The line runs through the tool frame (the URDF's last link) at every trajectory point, by forward kinematics.
        for point, q in zip(line[0].points[::7], positions[::7]):
            expected = robot.frame_position(q, "load_point")
            np.testing.assert_allclose([point.x, point.y, point.z], expected, atol=1e-9)
        first, last = line[0].points[0], line[0].points[-1]
        np.testing.assert_allclose([last.x, last.y, last.z], robot.frame_position(goal, "load_point"), atol=1e-9)
        np.testing.assert_allclose([first.x, first.y, first.z], robot.frame_position(start, "load_point"), atol=1e-9)
        bodies = [m for m in markers if m.ns == "robot_at_pose"]
        # Four poses of the seven collision bodies, each at its place by forward kinematics.
        assert len(bodies) == 4 * robot.geometry.ngeoms
        assert {m.id for m in bodies} == set(range(len(bodies)))
        assert all(m.header.frame_id == "base_link" for m in markers)
        assert all(m.header.stamp == response.trajectory.header.stamp for m in markers[1:])
        hand = next(m for m in bodies if m.text == f"link_6 at point {len(positions) - 1}")
        body = next(go for go in robot.geometry.geometryObjects if robot.model.frames[go.parentFrame].name == "link_6")
        placement = robot.frame_placement(goal, "link_6") * body.placement   # the box's centre
        assert hand.type == Marker.CUBE and hand.scale.z == pytest.approx(0.125)
        np.testing.assert_allclose([hand.pose.position.x, hand.pose.position.y, hand.pose.position.z],
                                   placement.translation, atol=1e-9)


def _box_mesh(size: float) -> Mesh:
    """A closed cube of edge `size` [m] around the origin: 8 vertices, 12 triangles."""
    h = size / 2
    corners = [(x, y, z) for x in (-h, h) for y in (-h, h) for z in (-h, h)]
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return Mesh(vertices=[Point(x=x, y=y, z=z) for x, y, z in corners],
                triangles=[MeshTriangle(vertex_indices=list(f)) for f in faces])


def _pose(x, y, z) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = float(x), float(y), float(z)
    return pose


def test_a_mesh_obstacle_is_checked_like_a_scene_file_mesh(ros, planner):
    node, plan, set_obstacles = planner
    tool = node.robot.frame_position(EASY_GOAL, "load_point")
    answer = ros.call(set_obstacles, SetObstacles.Request(mesh_names=["part"], meshes=[_box_mesh(0.2)],
                                                          mesh_poses=[_pose(*tool)], append=True))
    assert answer.success, answer.message
    assert node.world.scene.names == ("floor", "part")
    response = ros.call(plan, plan_request())
    assert response.error_code == R.GOAL_IN_COLLISION, response.message
    assert "part" in response.message
    # The same cube from an STL file in a scene file answers the same at the goal and beside it.
    obstacle = node.world.scene.obstacles[1]
    assert obstacle.shape == "mesh"
    from aastar_ros.robot.scene import Scene
    checker = CollisionChecker(node.robot, Scene((load_scene(paths.config_dir() / "scenes" / "free.yaml").obstacles[0],
                                                  obstacle)), margin=node.params["margin"])
    assert checker.explain(EASY_GOAL) is not None and checker.explain(EASY_START) is None
    markers = _late_markers(ros, "/viz/aastar_planner/scene_markers").markers
    part = next(m for m in markers if m.text == "part")
    assert part.type == Marker.MESH_RESOURCE and part.mesh_resource.startswith("file://")
    assert part.pose.position.x == pytest.approx(tool[0])

    bad = _box_mesh(0.2)
    bad.triangles[3].vertex_indices = [0, 1, 99]
    for request, words in [
        (SetObstacles.Request(mesh_names=["broken"], meshes=[bad], mesh_poses=[_pose(1, 1, 1)], append=True),
         ["'broken'", "triangle 3", "99", "8 vertices"]),
        (SetObstacles.Request(mesh_names=["empty"], meshes=[Mesh()], mesh_poses=[_pose(1, 1, 1)], append=True),
         ["'empty'", "no triangles"]),
        (SetObstacles.Request(mesh_names=["a", "b"], meshes=[_box_mesh(0.1)], mesh_poses=[_pose(1, 1, 1)]),
         ["one entry per mesh obstacle"]),
        (SetObstacles.Request(mesh_names=["part"], meshes=[_box_mesh(0.1)], mesh_poses=[_pose(1, 1, 1)],
                              append=True), ["'part'", "already used"]),
    ]:
        answer = ros.call(set_obstacles, request)
        assert not answer.success
        for word in words:
            assert word in answer.message, (word, answer.message)
    assert node.world.scene.names == ("floor", "part")

    # Replaced by primitives only: the mesh is gone and the goal is free again.
    from shape_msgs.msg import SolidPrimitive
    floor = SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[4.0, 4.0, 0.1])
    answer = ros.call(set_obstacles, SetObstacles.Request(names=["floor"], primitives=[floor],
                                                          poses=[_pose(0.0, 0.0, -0.05)]))
    assert answer.success and node.world.scene.names == ("floor",)
    assert wait_for(lambda: ros.call(plan, plan_request()).error_code == R.SUCCESS, timeout=10.0)
