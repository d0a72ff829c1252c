"""The robot from robot_description: parameter, latched topic (as robot_state_publisher), urdf_file, bundled."""

from __future__ import annotations

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from aastar_interfaces.srv import PlanPath
from aastar_ros.robot.errors import RobotError
from aastar_ros.robot.model import MANUTEC_SRDF, MANUTEC_URDF, EXAMPLE_ROBOTS, example_robot_data_share
from node_harness import plan_request

R = PlanPath.Response
URDF = MANUTEC_URDF.read_text()
LIMIT_1 = '<limit lower="-2.97" upper="2.97" velocity="3.0" effort="945"/>'


def _with_joint_1_limit(value: float) -> str:
    """The bundled URDF with joint_1 limited to +-value: a robot the node can only have got from this text."""
    assert URDF.count(LIMIT_1) == 1
    return URDF.replace(LIMIT_1, f'<limit lower="{-value}" upper="{value}" velocity="3.0" effort="945"/>')


def _latched(ros, topic: str, text: str):
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher = ros.client_node.create_publisher(String, topic, qos)
    publisher.publish(String(data=text))
    ros.keep(publisher)
    return publisher


def test_urdf_delivered_only_by_the_topic(ros, tmp_path):
    """As robot_state_publisher publishes it: latched, before the node starts; it wins over urdf_file."""
    _latched(ros, "/rsp/robot_description", _with_joint_1_limit(1.5))
    ur5 = example_robot_data_share() / EXAMPLE_ROBOTS["ur5"][0]
    # A long wait costs nothing here: it ends when the message arrives.
    node = ros.start_planner(namespace="rsp", scene_file="free.yaml", urdf_file=str(ur5),
                             robot_description_timeout=10.0, matrix_file=str(tmp_path / "m.json"))
    try:
        assert node.names == tuple(f"joint_{i}" for i in range(1, 7)), "the topic's robot, not urdf_file's UR5"
        assert node.robot.upper[0] == 1.5 and node.robot.lower[0] == -1.5
        assert node.robot.urdf_path is None
        assert "URDF from the robot_description topic" in node.robot_source
        # The bundled SRDF applies: the text is the bundled robot (its name).
        assert "SRDF from the bundled" in node.robot_source
        assert len(node.robot.geometry.collisionPairs) == 6
        client = ros.client(PlanPath, "/rsp/aastar_planner/plan")
        assert ros.call(client, plan_request()).error_code == R.SUCCESS
        response = ros.call(client, plan_request(goal=(1.6, 0.5, 1.0, 0.0, 0.8, 0.0)))
        assert response.error_code == R.GOAL_STATE_INVALID and "1.500" in response.message
    finally:
        ros.stop_planner(node)


def test_the_parameter_wins_over_the_topic_and_the_srdf_comes_by_its_topic(ros, tmp_path):
    _latched(ros, "/both/robot_description", _with_joint_1_limit(1.5))
    # An SRDF that disables nothing: every one of the 21 link pairs of the seven bodies is checked.
    srdf = '<?xml version="1.0"?><robot name="manutec_r2"></robot>'
    _latched(ros, "/both/robot_description_semantic", srdf)
    node = ros.start_planner(namespace="both", scene_file="free.yaml", robot_description=_with_joint_1_limit(1.4),
                             robot_description_timeout=10.0, matrix_file=str(tmp_path / "m.json"))
    try:
        assert node.robot.upper[0] == 1.4
        assert "URDF from the robot_description parameter" in node.robot_source
        assert "SRDF from the robot_description_semantic topic" in node.robot_source
        # Pairs on one joint after the reduction are dropped: adjacent links still collide with each other.
        assert len(node.robot.geometry.collisionPairs) > 6
    finally:
        ros.stop_planner(node)


def test_without_parameter_topic_or_file_the_bundled_robot(ros, tmp_path):
    node = ros.start_planner(namespace="plain", scene_file="free.yaml", matrix_file=str(tmp_path / "m.json"))
    try:
        assert f"URDF from the bundled {MANUTEC_URDF}" in node.robot_source
        assert f"SRDF from {MANUTEC_SRDF} (next to the URDF)" in node.robot_source
    finally:
        ros.stop_planner(node)


BAD = [
    ("a mesh that cannot be found", URDF.replace('<box size="0.15 0.15 0.15"/>',
                                                 '<mesh filename="package://no_such_pkg/meshes/elbow.stl"/>'),
     ["link 'link_3'", "package://no_such_pkg/meshes/elbow.stl", "not found", "no_such_pkg"]),
    ("a continuous joint on the chain", URDF.replace('<joint name="joint_4" type="revolute">',
                                                     '<joint name="joint_4" type="continuous">'),
     ["joint 'joint_4'", "continuous"]),
    ("a revolute joint without limits", URDF.replace(
        '<limit lower="-2.97" upper="2.97" velocity="3.0" effort="945"/>', ''), ["joint 'joint_1'", "limits"]),
    ("no joint that moves", '<robot name="box"><link name="base"/><link name="top"/>'
                            '<joint name="weld" type="fixed"><parent link="base"/><child link="top"/></joint></robot>',
     ["no serial chain of revolute or prismatic joints", "'base'"]),
    ("not XML", URDF[:200], ["not valid XML"]),
]


@pytest.mark.parametrize("label,text,words", BAD, ids=[b[0] for b in BAD])
def test_a_urdf_that_cannot_be_planned_for_stops_start_up_naming_the_element(ros, tmp_path, label, text, words):
    with pytest.raises(RobotError) as info:
        ros.start_planner(namespace="bad", scene_file="free.yaml", robot_description=text,
                          robot_description_timeout=0.0, matrix_file=str(tmp_path / "m.json"))
    message = str(info.value)
    assert "the robot_description parameter" in message, message
    for word in words:
        assert word in message, (label, word, message)
