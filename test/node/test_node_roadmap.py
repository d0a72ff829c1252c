"""The roadmap through the node over DDS: answered again from it, its markers, ~/reset_roadmap, a restart, a bad
file."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from aastar_interfaces.srv import PlanPath
from aastar_ros import paths
from aastar_ros.experience import RoadmapStore
from aastar_ros.node.conversions import trajectory_arrays
from aastar_ros.node.planner_node import ConfigError
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.experience import ExperienceOptions
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.verify import verify_path
from node_harness import plan_request, wait_for

R = PlanPath.Response
TASKS = load_tasks(paths.config_dir() / "tasks" / "table.yaml")
TASK = TASKS.tasks[1]   # around_box_wrist: no straight motion, a search of a few dozen expansions


@pytest.fixture(scope="module")
def contact():
    return CollisionChecker(RobotModel.manutec_r2(), TASKS.scene())


def sure(node):
    """Give the node's roadmap query a head start it never uses up: who answers does not depend on the machine."""
    node.experience.options = ExperienceOptions(plain_first=0, head_start=5.0)
    return node


def sound(response, contact, start, goal) -> bool:
    _, positions, _ = trajectory_arrays(response.trajectory)
    assert np.array_equal(positions[0], start) and np.array_equal(positions[-1], goal)
    report = verify_path(contact, positions)
    assert report.ok, report.reason
    return True


