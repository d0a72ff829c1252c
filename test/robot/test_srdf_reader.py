"""The SRDF's groups, end effector and named states: read exactly, and the bundled ones fit the robot and scenes."""

import math

import numpy as np
import pytest

from aastar_ros import paths
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.errors import RobotError
from aastar_ros.robot.model import MANUTEC_SRDF, RobotModel
from aastar_ros.robot.scene import load_scene
from aastar_ros.robot.srdf import EndEffector, Group, GroupState, parse_srdf
from aastar_ros.robot.srdf_tool import compute_disabled_pairs, parse_state, render_srdf

HAND_BUILT = """<?xml version="1.0"?>
<robot name="two_link">
  <group name="arm">
    <chain base_link="base" tip_link="tip"/>
    <joint name="a"/>
    <joint name="b"/>
  </group>
  <group name="hand"><link name="tip"/></group>
  <group name="both"><group name="arm"/><group name="hand"/></group>
  <group_state name="home" group="arm"><joint name="a" value="0"/><joint name="b" value="0"/></group_state>
  <group_state name="bent" group="arm"><joint name="b" value="-1.25"/><joint name="a" value="0.5"/></group_state>
  <end_effector name="gripper" parent_link="tip" group="hand" parent_group="arm"/>
  <disable_collisions link1="base" link2="tip" reason="Never"/>
</robot>
"""


def test_a_hand_built_srdf_is_read_exactly():
    s = parse_srdf(HAND_BUILT)
    assert s.robot == "two_link"
    assert s.group_names == ("arm", "hand", "both")
    assert s.group("arm") == Group("arm", joints=("a", "b"), chains=(("base", "tip"),))
    assert s.group("arm").tip_link == "tip" and s.group("arm").base_link == "base"
    assert s.group("hand") == Group("hand", links=("tip",)) and s.group("hand").tip_link is None
    assert s.group("both").subgroups == ("arm", "hand")
    assert s.end_effectors == (EndEffector("gripper", "hand", "tip", "arm"),)
    assert s.state("bent") == GroupState("bent", "arm", (("b", -1.25), ("a", 0.5)))
    assert s.state("bent").vector(("a", "b")) == (0.5, -1.25)
    assert [x.name for x in s.states_of("arm")] == ["home", "bent"] and s.states_of("hand") == ()


def test_lookups_name_what_there_is():
    s = parse_srdf(HAND_BUILT)
    with pytest.raises(RobotError, match=r"no group 'manipulator' \(groups: arm, hand, both\)"):
        s.group("manipulator")
    with pytest.raises(RobotError, match=r"no group_state 'ready' .*home \(arm\), bent \(arm\)"):
        s.state("ready")
    with pytest.raises(RobotError, match="no group_state 'home' of group 'hand'"):
        s.state("home", group="hand")
    with pytest.raises(RobotError, match="'bent' of group 'arm' has no value for c"):
        s.state("bent").vector(("a", "b", "c"))


@pytest.mark.parametrize("text, message", [
    ("<robot", "not valid XML"),
    ("<model/>", "root element is <model>"),
    ('<robot><group><joint name="a"/></group></robot>', "<group> lacks the attribute 'name'"),
    ('<robot><group name="g"><chain base_link="b"/></group></robot>', "<chain> lacks the attribute 'tip_link'"),
    ('<robot><group name="g"/><group name="g"/></robot>', "group 'g' is defined twice"),
    ('<robot><group name="g"><group name="h"/></group></robot>', "group 'g' names the unknown subgroup 'h'"),
    ('<robot><group_state name="s" group="x"/></robot>', "group_state 's' names the unknown group 'x'"),
    ('<robot><group name="g"/><group_state name="s" group="g"><joint name="a" value="nan"/></group_state></robot>',
     "group_state 's': joint 'a' value 'nan' is not a finite number"),
    ('<robot><group name="g"/><group_state name="s" group="g"><joint name="a" value="x"/></group_state></robot>',
     "joint 'a' value 'x' is not a finite number"),
    ('<robot><group name="g"/><end_effector name="e" parent_link="l" group="h"/></robot>',
     "end_effector 'e' names the unknown group 'h'"),
    ('<robot><group name="g"/><end_effector name="e" group="g"/></robot>',
     "<end_effector name='e'> lacks the attribute 'parent_link'"),
])
def test_a_faulty_srdf_is_refused_naming_the_element(text, message):
    with pytest.raises(RobotError, match=message):
        parse_srdf(text, source="test.srdf")


def test_the_bundled_srdf_has_moveits_group_end_effector_and_named_states():
    robot = RobotModel.manutec_r2()        # Pinocchio's loaders accept the file
    s = parse_srdf(MANUTEC_SRDF.read_text())
    manipulator = s.group("manipulator")
    assert manipulator.joints == robot.joint_names
    assert manipulator.chains == (("base_link", robot.tip_link),) and robot.tip_link == "load_point"
    assert s.group("tool").links == (robot.tip_link,)
    assert s.end_effectors == (EndEffector("tool_tip", "tool", robot.tip_link, "manipulator"),)
    assert s.state("home", "manipulator").vector(robot.joint_names) == (0.0,) * 6
    assert {x.name for x in s.states_of("manipulator")} == {"home", "ready"}
    # Pinocchio reads the same states as reference configurations.
    assert np.allclose(robot.model.referenceConfigurations["ready"],
                       s.state("ready").vector(robot.joint_names))


def test_ready_is_inside_the_limits_and_valid_in_every_bundled_scene():
    robot = RobotModel.manutec_r2()
    ready = np.array(parse_srdf(MANUTEC_SRDF.read_text()).state("ready").vector(robot.joint_names))
    assert robot.limit_violation(ready) is None
    assert np.all(ready - robot.lower > 0.2) and np.all(robot.upper - ready > 0.2)   # not against a stop
    scenes = sorted((paths.config_dir() / "scenes").glob("*.yaml"))
    assert len(scenes) >= 4
    for scene in scenes:
        checker = CollisionChecker(robot, load_scene(scene), margin=SAFE_MARGIN)
        assert checker.explain(ready) is None, scene.name


def test_the_generator_refuses_a_state_that_does_not_fit():
    pairs, stats = compute_disabled_pairs(paths.urdf_dir() / "manutec_r2.urdf", samples=10, seed=0)
    with pytest.raises(ValueError, match="state 'ready' has 5 values, the chain has 6 joints"):
        render_srdf(pairs, stats, "cmd", [("ready", (0.0,) * 5)])
    with pytest.raises(ValueError, match=r"joint_2 = 3 rad is outside its limits \[-2.01, 2.01\]"):
        render_srdf(pairs, stats, "cmd", [("up", (0, 3, 0, 0, 0, 0))])
    with pytest.raises(ValueError, match="'home' is given twice"):
        render_srdf(pairs, stats, "cmd", [("home", (0.0,) * 6)])
    assert parse_state("ready=0,-0.4,1.6,0,1.2,0") == ("ready", (0.0, -0.4, 1.6, 0.0, 1.2, 0.0))
    for bad in ("ready", "=1,2", "ready=1,x"):
        with pytest.raises(ValueError):
            parse_state(bad)
    assert not math.isnan(stats["limits"]["joint_1"][0])
