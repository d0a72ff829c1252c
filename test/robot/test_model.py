"""The manutec r2 URDF, its joint limits file, and loading robots from example-robot-data."""

import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import yaml
import yourdfpy

from aastar_ros.robot.errors import RobotError
from aastar_ros.robot.model import MANUTEC_URDF, RobotModel, data_path

NAMES = tuple(f"joint_{i}" for i in range(1, 7))
TAG = re.compile(r"\[(r3-DFVLR|r3-MA|r3-MSL|EST)[^\]]*\]")


def test_pinocchio_loads_six_named_joints_with_datasheet_limits(r2):
    assert r2.joint_names == NAMES
    np.testing.assert_allclose(r2.upper, [2.97, 2.01, 2.86, 2.97, 1.92, 2.97])
    np.testing.assert_allclose(r2.lower, -r2.upper)
    np.testing.assert_allclose(r2.velocity, [3.0, 1.5, 5.2, 3.1, 3.1, 3.1])
    np.testing.assert_allclose(r2.model.effortLimit, [945, 1890, 540, 180, 160, 65])


def test_yourdfpy_validates_the_urdf():
    urdf = yourdfpy.URDF.load(str(MANUTEC_URDF), load_meshes=False)
    assert urdf.validate()
    assert [j for j in urdf.actuated_joint_names] == list(NAMES)


def test_zero_pose_points_straight_up_with_the_flange_at_1_78_m(r2):
    np.testing.assert_allclose(r2.frame_position(np.zeros(6), "flange"), [0, 0, 1.78], atol=1e-12)
    np.testing.assert_allclose(r2.frame_position(np.zeros(6), "load_point"), [0, 0, 1.88], atol=1e-12)
    # Joint 2 positive tips the arm forward (+x) about the shoulder at 0.40 m.
    p = r2.frame_position([0, np.pi / 2, 0, 0, 0, 0], "flange")
    np.testing.assert_allclose(p, [1.38, 0, 0.40], atol=1e-9)


def test_inertials_of_links_2_to_5_match_the_datasheet(r2):
    full = pin.buildModelFromUrdf(str(MANUTEC_URDF))
    masses = [full.inertias[full.getJointId(f"joint_{i}")].mass for i in range(2, 6)]
    np.testing.assert_allclose(masses, [56.5, 26.4, 28.7, 5.2])


def test_every_number_in_the_urdf_has_a_provenance_comment():
    root = ET.parse(str(MANUTEC_URDF), ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))).getroot()
    for elem in root:
        if elem.tag not in ("link", "joint"):
            continue
        numbers = [v for e in elem.iter() if isinstance(e.tag, str) for k, v in e.attrib.items()
                   if k not in ("name", "link") and re.search(r"[1-9]", v) and k != "xyz" or
                   (k == "xyz" and e.tag == "origin" and re.search(r"[1-9]", v))]
        comments = " ".join(e.text for e in elem.iter() if e.tag is ET.Comment)
        if numbers:
            assert TAG.search(comments), f"{elem.tag} {elem.get('name')!r} has numbers {numbers} without a source tag"


def test_joint_limits_yaml_mirrors_velocities_and_gives_accelerations(r2):
    data = yaml.safe_load(data_path("config", "joint_limits.yaml").read_text())["joint_limits"]
    assert list(data) == list(NAMES)
    np.testing.assert_allclose([data[n]["max_velocity"] for n in NAMES], r2.velocity)
    np.testing.assert_allclose([data[n]["max_acceleration"] for n in NAMES], [10, 8.5, 10, 30, 30, 30])
    assert all(data[n]["has_acceleration_limits"] and data[n]["has_velocity_limits"] for n in NAMES)


def test_example_robots_load_with_their_chain_as_planned_joints():
    ur5 = RobotModel.example_robot("ur5")
    assert ur5.dof == 6 and ur5.joint_names[0] == "shoulder_pan_joint"
    panda = RobotModel.example_robot("panda")
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert set(panda.locked) == {"panda_finger_joint1", "panda_finger_joint2"}


def test_bad_robot_input_names_the_file_or_joint(tmp_path, r2):
    with pytest.raises(RobotError, match="URDF file not found"):
        RobotModel.from_urdf(tmp_path / "none.urdf")
    with pytest.raises(RobotError, match="no joint named 'elbow'"):
        RobotModel.from_urdf(MANUTEC_URDF, joints=["joint_1", "elbow"])
    with pytest.raises(RobotError, match="must have 6 values"):
        r2.as_vector([0, 0, 0])
    assert r2.limit_violation(np.array([0, 0, -3.0, 0, 0, 0])) == \
        "joint_3 = -3.000 rad is below its lower limit -2.860 rad"