class Latest:
    """The latest MarkerArray on the roadmap topic (transient local, as a late RViz would subscribe)."""

    def __init__(self, ros, namespace=""):
        self.messages = []
        self.sub = ros.client_node.create_subscription(
            MarkerArray, f"{namespace}/aastar_planner/roadmap_markers", self.messages.append,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        ros.keep(self.sub)   # destroyed with the harness: see test_node_services

    def points(self, ns):
        if not self.messages:
            return None
        return sum(len(m.points) for m in self.messages[-1].markers if m.ns == ns and m.action == Marker.ADD)


def test_a_task_asked_again_is_answered_by_the_roadmap_shown_and_reset(ros, tmp_path, contact):
    node = sure(ros.start_planner("one", scene_file="table.yaml", matrix_file=str(tmp_path / "m.json"),
                                  timeout=10.0))
    assert node.roadmap_file == tmp_path / "m_roadmap.sqlite"
    client = ros.client(PlanPath, "/one/aastar_planner/plan")
    markers = Latest(ros, "/one")
    assert wait_for(lambda: markers.messages, 5.0), "no latched roadmap markers at start-up"
    assert markers.points("roadmap_nodes") == 0 and markers.messages[-1].markers[0].action == Marker.DELETEALL

    first = ros.call(client, plan_request(TASK.start, TASK.goal, learn=True, timeout=10.0))
    assert first.error_code == R.SUCCESS, first.message
    assert first.answered_by == "initial_matrix" and first.expansions > 0 and first.learning_step == 1
    # The size is the roadmap's before this path: it is journaled and added after the answer.
    assert (first.roadmap_nodes, first.roadmap_edges) == (0, 0) and "added after the answer" in first.message
    sound(first, contact, TASK.start, TASK.goal)

    again = ros.call(client, plan_request(TASK.start, TASK.goal, learn=True, timeout=10.0))
    assert again.error_code == R.SUCCESS, again.message
    assert again.answered_by == "roadmap" and again.matrix_used == "roadmap", again.message
    assert "answered by the roadmap" in again.message and again.learning_step == 1   # no search, no learning step
    assert again.roadmap_nodes >= 2 and again.roadmap_edges >= 1    # the first answer's path
    sound(again, contact, TASK.start, TASK.goal)

    # The markers follow the roadmap: one sphere per node, two line ends per edge.
    size = node.experience.store.snapshot()
    assert wait_for(lambda: markers.points("roadmap_nodes") == size.node_count, 5.0), markers.points("roadmap_nodes")
    assert markers.points("roadmap_edges") == 2 * size.edge_count

    reset = ros.call(ros.client(Trigger, "/one/aastar_planner/reset_roadmap"), Trigger.Request())
    assert reset.success and "kept as" in reset.message, reset.message
    assert list(tmp_path.glob("m_roadmap.sqlite.backup-*"))
    assert wait_for(lambda: markers.points("roadmap_nodes") == 0, 5.0)
    after = ros.call(client, plan_request(TASK.start, TASK.goal, timeout=10.0))
    assert after.error_code == R.SUCCESS and after.answered_by.endswith("_matrix") and after.expansions > 0
    ros.stop_planner(node)


def test_the_roadmap_survives_a_restart_and_a_second_node_shares_it(ros, tmp_path, contact):
    roadmap = tmp_path / "shared.sqlite"
    node = ros.start_planner("two", scene_file="table.yaml", matrix_file=str(tmp_path / "a.json"),
                             **{"roadmap.file": str(roadmap)})
    client = ros.client(PlanPath, "/two/aastar_planner/plan")
    first = ros.call(client, plan_request(TASK.start, TASK.goal, timeout=10.0))
    assert first.error_code == R.SUCCESS and first.answered_by == "initial_matrix"
    other = sure(ros.start_planner("three", scene_file="table.yaml", matrix_file=str(tmp_path / "b.json"),
                                   **{"roadmap.file": str(roadmap)}))
    answer = ros.call(ros.client(PlanPath, "/three/aastar_planner/plan"),
                      plan_request(TASK.start, TASK.goal, timeout=10.0))
    assert answer.error_code == R.SUCCESS and answer.answered_by == "roadmap", answer.message
    sound(answer, contact, TASK.start, TASK.goal)
    ros.stop_planner(other)
    ros.stop_planner(node)
    restarted = sure(ros.start_planner("two", scene_file="table.yaml", matrix_file=str(tmp_path / "a.json"),
                                       **{"roadmap.file": str(roadmap)}))
    again = ros.call(ros.client(PlanPath, "/two/aastar_planner/plan"),
                     plan_request(TASK.goal, TASK.start, timeout=10.0))   # the way back: the same edges
    assert again.error_code == R.SUCCESS and again.answered_by == "roadmap", again.message
    assert again.roadmap_nodes >= answer.roadmap_nodes
    sound(again, contact, TASK.goal, TASK.start)
    ros.stop_planner(restarted)


def test_a_corrupt_roadmap_is_moved_aside_and_the_node_serves(ros, tmp_path):
    bad = tmp_path / "m_roadmap.sqlite"
    bad.write_bytes(b"\x00garbage" * 512)
    node = ros.start_planner("four", scene_file="table.yaml", matrix_file=str(tmp_path / "m.json"))
    moved = node.experience.store.quarantined
    assert len(moved) == 1 and moved[0].read_bytes().startswith(b"\x00garbage")
    response = ros.call(ros.client(PlanPath, "/four/aastar_planner/plan"), plan_request(TASK.start, TASK.goal))
    assert response.error_code == R.SUCCESS
    assert wait_for(lambda: node.experience.store.snapshot().node_count >= 2, 5.0), "the path was not added"
    ros.stop_planner(node)


def test_without_the_roadmap_the_node_neither_reads_nor_writes_one(ros, tmp_path):
    node = ros.start_planner("five", scene_file="table.yaml", matrix_file=str(tmp_path / "m.json"),
                             **{"roadmap.enabled": False})
    assert node.experience is None
    for _ in range(2):
        response = ros.call(ros.client(PlanPath, "/five/aastar_planner/plan"), plan_request(TASK.start, TASK.goal))
        assert response.error_code == R.SUCCESS and response.answered_by == "initial_matrix"
        assert (response.roadmap_nodes, response.roadmap_edges) == (0, 0)
    assert not list(tmp_path.glob("*.sqlite*"))
    assert not ros.client_node.count_services("/five/aastar_planner/reset_roadmap")
    ros.stop_planner(node)


@pytest.mark.parametrize("name, value, words", [("roadmap.max_nodes", 1, "roadmap.max_nodes must be >= 2"),
                                                 ("roadmap.merge_radius", 0.0, "roadmap.merge_radius must be")])
def test_bad_roadmap_parameters_name_themselves(ros, tmp_path, name, value, words):
    with pytest.raises(ConfigError, match=words):
        ros.start_planner("six", matrix_file=str(tmp_path / "m.json"), **{name: value})


def test_a_node_that_fails_to_start_or_never_gets_a_mesh_leaves_no_folder(ros, tmp_path, monkeypatch):
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with pytest.raises(ConfigError, match="roadmap.max_nodes must be >= 2"):
        ros.start_planner("six", matrix_file=str(tmp_path / "m.json"), **{"roadmap.max_nodes": 1})
    node = ros.start_planner("six", scene_file="table.yaml", matrix_file=str(tmp_path / "m2.json"))
    assert not list(tmp_path.glob("aastar_meshes_*"))
    folder = node.mesh_dir
    assert folder.is_dir() and folder.parent == tmp_path
    ros.stop_planner(node)
    assert not folder.exists()


def test_a_roadmap_of_another_joint_set_is_kept_aside(ros, tmp_path):
    store = RoadmapStore(tmp_path / "m_roadmap.sqlite", "other_robot", ["a", "b"], log=lambda *a: None)
    store.add_path([[0.0, 0.0], [1.0, 1.0]])
    store.close()
    node = ros.start_planner("seven", scene_file="table.yaml", matrix_file=str(tmp_path / "m.json"))
    assert node.experience.store.quarantined[0].name.startswith("m_roadmap.sqlite.foreign-")
    ros.stop_planner(node)
